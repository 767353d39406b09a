"""The loader decodes only the columns a batch reads, and the batch owns its memory.

``batch_columns`` must name every column ``batch_from_arrow`` (and the BEV raster) reads: a projected table gives
the same batch as the full one (a missing name is a KeyError here). The stream, reading only those columns, yields
the same rows in the same order as a stream over every column. The in-place conversions of ``batch_from_arrow``
(``copy=False``) must never hand out Arrow's (read-only, possibly memory-mapped) buffers.
"""

from __future__ import annotations

import dataclasses
from pathlib import Path

import pytest
import torch

from goalnet_data.shards import schema as S
from goalnet_data.shards.dataset import open_dataset
from goalnet_data.shards.selection import SELECTION_COLUMNS
from goalnet_model.batch import Batch, batch_columns, batch_from_arrow
from goalnet_model.config import BevConfig
from goalnet_model.loader import SceneFilter, Selection, ShardStream

BEVS = (None, BevConfig(), BevConfig(map_context=False))


def assert_batches_equal(a: Batch, b: Batch) -> None:
    for f in dataclasses.fields(Batch):
        x, y = getattr(a, f.name), getattr(b, f.name)
        if isinstance(x, torch.Tensor):
            assert isinstance(y, torch.Tensor) and x.dtype == y.dtype and x.shape == y.shape, f.name
            assert torch.equal(x, y), f.name
        else:
            assert x == y, f.name


@pytest.mark.parametrize("bev", BEVS, ids=("no-bev", "map-bev", "goal-path-bev"))
def test_batch_columns_name_every_column_the_batch_reads(toy_shards: Path, bev: BevConfig | None) -> None:
    table = open_dataset(str(toy_shards)).read_all().slice(0, 200)
    columns = batch_columns(bev)
    assert len(set(columns)) == len(columns) and set(columns) <= set(S.arrow_schema().names)
    assert len(columns) < len(table.schema.names)  # some columns are left undecoded
    assert_batches_equal(batch_from_arrow(table.select(list(columns)), bev), batch_from_arrow(table, bev))


def test_batch_columns_grow_with_the_raster() -> None:
    plain, goal_path, map_bev = (set(batch_columns(b)) for b in (None, BevConfig(map_context=False), BevConfig()))
    assert plain < goal_path < map_bev
    assert "map_polygon_xy" in map_bev and "map_polygon_xy" not in goal_path


@pytest.mark.parametrize("bev", BEVS[:2], ids=("no-bev", "map-bev"))
@pytest.mark.parametrize("cache", [0, 1 << 30], ids=("uncached", "cached"))
def test_the_projected_stream_yields_the_same_rows_and_batches(
    toy_shards: Path, bev: BevConfig | None, cache: int
) -> None:
    def stream() -> ShardStream:
        return ShardStream(str(toy_shards), 48, Selection.TRAIN, shuffle=True, seed=3, bev=bev, cache_bytes=cache)

    full, projected = stream(), stream()
    for epoch in (0, 1):  # the second epoch reads from the cache when there is one
        full.set_epoch(epoch)
        projected.set_epoch(epoch)
        tables = list(full.iter_tables())
        batches = list(projected)
        assert len(tables) == len(batches) > 2
        for table, batch in zip(tables, batches, strict=True):
            assert_batches_equal(batch, batch_from_arrow(table, bev))
    names = set(next(iter(projected.iter_tables(batch_columns(bev)))).schema.names)
    assert names == {*batch_columns(bev), "scene_id", *SELECTION_COLUMNS}


def test_batch_tensors_own_their_memory(toy_shards: Path) -> None:
    """Writing into every tensor of a batch changes neither the rows nor the next batch made from them."""
    ds = open_dataset(str(toy_shards))
    table = ds.read_shard(0).slice(0, 64)
    first = batch_from_arrow(table, BevConfig())
    again = batch_from_arrow(table, BevConfig())
    for f in dataclasses.fields(Batch):
        v = getattr(first, f.name)
        if isinstance(v, torch.Tensor):
            v.fill_(True) if v.dtype == torch.bool else v.fill_(7)  # a read-only Arrow buffer would raise or crash
    assert_batches_equal(batch_from_arrow(table, BevConfig()), again)
    assert_batches_equal(batch_from_arrow(ds.read_shard(0).slice(0, 64), BevConfig()), again)


@pytest.mark.parametrize(("batch_size", "buffer"), [(48, 8), (100, 3), (7, 1)])
def test_the_unfiltered_shuffle_yields_the_rows_the_filtered_one_does(
    toy_shards: Path, batch_size: int, buffer: int
) -> None:
    """Without a cache the shuffle takes the selected rows straight from the decoded batches (no filtered copy
    first); with one it filters first (the first implementation): the same rows, in the same order, in every epoch,
    a hold-out scene filter and the carry between buffers included."""
    held = SceneFilter(frozenset(open_dataset(str(toy_shards)).shards[0].scenes[:1]), keep_listed=False)

    def rows(cache: int, epoch: int) -> list[tuple[str, str]]:
        stream = ShardStream(
            str(toy_shards), batch_size, Selection.TRAIN, shuffle=True, seed=5, scene_filter=held,
            shuffle_buffer=buffer, cache_bytes=cache,
        )  # fmt: skip
        out: list[tuple[str, str]] = []
        for e in range(epoch + 1):  # the cached stream's later epochs read from its cache
            stream.set_epoch(e)
            tables = list(stream.iter_tables())
            ids = [(t["sample_id"].to_pylist(), t["actor_id"].to_pylist()) for t in tables]
            out = [pair for samples, actors in ids for pair in zip(samples, actors, strict=True)]
        return out

    for epoch in (0, 1):
        direct, filtered = rows(0, epoch), rows(1 << 30, epoch)
        assert direct == filtered and len(direct) == len(set(direct)) > batch_size
    assert rows(0, 0) != rows(0, 1)  # the epochs are shuffled differently
