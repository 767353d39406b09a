"""A streaming, worker-sharded loader over a shard dataset.

:class:`ShardStream` is an ``IterableDataset`` of ready :class:`~goalnet_model.batch.Batch` es: each worker (and
each DDP rank, when ``torch.distributed`` is initialised) reads its own share of the dataset, filters rows with
Arrow compute, shuffles within a buffer of record batches and converts whole slices with
:func:`~goalnet_model.batch.batch_from_arrow`. The split is by whole shards when there are at least as many
shards as readers, else by record batch. Schema versions are checked when the dataset is opened and on every
shard (``goalnet_data.shards``): another major version is a :class:`~goalnet_data.errors.SchemaVersionError`
naming both versions. With ``verify`` (the default) the whole dataset is checked against its manifest when the
stream is created (sizes, hashes, rows, record batches, scenes, statistics; see
:mod:`goalnet_data.shards.verify`), before any row is used. The row selections are App. B.1's, defined once in
:mod:`goalnet_data.shards.selection`.
"""

from __future__ import annotations

import dataclasses
import zlib
from collections.abc import Iterator, Sequence

import numpy as np
import pyarrow as pa
import pyarrow.compute as pc
import torch
import torch.distributed as dist
from numpy.typing import NDArray
from torch.utils.data import DataLoader, IterableDataset, get_worker_info

from goalnet_data.shards.dataset import ShardDataset, open_dataset
from goalnet_data.shards.selection import MIN_EVAL_DISPLACEMENT_M, SELECTION_COLUMNS, Selection, selection_mask
from goalnet_model.batch import Batch, batch_columns, batch_from_arrow, render_bev
from goalnet_model.bev_cache import BevCache
from goalnet_model.config import BevConfig

__all__ = [
    "MIN_EVAL_DISPLACEMENT_M",
    "SceneFilter",
    "Selection",
    "ShardStream",
    "count_rows",
    "holdout_scenes",
    "make_loader",
    "open_columns",
    "reader_slot",
    "resolve_device",
    "selection_mask",
]


ROW_KEY = "__goalnet_row_key"
"""The column a keyed stream adds to its tables (no shard schema column has this name)."""


def holdout_scenes(dataset: ShardDataset, fraction: float) -> frozenset[str]:
    """A deterministic ``fraction`` of the dataset's scenes (at least one when fraction > 0), by crc32 order."""
    scenes = sorted({s for shard in dataset.shards for s in shard.scenes})
    if fraction <= 0 or len(scenes) < 2:
        return frozenset()
    count = max(1, round(fraction * len(scenes)))
    return frozenset(sorted(scenes, key=lambda s: (zlib.crc32(s.encode()), s))[:count])


@dataclasses.dataclass(frozen=True)
class SceneFilter:
    """Keep rows whose scene is (``keep_listed``) or is not in ``scenes``; empty ``scenes`` keeps every row."""

    scenes: frozenset[str] = frozenset()
    keep_listed: bool = False

    def wants_shard(self, shard_scenes: tuple[str, ...]) -> bool:
        """Whether a shard can contain wanted rows."""
        if not self.scenes:
            return True
        listed = [s in self.scenes for s in shard_scenes]
        return any(listed) if self.keep_listed else not all(listed)

    def mask(self, table: pa.Table | pa.RecordBatch) -> pa.Array | None:
        """Row mask, or None to keep everything."""
        if not self.scenes:
            return None
        inside = pc.is_in(table.column("scene_id"), value_set=pa.array(sorted(self.scenes)))
        return inside if self.keep_listed else pc.invert(inside)


def count_rows(dataset: ShardDataset, selection: Selection, scene_filter: SceneFilter | None = None) -> int:
    """Rows a stream with this selection and filter yields in one epoch (reads only the selection columns).

    With no scene filter this equals the manifest's verified ``train_eligible_rows`` / ``eval_eligible_rows``.
    """
    scene_filter = scene_filter or SceneFilter()
    if not scene_filter.scenes and selection is Selection.TRAIN:
        return dataset.manifest.train_eligible_rows
    if not scene_filter.scenes and selection is Selection.EVAL:
        return dataset.manifest.eval_eligible_rows
    total = 0
    names = ("scene_id", *SELECTION_COLUMNS)
    for i, shard in enumerate(dataset.shards):
        if not scene_filter.wants_shard(shard.scenes):
            continue
        reader = dataset.open_shard(i)
        fields = [reader.schema.names.index(n) for n in names]
        small = pa.ipc.open_file(
            dataset.location.filesystem.open_input_file(dataset.shard_path(shard)),
            options=pa.ipc.IpcReadOptions(included_fields=fields),
        )
        for b in range(small.num_record_batches):
            rb = dataset.get_batch(small, i, b)
            keep = selection_mask(rb, selection)
            scene_keep = scene_filter.mask(rb)
            if scene_keep is not None:
                keep = pc.and_(keep, scene_keep)
            total += int(pc.sum(keep).as_py() or 0)
    return total


def open_columns(dataset: ShardDataset, shard: int, columns: Sequence[str] | None) -> pa.ipc.RecordBatchFileReader:
    """A reader of one shard, verified first (``open_shard``: hash, schema), decoding only some columns.

    Args:
        dataset: the opened dataset.
        shard: shard index.
        columns: the columns to decode (those the shard has, plus the selection's and ``scene_id``); None: all.
    """
    reader = dataset.open_shard(shard)
    if columns is None:
        return reader
    names = reader.schema.names
    fields = sorted({names.index(c) for c in (*columns, "scene_id", *SELECTION_COLUMNS) if c in names})
    handle = dataset.location.filesystem.open_input_file(dataset.shard_path(dataset.shards[shard]))
    return pa.ipc.open_file(handle, options=pa.ipc.IpcReadOptions(included_fields=fields))


def rank_and_world() -> tuple[int, int]:
    """(rank, world size) of ``torch.distributed`` when it is initialised, else (0, 1)."""
    if dist.is_available() and dist.is_initialized():
        return dist.get_rank(), dist.get_world_size()
    return 0, 1


def reader_slot(ranks: tuple[int, int] | None = None) -> tuple[int, int]:
    """(this reader's index, number of readers) over DDP ranks x DataLoader workers.

    Args:
        ranks: (rank, world size); None asks ``torch.distributed`` (which a spawned DataLoader worker cannot).
    """
    rank, world = rank_and_world() if ranks is None else ranks
    info = get_worker_info()
    wid, workers = (info.id, info.num_workers) if info is not None else (0, 1)
    return rank * workers + wid, world * workers


class ShardStream(IterableDataset[Batch]):
    """Batches of selected rows from a dataset URI; see the module docstring.

    Args:
        uri: dataset directory or filesystem URI.
        batch_size: rows per batch.
        selection: which rows.
        shuffle: shuffle units per epoch and rows within a buffer.
        seed: shuffle seed (combined with the epoch).
        bev: rasterize the baselines' BEV image.
        scene_filter: restrict to (or exclude) scenes, e.g. a validation hold-out.
        shuffle_buffer: record batches per shuffle group.
        drop_last: drop each reader's final short batch.
        cache_bytes: keep up to this many bytes of decoded, filtered record batches in memory per reader, so
            later epochs skip reading and decompressing (0: off). Workers keep their cache across epochs only
            with persistent workers (:func:`make_loader` makes them persistent).
        bev_cache_bytes: with ``bev``, keep up to this many bytes of rendered BEV rasters per reader
            (:class:`~goalnet_model.bev_cache.BevCache`: sparse and lossless, under 10 kB a real nuScenes-mini
            row at the default 48 px), keyed by row, so later epochs decode a row's raster instead of drawing it;
            batches are bit-identical with and without it (0: off). Kept across epochs like ``cache_bytes``.
        verify: check the dataset against its manifest now (see the module docstring); False is the opt-out.
        across_ranks: under ``torch.distributed``, each rank reads its own share (the default, for training);
            False: this process reads every selected row (rank 0's validation, anchors every rank computes).

    Raises:
        DatasetIntegrityError: with ``verify``, a shard or the manifest does not match.
    """

    def __init__(
        self,
        uri: str,
        batch_size: int,
        selection: Selection = Selection.TRAIN,
        shuffle: bool = False,
        seed: int = 0,
        bev: BevConfig | None = None,
        scene_filter: SceneFilter | None = None,
        shuffle_buffer: int = 8,
        drop_last: bool = False,
        cache_bytes: int = 0,
        verify: bool = True,
        across_ranks: bool = True,
        bev_cache_bytes: int = 0,
    ) -> None:
        super().__init__()
        if batch_size < 1:
            raise ValueError(f"ShardStream: batch_size must be >= 1, got {batch_size}")
        if cache_bytes < 0 or bev_cache_bytes < 0:
            raise ValueError(f"ShardStream: cache sizes must be >= 0, got {cache_bytes}, {bev_cache_bytes}")
        self.uri = uri
        self.dataset = open_dataset(uri, verify=verify)  # checks the manifest's schema version now, in the parent
        self.dataset.verify_all()  # and every shard, before a row is used (hashed once per process)
        self.batch_size = batch_size
        self.selection = selection
        self.shuffle = shuffle
        self.seed = seed
        self.bev = bev
        self.scene_filter = scene_filter or SceneFilter()
        self.shuffle_buffer = shuffle_buffer
        self.drop_last = drop_last
        self.epoch = 0
        self.cache_bytes = cache_bytes
        self.ranks = rank_and_world() if across_ranks else (0, 1)  # taken here: workers get a copy
        self._cache: dict[tuple[int, int, tuple[str, ...] | None, bool], pa.RecordBatch] = {}
        self._cached_bytes = 0
        self.bev_cache_bytes = bev_cache_bytes
        self._bev_cache: BevCache | None = None  # made on first use, in the process (worker) that uses it
        self._bev_done: set[tuple[int, int]] = set()  # record batches whose selected rows are all in the cache
        self._bev_pending: dict[int, NDArray[np.float32]] = {}  # drawn rasters past the budget, until yielded
        # row keys: (record batch number over the whole dataset) << 32 | row in that record batch
        self._unit_base = np.cumsum([0, *(s.record_batches for s in self.dataset.shards)], dtype=np.int64)
        self._worker_iterations = 0

    def set_epoch(self, epoch: int) -> None:
        """Reshuffle for a new epoch (call before iterating; workers get a copy at iterator creation)."""
        self.epoch = epoch

    def _current_epoch(self) -> int:
        """The epoch to shuffle for: ``set_epoch``'s in the main process; persistent workers count their own."""
        if get_worker_info() is None:
            return self.epoch
        epoch = self.epoch + self._worker_iterations
        self._worker_iterations += 1
        return epoch

    def units(self, slot: int, readers: int, epoch: int | None = None) -> list[tuple[int, int]]:
        """The (shard, record batch) pairs this reader reads, in reading order."""
        rng = np.random.default_rng([self.seed, self.epoch if epoch is None else epoch])
        shards = [i for i, s in enumerate(self.dataset.shards) if self.scene_filter.wants_shard(s.scenes)]
        if self.shuffle:
            shards = [shards[i] for i in rng.permutation(len(shards))]
        if len(shards) >= readers:
            mine = [(i, b) for i in shards[slot::readers] for b in range(self.dataset.shards[i].record_batches)]
        else:
            every = [(i, b) for i in shards for b in range(self.dataset.shards[i].record_batches)]
            mine = every[slot::readers]
        if self.shuffle:
            mine = [mine[i] for i in rng.permutation(len(mine))]
        return mine

    def _open(self, shard: int, columns: tuple[str, ...] | None) -> pa.ipc.RecordBatchFileReader:
        return open_columns(self.dataset, shard, columns)

    def iter_tables(self, columns: Sequence[str] | None = None) -> Iterator[pa.Table]:
        """Selected rows of this reader, as tables of ``batch_size`` rows (the last may be short).

        Args:
            columns: decode only these columns (and the selection's, and ``scene_id``); None: every column.
                The rows and their order do not depend on it.
        """
        yield from self._iter_tables(columns, keyed=False)

    def _iter_tables(self, columns: Sequence[str] | None, keyed: bool) -> Iterator[pa.Table]:
        """:meth:`iter_tables`; ``keyed`` (the BEV cache's path) also draws each record batch's BEV rasters.

        Keyed, the tables carry the int64 column :data:`ROW_KEY` (``_unit_base``) and only ``columns`` (the
        batch's own, no map context): a record batch read with the map columns has the rasters of its selected
        rows drawn at once (those the BEV cache lacks) and stored in the cache, or, past its budget, held in
        ``_bev_pending`` until the row is yielded; once every selected row of a record batch is in the cache it
        is read (and kept in the row cache) without the map columns.
        """
        wanted = None if columns is None else tuple(columns)
        wide = batch_columns(self.bev) if keyed else wanted
        slot, readers = reader_slot(self.ranks)
        epoch = self._current_epoch()
        rng = np.random.default_rng([self.seed, epoch, slot])
        units = self.units(slot, readers, epoch)
        readers_open: dict[tuple[int, tuple[str, ...] | None], pa.ipc.RecordBatchFileReader] = {}
        carry: pa.Table | None = None
        for start in range(0, len(units), self.shuffle_buffer):
            parts: list[pa.RecordBatch] = []
            kept: list[NDArray[np.int64] | None] = []  # the selected rows of each part; None: all of them
            for shard, b in units[start : start + self.shuffle_buffer]:
                cached = self._cache.get((shard, b, wanted, keyed))
                if cached is not None:
                    parts.append(cached)
                    kept.append(None)
                    continue
                read = wanted if not keyed or (shard, b) in self._bev_done else wide
                if (shard, read) not in readers_open:
                    readers_open[(shard, read)] = self._open(shard, read)
                rb = self.dataset.get_batch(readers_open[(shard, read)], shard, b)
                if keyed:
                    key0 = int(self._unit_base[shard] + b) << 32
                    rb = rb.append_column(ROW_KEY, pa.array(key0 + np.arange(rb.num_rows, dtype=np.int64)))
                keep = selection_mask(rb, self.selection)
                scene_keep = self.scene_filter.mask(rb)
                if scene_keep is not None:
                    keep = pc.and_(keep, scene_keep)
                if self.shuffle and not self.cache_bytes and not keyed:
                    # the shuffle's take below copies the selected rows anyway: no filtered copy first
                    kept.append(np.flatnonzero(np.asarray(keep.to_numpy(zero_copy_only=False), dtype=bool)))
                    parts.append(rb)
                    continue
                rb = rb.filter(keep)
                if keyed and read is not wanted:
                    rb = self._draw_bev(shard, b, rb, wanted)
                if (not keyed or (shard, b) in self._bev_done) and self._cached_bytes + rb.nbytes <= self.cache_bytes:
                    self._cache[(shard, b, wanted, keyed)] = rb
                    self._cached_bytes += rb.nbytes
                parts.append(rb)
                kept.append(None)
            if sum(rb.num_rows if k is None else len(k) for rb, k in zip(parts, kept, strict=True)) == 0:
                continue
            if carry is not None and carry.num_rows:
                carried = carry.to_batches()
                parts, kept = [*carried, *parts], [*(None for _ in carried), *kept]
            table = pa.Table.from_batches(parts, schema=parts[0].schema)
            if any(k is not None for k in kept):  # the selected rows of the buffer, in order, as row numbers
                first = np.cumsum([0, *(rb.num_rows for rb in parts)])
                rows = np.concatenate(
                    [
                        first[i] + (np.arange(rb.num_rows) if k is None else k)
                        for i, (rb, k) in enumerate(zip(parts, kept, strict=True))
                    ]
                )
                table = table.take(pa.array(rows[rng.permutation(len(rows))]))  # == filter, then take(permutation)
            elif self.shuffle:
                table = table.take(pa.array(rng.permutation(table.num_rows)))
            full = table.num_rows // self.batch_size * self.batch_size
            for i in range(0, full, self.batch_size):
                yield table.slice(i, self.batch_size)
            carry = table.slice(full)
        if carry is not None and carry.num_rows and not self.drop_last:
            yield carry

    def _draw_bev(self, shard: int, b: int, rb: pa.RecordBatch, narrow: tuple[str, ...] | None) -> pa.RecordBatch:
        """Draw the rasters of ``rb``'s selected rows that the BEV cache lacks and keep them.

        Returns ``rb`` without the columns only the raster reads (in the order a narrow read gives them).
        """
        assert self.bev is not None and self._bev_cache is not None
        cache = self._bev_cache
        keys = np.asarray(rb.column(ROW_KEY).to_numpy(), dtype=np.int64)
        todo = np.flatnonzero([int(k) not in cache and int(k) not in self._bev_pending for k in keys.tolist()])
        if len(todo):  # all misses: the cache renders them once and stores what its budget allows
            image = cache.rasters(pa.Table.from_batches([rb]).take(pa.array(todo)), keys[todo], render_bev)
            for i, k in enumerate(keys[todo].tolist()):
                if k not in cache:
                    self._bev_pending[k] = image[i]
        if all(int(k) in cache for k in keys.tolist()):
            self._bev_done.add((shard, b))
        if narrow is None:
            return rb
        names = {*narrow, "scene_id", *SELECTION_COLUMNS, ROW_KEY}
        return rb.select([n for n in rb.schema.names if n in names])

    def __iter__(self) -> Iterator[Batch]:
        columns = batch_columns(self.bev)  # the columns the batch reads, no others
        if self.bev is None or not self.bev_cache_bytes:
            for table in self.iter_tables(columns):
                yield batch_from_arrow(table, self.bev)
            return
        if self._bev_cache is None:
            self._bev_cache = BevCache(self.bev, self.bev_cache_bytes)
        self._bev_pending.clear()
        for table in self._iter_tables(batch_columns(None), keyed=True):
            keys = np.asarray(table.column(ROW_KEY).to_numpy(), dtype=np.int64)
            table = table.drop_columns([ROW_KEY]).combine_chunks()
            image = self._bev_cache.lookup(keys, self._bev_pending)
            yield batch_from_arrow(table, self.bev, bev_image=image)


def make_loader(stream: ShardStream, num_workers: int = 0) -> DataLoader[Batch]:
    """A DataLoader over a stream (batches are built by the stream, so ``batch_size=None``)."""
    return DataLoader(
        stream,
        batch_size=None,
        num_workers=num_workers,
        persistent_workers=num_workers > 0,
        prefetch_factor=4 if num_workers > 0 else None,
    )


def resolve_device(name: str) -> torch.device:
    """``auto`` (CUDA when available), ``cpu`` or ``cuda``."""
    if name == "auto":
        return torch.device("cuda" if torch.cuda.is_available() else "cpu")
    if name not in ("cpu", "cuda") and not name.startswith("cuda:"):
        raise ValueError(f"device must be auto, cpu or cuda, got {name!r}")
    if name.startswith("cuda") and not torch.cuda.is_available():
        raise ValueError("device cuda requested but torch.cuda.is_available() is False")
    return torch.device(name)
