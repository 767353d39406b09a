"""The map-style GoalNetDataset and collate: same rows and tensors as the streaming loader, DataLoader use."""

from __future__ import annotations

import dataclasses
from pathlib import Path

import numpy as np
import pyarrow as pa
import pytest
import torch
from torch.utils.data import DataLoader

from goalnet_data.errors import SchemaVersionError
from goalnet_data.shards.dataset import open_dataset
from goalnet_data.shards.verify import DatasetIntegrityError
from goalnet_model import GoalNetDataset, collate
from goalnet_model.batch import Batch, batch_from_arrow
from goalnet_model.config import BevConfig
from goalnet_model.loader import SceneFilter, Selection, ShardStream, selection_mask


def _assert_batches_equal(a: Batch, b: Batch) -> None:
    for f in dataclasses.fields(Batch):
        x, y = getattr(a, f.name), getattr(b, f.name)
        if isinstance(x, torch.Tensor):
            assert x.dtype == y.dtype and x.shape == y.shape, f.name
            assert torch.equal(x, y), f.name
        else:
            assert x == y, f.name


def _selected(uri: Path, selection: Selection) -> pa.Table:
    table = open_dataset(str(uri)).read_all()
    return table.filter(selection_mask(table, selection))


@pytest.mark.parametrize("selection", list(Selection))
def test_length_and_rows_match_the_selection(toy_shards: Path, selection: Selection) -> None:
    ds = GoalNetDataset(str(toy_shards), selection=selection)
    table = _selected(toy_shards, selection)
    assert len(ds) == table.num_rows > 0
    assert len(ds) == sum(len(b) for b in ShardStream(str(toy_shards), 100, selection))
    for i in (0, len(ds) // 2, len(ds) - 1):
        item = ds[i]
        assert len(item) == 1
        _assert_batches_equal(item, batch_from_arrow(table.slice(i, 1)))
    _assert_batches_equal(ds[-1], ds[len(ds) - 1])


def test_collate_equals_batch_from_arrow_of_the_same_rows(toy_shards: Path) -> None:
    ds = GoalNetDataset(str(toy_shards), selection=Selection.ALL)
    table = _selected(toy_shards, Selection.ALL)
    counts = np.array(table.column("num_goals").to_pylist())
    assert counts.min() != counts.max()  # padding is exercised
    rng = np.random.default_rng(0)
    idx = [int(i) for i in rng.choice(len(ds), size=40, replace=False)]
    idx.append(int(np.flatnonzero(counts == counts.max())[0]))
    idx.append(int(np.flatnonzero(counts == counts.min())[0]))
    batch = collate([ds[i] for i in idx])
    _assert_batches_equal(batch, batch_from_arrow(table.take(pa.array(idx))))
    assert batch.goal_paths_xy.shape[:2] == (len(idx), counts.max())


def test_dataloader_with_workers_shuffle_and_bev(toy_shards: Path) -> None:
    bev = BevConfig()
    ds = GoalNetDataset(str(toy_shards), selection=Selection.TRAIN, bev=bev)
    loader = DataLoader(ds, batch_size=16, shuffle=True, num_workers=2, collate_fn=collate)
    seen: list[tuple[str, str]] = []
    for batch in loader:
        assert isinstance(batch, Batch) and batch.bev is not None
        assert batch.bev.shape[0] == len(batch) <= 16
        assert batch.goal_mask.shape == batch.target_goal.shape
        seen.extend(zip(batch.sample_id, batch.actor_id, strict=True))
    table = _selected(toy_shards, Selection.TRAIN)
    want = list(zip(table.column("sample_id").to_pylist(), table.column("actor_id").to_pylist(), strict=True))
    assert sorted(seen) == sorted(want) and seen != want  # every row once, shuffled


def test_scene_filter_and_bad_arguments(toy_shards: Path) -> None:
    table = open_dataset(str(toy_shards)).read_all()
    scene = table.column("scene_id")[0].as_py()
    only = GoalNetDataset(str(toy_shards), Selection.ALL, scene_filter=SceneFilter(frozenset({scene}), True))
    assert len(only) == sum(s == scene for s in table.column("scene_id").to_pylist())
    assert {only[i].scene_id[0] for i in range(len(only))} == {scene}
    with pytest.raises(IndexError, match="out of range"):
        only[len(only)]
    with pytest.raises(ValueError, match="cache_batches"):
        GoalNetDataset(str(toy_shards), cache_batches=-1)
    with pytest.raises(ValueError, match="no items"):
        collate([])
    with pytest.raises(ValueError, match="BEV"):
        with_bev = GoalNetDataset(str(toy_shards), bev=BevConfig())
        collate([only[0], with_bev[0]])


def test_refuses_a_shard_whose_schema_differs(toy_shards: Path, tmp_path: Path) -> None:
    import json
    import shutil

    copy = tmp_path / "ds"
    shutil.copytree(toy_shards, copy)
    manifest = json.loads((copy / "manifest.json").read_text())
    manifest["schema"]["fingerprint"] = "sha256:" + "0" * 64
    (copy / "manifest.json").write_text(json.dumps(manifest))
    # verification on read (the manifest's fingerprint against the shard's) refuses it before the schema check
    with pytest.raises((SchemaVersionError, DatasetIntegrityError), match="fingerprint"):
        GoalNetDataset(str(copy))


@pytest.mark.parametrize("bev", [None, BevConfig(), BevConfig(map_context=False)], ids=("no-bev", "map", "goal-path"))
def test_items_decode_only_the_batch_columns_and_equal_the_full_rows(toy_shards: Path, bev: BevConfig | None) -> None:
    from goalnet_model.batch import batch_columns

    ds = GoalNetDataset(str(toy_shards), selection=Selection.ALL, bev=bev)
    table = _selected(toy_shards, Selection.ALL)
    for i in (0, len(ds) // 3, len(ds) - 1):
        _assert_batches_equal(ds[i], batch_from_arrow(table.slice(i, 1), bev))
    decoded = ds._record_batch(*(int(v) for v in ds.rows[0, :2]))
    assert set(decoded.schema.names) < set(table.schema.names)
    assert set(batch_columns(bev)) <= set(decoded.schema.names)



def test_items_read_record_batches_through_the_validating_reader(toy_shards: Path) -> None:
    """A decoded record batch that fails Arrow's full validation is a one-line DatasetIntegrityError, not a row."""
    # bytes that are not UTF-8: Arrow's cheap checks pass them, validate(full=True) refuses them
    bad = pa.Array.from_buffers(pa.string(), 1, [None, pa.py_buffer(np.array([0, 2], np.int32).tobytes()),
                                                 pa.py_buffer(b"\xff\xfe")])  # fmt: skip
    batch = pa.RecordBatch.from_arrays([bad], names=["scene_token"])

    class Reader:
        def get_batch(self, b: int) -> pa.RecordBatch:
            return batch

    ds = GoalNetDataset(str(toy_shards), selection=Selection.ALL, cache_batches=0)
    shard = int(ds.rows[0, 0])
    ds._reader(shard)
    ds._projected[shard] = Reader()  # type: ignore[assignment]
    with pytest.raises(DatasetIntegrityError, match=r"record batch \d+: cannot be read: .*"):
        ds[0]
