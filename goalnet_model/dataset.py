"""A map-style torch ``Dataset`` over a shard dataset, next to the streaming :class:`~goalnet_model.loader.ShardStream`.

    from torch.utils.data import DataLoader
    from goalnet_model import GoalNetDataset, Selection, collate

    ds = GoalNetDataset("data/nuscenes-mini", selection=Selection.TRAIN)
    len(ds)                     # selected rows
    one = ds[0]                 # a Batch of one row (B = 1, N = its goal count, at least 1)
    loader = DataLoader(ds, batch_size=64, shuffle=True, num_workers=2, collate_fn=collate)

Each item is a :class:`~goalnet_model.batch.Batch` with ``B = 1`` made by the same row -> tensor code as the
streaming loader (:func:`~goalnet_model.batch.batch_from_arrow`); :func:`collate` concatenates items along B and
pads the goal dimension N to the largest, so ``collate([ds[i] for i in idx])`` equals ``batch_from_arrow`` of
those rows. Shards are opened through :func:`goalnet_data.shards.dataset.open_dataset` (so every check the
readers make applies), memory-mapped when local, once per process; the selected row positions are found at
construction from the few flag columns only. A random row costs decoding its zstd record batch
(``record_batch_rows`` rows, 64 by default); the last few decoded record batches are kept per process.
"""

from __future__ import annotations

import dataclasses
import os
from collections import OrderedDict
from collections.abc import Sequence
from typing import Any

import numpy as np
import pyarrow as pa
import pyarrow.compute as pc
import pyarrow.fs as pafs
import torch
from numpy.typing import NDArray
from torch import Tensor
from torch.utils.data import Dataset

from goalnet_data.shards.dataset import ShardDataset, open_dataset
from goalnet_model.batch import Batch, batch_columns, batch_from_arrow
from goalnet_model.config import BevConfig
from goalnet_model.loader import SceneFilter, Selection, open_columns, selection_mask

GOAL_FIELDS: frozenset[str] = frozenset(
    {"goal_paths_xy", "goal_paths_valid", "goal_rasters", "goal_rollouts_ac", "future_ac", "goal_mask", "target_goal"}
)
"""Batch fields whose dimension 1 is the goal dimension N (padded by :func:`collate`)."""

_INDEX_COLUMNS = ("scene_id", "has_full_future", "is_parked", "label_valid", "future_displacement_m")


def collate(items: Sequence[Batch]) -> Batch:
    """Concatenate batches along B, zero-padding the goal dimension N to the largest (``goal_mask`` False).

    Args:
        items: batches (typically :class:`GoalNetDataset` items of one row each); at least one.

    Returns:
        One batch of ``sum(len(b) for b in items)`` rows.

    Raises:
        ValueError: no items, or some items carry a BEV raster and others do not.
    """
    if not items:
        raise ValueError("collate: no items")
    n_max = max(int(b.goal_mask.shape[1]) for b in items)
    out: dict[str, Any] = {}
    for f in dataclasses.fields(Batch):
        values = [getattr(b, f.name) for b in items]
        if f.name == "bev":
            present = [v is not None for v in values]
            if any(present) and not all(present):
                raise ValueError("collate: some items have a BEV raster and others do not")
            out[f.name] = torch.cat(values) if all(present) else None
        elif isinstance(values[0], Tensor):
            if f.name in GOAL_FIELDS:
                values = [_pad_goals(v, n_max) for v in values]
            out[f.name] = torch.cat(values)
        else:
            out[f.name] = [x for v in values for x in v]
    return Batch(**out)


def _pad_goals(t: Tensor, n_max: int) -> Tensor:
    """(B, N, ...) -> (B, n_max, ...), zero (False) padded."""
    missing = n_max - int(t.shape[1])
    if missing == 0:
        return t
    pad = torch.zeros((t.shape[0], missing, *t.shape[2:]), dtype=t.dtype)
    return torch.cat([t, pad], dim=1)


class GoalNetDataset(Dataset[Batch]):
    """Selected rows of a dataset, by index; see the module docstring.

    Args:
        uri: dataset directory or filesystem URI.
        selection: which rows (App. B.1): ``TRAIN``, ``EVAL`` or ``ALL``.
        bev: also rasterize the baselines' BEV image per item.
        scene_filter: restrict to (or exclude) scenes.
        cache_batches: decoded record batches kept per process (0: none).

    Attributes:
        dataset: the opened :class:`~goalnet_data.shards.dataset.ShardDataset`.
        rows: (R, 3) int64 ``[shard, record batch, row in batch]`` of every selected row, in dataset order.
    """

    def __init__(
        self,
        uri: str,
        selection: Selection = Selection.TRAIN,
        bev: BevConfig | None = None,
        scene_filter: SceneFilter | None = None,
        cache_batches: int = 4,
    ) -> None:
        if cache_batches < 0:
            raise ValueError(f"GoalNetDataset: cache_batches must be >= 0, got {cache_batches}")
        self.uri = uri
        self.selection = selection
        self.bev = bev
        self.scene_filter = scene_filter or SceneFilter()
        self.cache_batches = cache_batches
        self.dataset = _memory_mapped(open_dataset(uri))
        self._readers: dict[int, pa.ipc.RecordBatchFileReader] = {}
        self._projected: dict[int, pa.ipc.RecordBatchFileReader] = {}  # decoding only the batch's columns
        self._decoded: OrderedDict[tuple[int, int], pa.RecordBatch] = OrderedDict()
        self._pid = os.getpid()
        self.rows = self._index()

    def _index(self) -> NDArray[np.int64]:
        parts: list[NDArray[np.int64]] = []
        for shard, info in enumerate(self.dataset.shards):
            if not self.scene_filter.wants_shard(info.scenes):
                continue
            names = self._reader(shard).schema.names  # open_shard first: every check it makes applies
            projection = pa.ipc.IpcReadOptions(included_fields=[names.index(c) for c in _INDEX_COLUMNS])
            with self.dataset.location.filesystem.open_input_file(self.dataset.shard_path(info)) as fh:
                flags = pa.ipc.open_file(fh, options=projection)
                for b in range(flags.num_record_batches):
                    rb = self.dataset.get_batch(flags, shard, b)  # validated, errors as one line
                    keep = selection_mask(rb, self.selection)
                    scene_keep = self.scene_filter.mask(rb)
                    if scene_keep is not None:
                        keep = pc.and_(keep, scene_keep)
                    where = np.flatnonzero(np.asarray(keep.to_numpy(zero_copy_only=False), dtype=bool))
                    block = np.empty((len(where), 3), dtype=np.int64)
                    block[:, 0], block[:, 1], block[:, 2] = shard, b, where
                    parts.append(block)
        return np.concatenate(parts) if parts else np.zeros((0, 3), dtype=np.int64)

    def __len__(self) -> int:
        return int(self.rows.shape[0])

    def __getitem__(self, index: int) -> Batch:
        """Row ``index`` of the selection as a :class:`Batch` of one (negative indices count from the end)."""
        n = len(self)
        i = int(index)
        if not -n <= i < n:
            raise IndexError(f"GoalNetDataset: index {index} out of range for {n} rows")
        shard, b, row = (int(v) for v in self.rows[i])
        return batch_from_arrow(self._record_batch(shard, b).slice(row, 1), self.bev)

    def __getstate__(self) -> dict[str, Any]:
        """Open readers and decoded batches stay in the process that made them (spawned workers reopen)."""
        state = self.__dict__.copy()
        state["_readers"], state["_projected"], state["_decoded"] = {}, {}, OrderedDict()
        return state

    def _reader(self, shard: int) -> pa.ipc.RecordBatchFileReader:
        if self._pid != os.getpid():  # a forked worker: its own readers and cache
            self._readers, self._projected, self._decoded, self._pid = {}, {}, OrderedDict(), os.getpid()
        reader = self._readers.get(shard)
        if reader is None:
            reader = self._readers[shard] = self.dataset.open_shard(shard)
        return reader

    def _record_batch(self, shard: int, b: int) -> pa.RecordBatch:
        self._reader(shard)  # verified (and a forked worker's state reset) before anything is decoded
        reader = self._projected.get(shard)
        if reader is None:
            reader = self._projected[shard] = open_columns(self.dataset, shard, batch_columns(self.bev))
        key = (shard, b)
        rb = self._decoded.get(key)
        if rb is not None:
            self._decoded.move_to_end(key)
            return rb
        rb = self.dataset.get_batch(reader, shard, b)  # validated like the stream's batches
        if self.cache_batches:
            self._decoded[key] = rb
            while len(self._decoded) > self.cache_batches:
                self._decoded.popitem(last=False)
        return rb


def _memory_mapped(ds: ShardDataset) -> ShardDataset:
    """The same dataset read through memory maps when it is on the local filesystem."""
    if isinstance(ds.location.filesystem, pafs.LocalFileSystem):
        return dataclasses.replace(
            ds, location=dataclasses.replace(ds.location, filesystem=pafs.LocalFileSystem(use_mmap=True))
        )
    return ds
