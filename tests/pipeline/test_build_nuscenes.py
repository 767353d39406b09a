"""goalnet-data build --source nuscenes: the embedded sample dataset, splits, and real nuScenes-mini."""

from __future__ import annotations

import argparse
import json
from pathlib import Path

import numpy as np
import pytest

from goalnet_data.cli import main
from goalnet_data.errors import GoalnetError
from goalnet_data.pipeline.build import build_dataset
from goalnet_data.pipeline.config import PipelineConfig
from goalnet_data.shards.dataset import open_dataset
from goalnet_data.shards.validate import validate_dataset
from goalnet_data.sources.nuscenes.build_source import NuScenesSource, embedded_dataroot, source_from_args
from goalnet_data.sources.nuscenes.reader import NuScenesReader

REAL = Path(__file__).resolve().parents[2].parent / "shared" / "realdata" / "nuscenes-mini"


def prediction_pairs(root: Path, split: str) -> list[tuple[str, str]]:
    reader = NuScenesReader(root, "v1.0-mini")
    return [p for pairs in reader.prediction_tokens(split).values() for p in pairs]


def test_default_is_the_embedded_dataset_and_cli_builds_it(tmp_path: Path, capsys: pytest.CaptureFixture[str]) -> None:
    args = argparse.Namespace(dataroot=None, version=None, split=None)
    src = source_from_args(args)
    assert src.embedded and src.dataroot == embedded_dataroot()
    assert src.describe()["dataroot"] == "<embedded sample dataset>"
    out = tmp_path / "emb"
    assert main(["build", "--source", "nuscenes", "--out", str(out), "--workers", "1"]) == 0
    assert "built" in capsys.readouterr().out
    assert validate_dataset(str(out))[1] == []
    table = open_dataset(str(out)).read_all()
    assert table.num_rows > 100
    assert set(table.column("split").to_pylist()) == {"all"}
    assert not np.asarray(table.column("is_parked").to_numpy(zero_copy_only=False)).any()
    assert "ego" not in table.column("actor_id").to_pylist()
    names = set(table.column("category_name").to_pylist())
    assert names <= {"CAR", "TRUCK", "BUS", "TRAILER", "CONSTRUCTION", "EMERGENCY", "MOTORCYCLE"}
    # an unchanged rebuild through the CLI does nothing
    assert main(["build", "--source", "nuscenes", "--out", str(out), "--workers", "1"]) == 0
    assert "up to date" in capsys.readouterr().out


@pytest.mark.parametrize("split", ["train", "val", "train_val"])
def test_prediction_split_rows_are_exactly_its_tokens(tmp_path: Path, split: str) -> None:
    root = embedded_dataroot()
    want = prediction_pairs(root, split)
    src = NuScenesSource(root, "v1.0-mini", f"prediction:{split}" if split != "train_val" else "train_val")
    res = build_dataset(src, tmp_path / split, PipelineConfig())
    table = open_dataset(str(tmp_path / split)).read_all()
    got = list(zip(table.column("actor_id").to_pylist(), table.column("sample_id").to_pylist(), strict=True))
    assert sorted(got) == sorted(want)
    assert res.rows == len(want)


def test_bad_split_and_test_version_refused(tmp_path: Path) -> None:
    with pytest.raises(ValueError, match="unknown split 'nope'"):
        NuScenesSource(embedded_dataroot(), "v1.0-mini", "nope")
    with pytest.raises(ValueError, match="unknown prediction split"):
        NuScenesSource(embedded_dataroot(), "v1.0-mini", "prediction:test")
    # a v1.0-test-like version: tables present, no annotations
    import shutil

    root = tmp_path / "ns"
    shutil.copytree(embedded_dataroot(), root)
    (root / "v1.0-mini").rename(root / "v1.0-test")
    for table in ("sample_annotation", "instance"):
        (root / "v1.0-test" / f"{table}.json").write_text("[]")
    with pytest.raises(GoalnetError, match="no annotations"):
        NuScenesSource(root, "v1.0-test")


@pytest.mark.realdata
@pytest.mark.skipif(not REAL.is_dir(), reason="../shared/realdata/nuscenes-mini is absent")
def test_real_nuscenes_mini_builds(tmp_path: Path) -> None:
    out = tmp_path / "real"
    res = build_dataset(NuScenesSource(REAL, "v1.0-mini", "prediction:mini_train"), out, PipelineConfig(), workers=2)
    assert res.rows == len(prediction_pairs(REAL, "mini_train")) > 500
    assert validate_dataset(str(out))[1] == []
    st = json.loads((out / "manifest.json").read_text())["statistics"]
    assert 1.0 < st["goals_per_actor_mean"] < 4.0  # the paper reports 1.99 +- 1.46 on nuScenes
    assert st["followed_goal_share"] > 0.7
    plain = build_dataset(NuScenesSource(REAL, "v1.0-mini", "mini_val"), tmp_path / "val", PipelineConfig())
    assert plain.rows > 0 and plain.skipped == []


def test_byte_identical_shards_for_any_worker_count(tmp_path: Path) -> None:
    from goalnet_data.pipeline.config import BuildOptions

    cfg = PipelineConfig(build=BuildOptions(shard_max_rows=50))
    hashes = []
    for w in (1, 2):
        build_dataset(NuScenesSource(embedded_dataroot(), "v1.0-mini"), tmp_path / f"w{w}", cfg,
                      workers=w)  # fmt: skip
        hashes.append([s["sha256"] for s in json.loads((tmp_path / f"w{w}" / "manifest.json").read_text())["shards"]])
    assert len(hashes[0]) >= 2 and hashes[0] == hashes[1]
