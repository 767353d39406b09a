"""A bounded in-memory cache of rendered BEV rasters, keyed by row, for the streaming loader.

A row's BEV raster (:mod:`goalnet_model.bev`) is a pure function of the row and the :class:`BevConfig`, so a
training stream renders each row once and reuses the raster in later epochs. The BEV augmentation
(:func:`goalnet_model.augment.bev_augment`) works on the rendered batch after the loader, so it needs no bypass:
every epoch still draws its own perturbation from the cached raster.

Storage is sparse and lossless: per row, the flat positions of the pixels whose bits are those of 1.0 (most of a
raster's drawn pixels: every binary channel), and the positions and float32 values of the other non-zero pixels
(lane directions, speeds, history fades; -0.0 and NaN included, by their bits). Decoding fills a zeroed raster, so
a cached raster is bit-identical to a fresh render whatever it holds. A real nuScenes-mini row takes 6-10 kB
(4,612 training rows: 29 MB; 48 px, 19 channels) instead of 175 kB. The cache stops admitting rows once its byte
budget is used up (rows already in it stay; the rest are rendered every epoch).
"""

from __future__ import annotations

from collections.abc import Callable
from typing import Any

import numpy as np
import pyarrow as pa
from numpy.typing import NDArray

from goalnet_model.config import BevConfig

_ONE_BITS = np.float32(1.0).view(np.uint32)

Renderer = Callable[[BevConfig, pa.Table], NDArray[np.float32]]


class _Arena:
    """An append-only flat array that grows by doubling."""

    def __init__(self, dtype: Any) -> None:
        self.data: NDArray[Any] = np.zeros(0, dtype=dtype)
        self.used = 0

    def append(self, values: NDArray[Any]) -> None:
        need = self.used + len(values)
        if need > len(self.data):
            grown = np.zeros(max(need, 2 * len(self.data), 4096), dtype=self.data.dtype)
            grown[: self.used] = self.data[: self.used]
            self.data = grown
        self.data[self.used : need] = values
        self.used = need

    def gather(self, start: NDArray[np.int64], count: NDArray[np.int64]) -> NDArray[Any]:
        """The spans ``[start, start + count)`` one after the other."""
        data = self.data
        out: NDArray[Any] = np.concatenate(
            [data[a : a + n] for a, n in zip(start.tolist(), count.tolist(), strict=True)] or [data[:0]]
        )  # slices: cheaper than an index array for a batch's few long spans
        return out


class BevCache:
    """Rendered BEV rasters of rows, by an int64 row key, within ``max_bytes``.

    Args:
        cfg: the raster configuration (the cache holds rasters of this one only).
        max_bytes: byte budget of the stored rasters (0: store nothing; every call renders).

    Attributes:
        stored_bytes: bytes held (positions and values; the per-row bookkeeping, 40 bytes a row, excluded).
        hits / misses: rows served from the cache / rendered, over the cache's life.
    """

    def __init__(self, cfg: BevConfig, max_bytes: int) -> None:
        if max_bytes < 0:
            raise ValueError(f"BevCache: max_bytes must be >= 0, got {max_bytes}")
        self.cfg = cfg
        self.max_bytes = max_bytes
        self.shape = (cfg.channels, cfg.size_px, cfg.size_px)
        self.row_size = cfg.channels * cfg.size_px * cfg.size_px
        pos_type = np.uint16 if self.row_size <= 1 << 16 else np.uint32
        self._ones = _Arena(pos_type)  # flat positions of the 1.0 pixels
        self._pos = _Arena(pos_type)  # flat positions of the other non-zero pixels
        self._val = _Arena(np.float32)  # and their values
        self._slot: dict[int, int] = {}  # key -> slot
        self._spans = _Arena(np.int64)  # 4 per slot: ones start, ones count, values start, values count
        self.stored_bytes = 0
        self.hits = 0
        self.misses = 0

    def __len__(self) -> int:
        return len(self._slot)

    def __contains__(self, key: object) -> bool:
        return key in self._slot

    def lookup(self, keys: NDArray[np.int64], pending: dict[int, NDArray[np.float32]]) -> NDArray[np.float32]:
        """The (B, C, P, P) rasters of ``keys``: decoded from the cache, or popped from ``pending``.

        Raises:
            KeyError: a key is in neither.
        """
        key_list = [int(k) for k in keys]
        slots = np.array([self._slot.get(k, -1) for k in key_list], dtype=np.int64)
        self.hits += int((slots >= 0).sum())
        if (slots >= 0).all():
            return self._decode(slots)
        out = np.empty((len(key_list), *self.shape), dtype=np.float32)
        hit = np.flatnonzero(slots >= 0)
        out[hit] = self._decode(slots[hit])
        for i in np.flatnonzero(slots < 0).tolist():
            out[i] = pending.pop(key_list[i])
        return out

    def rasters(self, table: pa.Table, keys: NDArray[np.int64], render: Renderer) -> NDArray[np.float32]:
        """The (B, C, P, P) float32 raster of every row of ``table`` (row i has key ``keys[i]``).

        Rows already stored are decoded; the others are rendered with ``render(cfg, rows)`` (one call for all of
        them) and stored while the budget allows.
        """
        rows = table.num_rows
        if len(keys) != rows:
            raise ValueError(f"BevCache: {len(keys)} keys for {rows} rows")
        key_list = [int(k) for k in keys]
        slots = np.array([self._slot.get(k, -1) for k in key_list], dtype=np.int64)
        miss = np.flatnonzero(slots < 0)
        self.misses += len(miss)
        self.hits += rows - len(miss)
        if len(miss) == rows:  # nothing stored: the render is the answer
            out = render(self.cfg, table)
            self._store(key_list, out)
            return out
        if not len(miss):  # the common case: the whole batch from the cache
            return self._decode(slots)
        hit = np.flatnonzero(slots >= 0)
        out = np.empty((rows, *self.shape), dtype=np.float32)
        out[hit] = self._decode(slots[hit])
        fresh = render(self.cfg, table.take(pa.array(miss)))
        out[miss] = fresh
        self._store([key_list[i] for i in miss.tolist()], fresh)
        return out

    def _decode(self, slots: NDArray[np.int64]) -> NDArray[np.float32]:
        """(S,) slots -> (S, C, P, P) float32 rasters: zeros, then the stored pixels."""
        n = len(slots)
        spans = self._spans.data.reshape(-1, 4)[slots]
        out = np.zeros(n * self.row_size, dtype=np.float32)
        base = np.arange(n, dtype=np.int64) * self.row_size
        index = self._ones.gather(spans[:, 0], spans[:, 1]).astype(np.int64)
        index += np.repeat(base, spans[:, 1])
        out[index] = 1.0
        index = self._pos.gather(spans[:, 2], spans[:, 3]).astype(np.int64)
        index += np.repeat(base, spans[:, 3])
        out[index] = self._val.gather(spans[:, 2], spans[:, 3])
        return out.reshape(n, *self.shape)

    def _store(self, keys: list[int], image: NDArray[np.float32]) -> None:
        """Keep the rasters of new ``keys`` (B,) / ``image`` (B, C, P, P) while the budget allows."""
        if self.stored_bytes >= self.max_bytes:
            return
        first: dict[int, int] = {}  # each new key once (its first row)
        for i, k in enumerate(keys):
            if k not in self._slot and k not in first:
                first[k] = i
        if not first:
            return
        sel = np.fromiter(first.values(), dtype=np.int64, count=len(first))
        code = np.ascontiguousarray(image[sel]).reshape(len(sel), -1).view(np.uint32)
        one = code == _ONE_BITS
        other = (code != 0) & ~one
        one_rows, one_pos = np.nonzero(one)
        val_rows, val_pos = np.nonzero(other)
        n_one = np.bincount(one_rows, minlength=len(sel))
        n_val = np.bincount(val_rows, minlength=len(sel))
        size = n_one * self._ones.data.itemsize + n_val * (self._pos.data.itemsize + 4)
        fits = int(np.searchsorted(np.cumsum(size), self.max_bytes - self.stored_bytes, side="right"))
        if fits == 0:
            return
        take_one = int(n_one[:fits].sum())
        take_val = int(n_val[:fits].sum())
        spans = np.empty((fits, 4), dtype=np.int64)
        spans[:, 0] = self._ones.used + np.cumsum(n_one[:fits]) - n_one[:fits]
        spans[:, 1] = n_one[:fits]
        spans[:, 2] = self._pos.used + np.cumsum(n_val[:fits]) - n_val[:fits]
        spans[:, 3] = n_val[:fits]
        self._ones.append(one_pos[:take_one].astype(self._ones.data.dtype))
        self._pos.append(val_pos[:take_val].astype(self._pos.data.dtype))
        self._val.append(code[val_rows[:take_val], val_pos[:take_val]].view(np.float32))
        slot0 = self._spans.used // 4
        self._spans.append(spans.reshape(-1))
        for j, k in enumerate(list(first)[:fits]):
            self._slot[k] = slot0 + j
        self.stored_bytes += int(size[:fits].sum())
