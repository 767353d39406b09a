"""Shard rows -> padded batches, worker/rank sharding, row selection, schema refusal, BEV rasters."""

from __future__ import annotations

import json
import re
import shutil
from pathlib import Path

import numpy as np
import pytest
import torch

from goalnet_data.errors import SchemaVersionError
from goalnet_data.shards.dataset import open_dataset
from goalnet_data.shards.schema import SCHEMA_VERSION
from goalnet_model.batch import batch_from_arrow
from goalnet_model.bev import bev_rasters
from goalnet_model.config import BevConfig
from goalnet_model.loader import (
    SceneFilter,
    Selection,
    ShardStream,
    holdout_scenes,
    make_loader,
    resolve_device,
    selection_mask,
)


def test_batch_pads_goals_and_matches_rows(toy_shards: Path) -> None:
    table = open_dataset(str(toy_shards)).read_shard(0).slice(0, 64)
    batch = batch_from_arrow(table)
    rows = table.to_pylist()
    n_max = max(r["num_goals"] for r in rows)
    assert batch.goal_paths_xy.shape == (64, n_max, 80, 2)
    assert batch.goal_rasters.shape == (64, n_max, 8, 80, 4)
    for i, row in enumerate(rows):  # the slow, obvious oracle
        n = row["num_goals"]
        assert batch.goal_mask[i].tolist() == [True] * n + [False] * (n_max - n)
        np.testing.assert_allclose(batch.goal_paths_xy[i, :n].numpy(), np.array(row["goal_paths_xy"]).reshape(n, 80, 2))
        np.testing.assert_allclose(batch.future_ac[i, :n].numpy(), np.array(row["future_ac"]).reshape(n, 12, 2))
        assert (batch.goal_paths_xy[i, n:] == 0).all() and (batch.target_goal[i, n:] == 0).all()
        probs = row["target_probs"]
        np.testing.assert_allclose(batch.target_goal[i, :n].numpy(), probs[:n])
        assert batch.target_free[i].item() == pytest.approx(probs[n])
        np.testing.assert_allclose(
            batch.history_xy[i].numpy(), np.array(row["history_xy"]) * np.array(row["history_valid"])[:, None]
        )
        assert batch.actor_id[i] == row["actor_id"] and batch.sample_id[i] == row["sample_id"]
    assert (batch.target_goal.sum(1) + batch.target_free).allclose(torch.ones(64))


def test_selection_counts_match_the_manifest(toy_shards: Path) -> None:
    stats = json.loads((toy_shards / "manifest.json").read_text())["statistics"]
    for selection, key in ((Selection.TRAIN, "train_eligible_samples"), (Selection.EVAL, "eval_eligible_samples")):
        rows = sum(len(b) for b in ShardStream(str(toy_shards), 100, selection))
        assert rows == stats[key]
    table = open_dataset(str(toy_shards)).read_all()
    evals = table.filter(selection_mask(table, Selection.EVAL))
    assert min(evals.column("future_displacement_m").to_pylist()) >= 1.0
    assert all(evals.column("has_full_future").to_pylist())


@pytest.mark.parametrize("readers", [1, 2, 3, 7])
def test_readers_split_the_dataset_without_overlap(toy_shards: Path, readers: int) -> None:
    stream = ShardStream(str(toy_shards), 32, shuffle=True, seed=3)
    parts = [stream.units(slot, readers) for slot in range(readers)]
    flat = [u for p in parts for u in p]
    every = {(i, b) for i, s in enumerate(stream.dataset.shards) for b in range(s.record_batches)}
    assert len(flat) == len(set(flat)) and set(flat) == every
    if readers <= len(stream.dataset.shards):  # whole shards per reader
        shards_per_reader = [{i for i, _ in p} for p in parts]
        assert all(not (a & b) for j, a in enumerate(shards_per_reader) for b in shards_per_reader[j + 1 :])


def test_two_workers_yield_every_row_once(toy_shards: Path) -> None:
    stream = ShardStream(str(toy_shards), 50, Selection.TRAIN, shuffle=True)
    seen = [(b.scene_id[i], b.sample_id[i], b.actor_id[i]) for b in make_loader(stream, 2) for i in range(len(b))]
    single = [
        (b.scene_id[i], b.sample_id[i], b.actor_id[i]) for b in ShardStream(str(toy_shards), 50) for i in range(len(b))
    ]
    assert len(seen) == len(set(seen)) and sorted(seen) == sorted(single)


def test_shuffle_changes_with_the_epoch_and_is_reproducible(toy_shards: Path) -> None:
    def order(epoch: int) -> list[str]:
        s = ShardStream(str(toy_shards), 64, shuffle=True, seed=1)
        s.set_epoch(epoch)
        return [a + b for batch in s for a, b in zip(batch.sample_id, batch.actor_id, strict=True)]

    assert order(0) == order(0) and order(0) != order(1) and sorted(order(0)) == sorted(order(1))


def test_scene_holdout_is_disjoint(toy_shards: Path) -> None:
    ds = open_dataset(str(toy_shards))
    held = holdout_scenes(ds, 0.2)
    assert len(held) == 1
    train = {s for b in ShardStream(str(toy_shards), 64, scene_filter=SceneFilter(held, False)) for s in b.scene_id}
    val = {s for b in ShardStream(str(toy_shards), 64, scene_filter=SceneFilter(held, True)) for s in b.scene_id}
    assert val == set(held) and not (train & val) and train


def test_another_schema_major_version_is_refused(toy_shards: Path, tmp_path: Path) -> None:
    copy = tmp_path / "ds"
    shutil.copytree(toy_shards, copy)
    manifest = json.loads((copy / "manifest.json").read_text())
    manifest["schema"]["version"] = "2.0.0"
    (copy / "manifest.json").write_text(json.dumps(manifest))
    with pytest.raises(SchemaVersionError, match=r"2\.0\.0.*" + re.escape(SCHEMA_VERSION)):
        ShardStream(str(copy), 32)


def test_bev_raster_draws_actor_lanes_and_neighbours() -> None:
    cfg = BevConfig(size_px=32, resolution_m=1.0, ahead_m=24.0)
    path = np.zeros((1, 1, 80, 2), np.float32)
    path[0, 0, :, 0] = np.arange(80) - 5.0  # a lane straight through the actor
    pv = np.ones((1, 1, 80), bool)
    hist = np.array([[[-4.0, 0.0], [-3.0, 0.0], [-2.0, 0.0], [-1.0, 0.0], [0.0, 0.0]]], np.float32)
    nb_xy = np.zeros((1, 20, 2), np.float32)
    nb_xy[0, 0] = [10.0, -6.0]  # 10 m ahead, 6 m to the right
    nb_valid = np.zeros((1, 20), bool)
    nb_valid[0, 0] = True
    nb_speed = np.zeros((1, 20), np.float32)
    nb_speed[0, 0] = 5.0
    img = bev_rasters(
        cfg,
        path,
        pv,
        hist,
        np.ones((1, 5), bool),
        np.array([4.0]),
        np.array([2.0]),
        nb_xy,
        np.zeros((1, 20), np.float32),
        np.full((1, 20, 2), [4.0, 2.0], np.float32),
        nb_speed,
        nb_valid,
    )
    assert img.shape == (1, 4, 32, 32)
    row0, col0 = 24, 16  # the actor's pixel
    assert img[0, 3, row0, col0] == 1.0  # actor box
    assert img[0, 0, :, col0].sum() >= 28  # the lane runs up the image through the actor's column
    assert img[0, 1, row0 - 10, col0 + 6] == 1.0 and img[0, 2, row0 - 10, col0 + 6] == pytest.approx(0.5)
    assert img[0, 1, row0 - 10, col0 - 6] == 0.0  # nothing on the left


def test_resolve_device() -> None:
    assert resolve_device("cpu").type == "cpu"
    assert resolve_device("auto").type in ("cpu", "cuda")
    with pytest.raises(ValueError, match="device"):
        resolve_device("tpu")


def test_persistent_workers_reshuffle_each_epoch_and_cache_rows(toy_shards: Path) -> None:
    stream = ShardStream(str(toy_shards), 40, Selection.TRAIN, shuffle=True, cache_bytes=1 << 30)
    loader = make_loader(stream, 2)
    epochs = [
        [a + b for batch in loader for a, b in zip(batch.sample_id, batch.actor_id, strict=True)] for _ in range(2)
    ]
    assert sorted(epochs[0]) == sorted(epochs[1]) and len(set(epochs[0])) == len(epochs[0])
    assert epochs[0] != epochs[1]
    # in-process cache: a second pass reads nothing from disk and yields the same rows
    local = ShardStream(str(toy_shards), 40, Selection.EVAL, cache_bytes=1 << 30)
    first = [a + b for batch in local for a, b in zip(batch.sample_id, batch.actor_id, strict=True)]
    assert local._cache and sorted(first) == sorted(
        a + b for batch in local for a, b in zip(batch.sample_id, batch.actor_id, strict=True)
    )


def test_ddp_ranks_read_disjoint_halves(toy_shards: Path, monkeypatch: pytest.MonkeyPatch) -> None:
    import goalnet_model.loader as loader_mod

    def rows_of(rank: int) -> set[str]:
        monkeypatch.setattr(loader_mod.dist, "is_initialized", lambda: True)
        monkeypatch.setattr(loader_mod.dist, "get_rank", lambda: rank)
        monkeypatch.setattr(loader_mod.dist, "get_world_size", lambda: 2)
        return {
            a + b
            for batch in ShardStream(str(toy_shards), 64)
            for a, b in zip(batch.sample_id, batch.actor_id, strict=True)
        }

    r0, r1 = rows_of(0), rows_of(1)
    monkeypatch.undo()
    everything = {
        a + b
        for batch in ShardStream(str(toy_shards), 64)
        for a, b in zip(batch.sample_id, batch.actor_id, strict=True)
    }
    assert r0 and r1 and not (r0 & r1) and r0 | r1 == everything
