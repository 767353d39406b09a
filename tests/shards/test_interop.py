"""shards/ holds only Arrow IPC files, so pyarrow.dataset, polars and Hugging Face datasets read it as it is."""

from __future__ import annotations

from pathlib import Path

import numpy as np
import pyarrow as pa
import pytest

from goalnet_data.pipeline.build import build_dataset
from goalnet_data.pipeline.config import BuildOptions, PipelineConfig
from goalnet_data.shards import schema as S
from goalnet_data.shards.dataset import open_dataset
from goalnet_data.shards.manifest import read_manifest
from goalnet_data.testing import ToySource

TENSORS = {
    "history_xy": (S.HISTORY_POINTS, 2),
    "future_xy": (S.FUTURE_STEPS, 2),
    "neighbors_xy": (S.NEIGHBORS, 2),
    "world_from_actor": (3,),
}


@pytest.fixture(scope="module")
def ds(tmp_path_factory: pytest.TempPathFactory) -> Path:
    out = tmp_path_factory.mktemp("interop") / "ds"
    build_dataset(ToySource(2), out, PipelineConfig(build=BuildOptions(shard_max_rows=150)))
    assert len(read_manifest(out).shards) >= 2
    return out


def _reference(ds: Path) -> pa.Table:
    return open_dataset(str(ds)).read_all()


def test_pyarrow_dataset(ds: Path) -> None:
    import pyarrow.dataset as pads

    table = pads.dataset(ds / "shards", format="ipc").to_table()
    ref = _reference(ds)
    assert table.num_rows == read_manifest(ds).rows == ref.num_rows
    expected = S.arrow_schema()
    for f in expected:
        assert table.schema.field(f.name).type == f.type, f.name
    assert table.sort_by([("sample_id", "ascending"), ("actor_id", "ascending")]).equals(
        ref.sort_by([("sample_id", "ascending"), ("actor_id", "ascending")])
    )


def test_polars(ds: Path) -> None:
    pl = pytest.importorskip("polars")
    df = pl.scan_ipc(str(ds / "shards")).collect()
    assert df.height == read_manifest(ds).rows
    for name, shape in TENSORS.items():
        assert df.schema[name] == pl.Array(pl.Float32 if name != "world_from_actor" else pl.Float64, shape), name
        assert df[name].to_numpy().shape == (df.height, *shape)
    assert df.schema["goal_paths_xy"] == pl.List(pl.Array(pl.Float32, (S.GOAL_POINTS, 2)))
    assert df["num_goals"].to_list() == [len(g) for g in df["goal_paths_xy"].to_list()]
    assert df.schema["timestamp_us"] == pl.Int64 and df.schema["category"] == pl.Int8


def test_hugging_face_datasets(ds: Path, tmp_path: Path) -> None:
    datasets = pytest.importorskip("datasets")
    hf = datasets.load_dataset("arrow", data_dir=str(ds / "shards"), split="train", cache_dir=str(tmp_path / "hf"))
    ref = _reference(ds)
    assert hf.num_rows == ref.num_rows
    row = hf[0]
    for name, shape in TENSORS.items():
        assert np.asarray(row[name]).shape == shape, name
    n = row["num_goals"]
    assert np.asarray(row["goal_rasters"], dtype=np.float32).shape == (n, *S.RASTER_SHAPE)
    assert hf.features["timestamp_us"].dtype == "int64" and hf.features["length_m"].dtype == "float32"
    # the dataset card's YAML header points the hub loader at shards/*.arrow: loading the root works too
    root = datasets.load_dataset(str(ds), split="train", cache_dir=str(tmp_path / "hf-root"))
    assert root.num_rows == ref.num_rows
    ids = sorted(zip(hf["sample_id"], hf["actor_id"], strict=True))
    assert ids == sorted(zip(ref.column("sample_id").to_pylist(), ref.column("actor_id").to_pylist(), strict=True))


def test_dataset_card(ds: Path) -> None:
    card = (ds / "README.md").read_text()
    m = read_manifest(ds)
    assert m.dataset_id in card and f"{m.schema.name} {m.schema.version}" in card
    assert f"| rows (one per sample and actor) | {m.rows} |" in card
    assert f"| rows the training selection keeps (App. B.1) | {m.train_eligible_rows} |" in card
    assert "open_dataset" in card and "validate . --expect-id" in card
