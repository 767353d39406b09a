"""The rendered-BEV cache: lossless (bit for bit), bounded by its budget, and invisible to training."""

from __future__ import annotations

import dataclasses
from pathlib import Path

import numpy as np
import pyarrow as pa
import pytest
import torch
from numpy.typing import NDArray

from goalnet_data.shards.dataset import open_dataset
from goalnet_model.batch import render_bev
from goalnet_model.bev import map_bev_rasters
from goalnet_model.bev_cache import BevCache
from goalnet_model.config import BevChannel, BevConfig, ModelConfig, ModelKind, TrainConfig
from goalnet_model.loader import Selection, ShardStream


def _rows(toy_shards: Path, n: int = 96) -> pa.Table:
    return open_dataset(str(toy_shards)).read_all().slice(0, n).combine_chunks()


def _bits(a: NDArray[np.float32] | torch.Tensor) -> NDArray[np.uint32]:
    arr = a.numpy() if isinstance(a, torch.Tensor) else a
    out: NDArray[np.uint32] = np.ascontiguousarray(arr).view(np.uint32)
    return out


@pytest.mark.parametrize(
    "cfg",
    [BevConfig(), BevConfig(map_context=False), BevConfig(size_px=64, ahead_m=40.0)],
    ids=["map", "legacy", "64px"],
)
def test_cached_rasters_are_bit_identical_hits_misses_and_mixed(toy_shards: Path, cfg: BevConfig) -> None:
    table = _rows(toy_shards)
    fresh = render_bev(cfg, table)
    assert (fresh != 0).any(axis=(0, 2, 3)).sum() >= (8 if cfg.map_context else 3), "the rows draw many channels"
    cache = BevCache(cfg, 1 << 30)
    assert cache._ones.data.dtype == (np.uint16 if cfg.size_px < 64 else np.uint32)
    keys = np.arange(table.num_rows, dtype=np.int64) * 7 + 3
    first = cache.rasters(table.slice(0, 40), keys[:40], render_bev)  # all misses
    assert cache.misses == 40 and cache.hits == 0 and len(cache) == 40
    mixed = cache.rasters(table, keys, render_bev)  # 40 hits, 56 misses rendered from a subset of the rows
    assert cache.hits == 40 and cache.misses == 96
    again = cache.rasters(table, keys, render_bev)  # all hits
    assert cache.hits == 136
    order = np.random.default_rng(0).permutation(table.num_rows)
    shuffled = cache.rasters(table.take(pa.array(order)), keys[order], render_bev)
    assert np.array_equal(_bits(first), _bits(fresh[:40]))
    for out in (mixed, again):
        assert out.dtype == np.float32 and np.array_equal(_bits(out), _bits(fresh))
    assert np.array_equal(_bits(shuffled), _bits(fresh[order]))


def test_any_float32_bits_survive_the_cache(toy_shards: Path) -> None:
    """Not only what the renderer draws: -0.0, NaN payloads, infinities, subnormals and 1.0 in any channel."""
    cfg = BevConfig()
    table = _rows(toy_shards, 8)
    planted = map_bev_rasters(cfg, table)
    planted[1, BevChannel.VEHICLE_LANE, 3, 4] = -0.0  # == 0.0, but not its bits
    planted[2, BevChannel.DRIVABLE_AREA, 0, 0] = np.nan
    planted[2, BevChannel.DRIVABLE_AREA, 0, 1:3] = np.array([0x7FC12345, 0xFF800001], np.uint32).view(np.float32)
    planted[3, BevChannel.ACTOR_BOX, 5, 5] = 0.5
    planted[3, BevChannel.ACTOR_BOX, 5, 6] = -np.inf
    planted[4, BevChannel.LANE_COS, 6, 6] = 1.0
    planted[5, BevChannel.NEIGHBOR_SPEED] = np.random.default_rng(0).normal(size=planted.shape[2:])
    planted[6, :, 7, 7] = np.float32(1e-45)
    cache = BevCache(cfg, 1 << 30)
    keys = np.arange(8, dtype=np.int64)
    cache.rasters(table, keys, lambda c, t: planted[: t.num_rows].copy())
    assert len(cache) == 8
    out = cache.rasters(table, keys, lambda c, t: pytest.fail("every row is cached"))
    assert np.array_equal(_bits(out), _bits(planted))


def test_the_budget_bounds_what_is_stored(toy_shards: Path) -> None:
    cfg = BevConfig()
    table = _rows(toy_shards, 64)
    fresh = render_bev(cfg, table)
    probe = BevCache(cfg, 1 << 30)
    probe.rasters(table, np.arange(64, dtype=np.int64), render_bev)
    per_row = probe.stored_bytes / 64
    assert 0 < per_row < fresh[0].nbytes / 4, "sparse: a fraction of the float32 raster"
    budget = int(10.5 * per_row)
    cache = BevCache(cfg, budget)
    keys = np.arange(64, dtype=np.int64)
    for _ in range(3):
        out = cache.rasters(table, keys, render_bev)
        assert np.array_equal(_bits(out), _bits(fresh))
    stored = len(cache)
    assert 5 <= stored <= 20 and 0 < cache.stored_bytes <= budget
    assert cache.hits == 2 * stored and cache.misses == 64 + 2 * (64 - stored)
    empty = BevCache(cfg, 0)
    empty.rasters(table, keys, render_bev)
    assert len(empty) == 0 and empty.stored_bytes == 0
    with pytest.raises(ValueError, match="max_bytes"):
        BevCache(cfg, -1)
    with pytest.raises(ValueError, match="keys"):
        cache.rasters(table, keys[:3], render_bev)


def _assert_same_batches(plain: ShardStream, cached: ShardStream, epochs: int, workers: int = 0) -> int:
    from goalnet_model.loader import make_loader

    loaders = [make_loader(plain, workers), make_loader(cached, workers)]
    rows = 0
    for epoch in range(epochs):
        plain.set_epoch(epoch)
        cached.set_epoch(epoch)
        rows = 0
        for a, b in zip(*loaders, strict=True):
            assert a.bev is not None and b.bev is not None
            assert np.array_equal(_bits(a.bev), _bits(b.bev))
            assert a.actor_id == b.actor_id and torch.equal(a.goal_rasters, b.goal_rasters)
            assert torch.equal(a.future_ac, b.future_ac) and torch.equal(a.state, b.state)
            rows += len(a)
        assert rows > 100
    return rows


@pytest.mark.parametrize("map_context", [True, False])
@pytest.mark.parametrize("row_cache", [0, 1 << 28])
def test_stream_batches_are_identical_with_and_without_the_bev_cache(
    toy_shards: Path, map_context: bool, row_cache: int
) -> None:
    cfg = BevConfig(map_context=map_context)
    plain = ShardStream(str(toy_shards), 48, Selection.TRAIN, shuffle=True, bev=cfg)
    cached = ShardStream(str(toy_shards), 48, Selection.TRAIN, shuffle=True, bev=cfg, cache_bytes=row_cache,
                         bev_cache_bytes=1 << 28)  # fmt: skip
    rows = _assert_same_batches(plain, cached, 3)
    assert cached._bev_cache is not None and cached._bev_cache.hits == 3 * rows and cached._bev_cache.misses == rows
    assert len(cached._bev_done) == sum(s.record_batches for s in cached.dataset.shards), "narrow reads from epoch 2"
    if row_cache:  # the row cache keeps the record batches without the map columns
        assert all(key[3] and "map_lane_xy" not in rb.schema.names for key, rb in cached._cache.items())


def test_a_bev_cache_too_small_for_the_epoch_still_gives_the_same_batches(toy_shards: Path) -> None:
    cfg = BevConfig()
    plain = ShardStream(str(toy_shards), 40, Selection.TRAIN, shuffle=True, bev=cfg, drop_last=True)
    cached = ShardStream(str(toy_shards), 40, Selection.TRAIN, shuffle=True, bev=cfg, drop_last=True,
                         cache_bytes=1 << 28, bev_cache_bytes=300_000)  # fmt: skip
    _assert_same_batches(plain, cached, 3)
    cache = cached._bev_cache
    assert cache is not None and 0 < len(cache) and cache.stored_bytes <= 300_000
    assert cache.misses > len(cache) + 100, "rows past the budget are drawn every epoch"
    assert len(cached._bev_pending) < 40, "only the dropped last rows stay pending"


def test_workers_keep_their_own_bev_cache(toy_shards: Path) -> None:
    cfg = BevConfig()
    plain = ShardStream(str(toy_shards), 64, Selection.TRAIN, shuffle=True, bev=cfg)
    cached = ShardStream(str(toy_shards), 64, Selection.TRAIN, shuffle=True, bev=cfg, bev_cache_bytes=1 << 28)
    _assert_same_batches(plain, cached, 2, workers=2)


def test_training_is_bit_identical_with_and_without_the_bev_cache(
    toy_shards: Path, tmp_path: Path, monkeypatch: pytest.MonkeyPatch
) -> None:
    """Two epochs of MTP with the BEV augmentation on: the second epoch reads the cache, the weights agree."""
    from goalnet_model.checkpoint import load_checkpoint
    from goalnet_model.train import train

    decoded: list[int] = []
    decode = BevCache._decode

    def counting(self: BevCache, slots: NDArray[np.int64]) -> NDArray[np.float32]:
        decoded.append(len(slots))
        return decode(self, slots)

    monkeypatch.setattr(BevCache, "_decode", counting)
    base = TrainConfig(model=ModelConfig(kind=ModelKind.MTP), epochs=2, max_steps=24, batch_size=48,
                       bev_group_dropout=0.2, bev_lane_dilation=0.3, bev_neighbor_drop=0.2)  # fmt: skip
    assert base.bev_cache_mb > 0, "on by default"
    weights = []
    for name, cfg in (("on", base), ("off", dataclasses.replace(base, bev_cache_mb=0))):
        train(str(toy_shards), tmp_path / name, cfg, device_name="cpu", progress=False)
        weights.append(load_checkpoint(tmp_path / name)[1]["model"])
        if name == "on":
            assert sum(decoded) > 0, "the second epoch is served from the cache"
            hits = sum(decoded)
    assert sum(decoded) == hits, "no cache without bev_cache_mb"
    assert all(torch.equal(weights[0][k], weights[1][k]) for k in weights[0])
    with pytest.raises(ValueError, match="bev_cache_mb"):
        TrainConfig(bev_cache_mb=-1)
