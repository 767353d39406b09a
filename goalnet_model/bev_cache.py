"""A bounded in-memory cache of rendered BEV rasters, keyed by row, for the streaming loader.

A row's BEV raster (:mod:`goalnet_model.bev`) is a pure function of the row and the :class:`BevConfig`, so a
training stream renders each row once and reuses the raster in later epochs. The BEV augmentation
(:func:`goalnet_model.augment.bev_augment`) works on the rendered batch after the loader, so it needs no bypass:
every epoch still draws its own perturbation from the cached raster.

Storage is compact and lossless: the channels the renderer only ever writes 1.0 into (:func:`binary_channels`)
are bit-packed (1 bit a pixel), the others are kept as float32. A row whose "binary" channels hold any value whose
bits are not those of 0.0 or 1.0 (never, from this renderer; NaN, -0.0 or anything else would be) is stored whole
as float32 instead, so the decoded raster is always bit-identical to a fresh render. The cache stops admitting rows
once its byte budget is used up (rows already in it stay; the rest are rendered every epoch).
"""

from __future__ import annotations

from collections.abc import Callable

import numpy as np
import pyarrow as pa
from numpy.typing import NDArray

from goalnet_model.config import BevChannel, BevConfig

_ONE_BITS = np.float32(1.0).view(np.uint32)

Renderer = Callable[[BevConfig, pa.Table], NDArray[np.float32]]

_MAP_FLOAT_CHANNELS = (
    BevChannel.LANE_COS,
    BevChannel.LANE_SIN,
    BevChannel.NEIGHBOR_SPEED,
    BevChannel.NEIGHBOR_HISTORY,
    BevChannel.ACTOR_HISTORY,
)
_LEGACY_BINARY = (0, 1)  # goal paths, neighbour occupancy (speed / 10 and the faded history are not binary)


def binary_channels(cfg: BevConfig) -> tuple[int, ...]:
    """The channels of ``cfg``'s raster whose pixels are only ever 0.0 or 1.0 (bit-packed in the cache)."""
    if not cfg.map_context:
        return _LEGACY_BINARY
    return tuple(int(c) for c in BevChannel if c not in _MAP_FLOAT_CHANNELS)


class BevCache:
    """Rendered BEV rasters of rows, by an int64 row key, within ``max_bytes``.

    Args:
        cfg: the raster configuration (the cache holds rasters of this one only).
        max_bytes: byte budget of the stored rasters (0: store nothing; every call renders).

    Attributes:
        stored_bytes: bytes held (packed bits, float channels and whole rows kept as float32).
        hits / misses: rows served from the cache / rendered, over the cache's life.
    """

    def __init__(self, cfg: BevConfig, max_bytes: int) -> None:
        if max_bytes < 0:
            raise ValueError(f"BevCache: max_bytes must be >= 0, got {max_bytes}")
        self.cfg = cfg
        self.max_bytes = max_bytes
        self.channels = cfg.channels
        self.binary = np.array(binary_channels(cfg), dtype=np.int64)
        self.floats = np.array([c for c in range(self.channels) if c not in set(self.binary.tolist())], np.int64)
        self.plane = cfg.size_px * cfg.size_px
        self.bits_bytes = (self.channels * self.plane + 7) // 8  # every channel (float channels' bits 0)
        self.row_bytes = self.bits_bytes + len(self.floats) * self.plane * 4
        self._slot: dict[int, int] = {}  # key -> slot in the arenas (packed rows)
        self._whole: dict[int, NDArray[np.float32]] = {}  # key -> (C, P, P) float32, rows stored unpacked
        self._bits = np.zeros((0, self.bits_bytes), dtype=np.uint8)
        self._float = np.zeros((0, len(self.floats), cfg.size_px, cfg.size_px), dtype=np.float32)
        self._used = 0
        self.stored_bytes = 0
        self.hits = 0
        self.misses = 0

    def __len__(self) -> int:
        return len(self._slot) + len(self._whole)

    def rasters(self, table: pa.Table, keys: NDArray[np.int64], render: Renderer) -> NDArray[np.float32]:
        """The (B, C, P, P) float32 raster of every row of ``table`` (row i has key ``keys[i]``).

        Rows already stored are decoded; the others are rendered with ``render(cfg, rows)`` (one call for all of
        them) and stored while the budget allows.
        """
        p = self.cfg.size_px
        rows = table.num_rows
        if len(keys) != rows:
            raise ValueError(f"BevCache: {len(keys)} keys for {rows} rows")
        key_list = [int(k) for k in keys]
        slots = np.array([self._slot.get(k, -1) for k in key_list], dtype=np.int64)
        whole = [i for i, k in enumerate(key_list) if slots[i] < 0 and k in self._whole]
        miss = np.array([i for i, k in enumerate(key_list) if slots[i] < 0 and k not in self._whole], np.int64)
        self.misses += len(miss)
        self.hits += rows - len(miss)
        if len(miss) == rows:  # nothing stored: the render is the answer
            out = render(self.cfg, table)
            self._store(key_list, out)
            return out
        packed = np.flatnonzero(slots >= 0)
        if len(packed) == rows:  # the common case: the whole batch from the cache
            return self._decode(slots)
        out = np.empty((rows, self.channels, p, p), dtype=np.float32)
        if len(packed):
            out[packed] = self._decode(slots[packed])
        for i in whole:
            out[i] = self._whole[key_list[i]]
        if len(miss):
            fresh = render(self.cfg, table.take(pa.array(miss)))
            out[miss] = fresh
            self._store([key_list[i] for i in miss.tolist()], fresh)
        return out

    def _decode(self, slots: NDArray[np.int64]) -> NDArray[np.float32]:
        """(S,) arena slots -> (S, C, P, P) float32 rasters.

        The packed bits span every channel (the float channels' bits are 0), so one unpack and one contiguous
        uint8 -> float32 conversion make the whole raster; the float channels are copied over it.
        """
        p = self.cfg.size_px
        bits = np.unpackbits(self._bits[slots], axis=1, count=self.channels * self.plane)
        out: NDArray[np.float32] = bits.astype(np.float32).reshape(len(slots), self.channels, p, p)
        for j, c in enumerate(self.floats.tolist()):
            out[:, c] = self._float[slots, j]
        return out

    def _store(self, keys: list[int], image: NDArray[np.float32]) -> None:
        """Keep the rasters of new ``keys`` (B,) / ``image`` (B, C, P, P) while the budget allows."""
        room = (self.max_bytes - self.stored_bytes) // self.row_bytes
        if room <= 0 or not keys:
            return
        first: dict[int, int] = {}  # each new key once (its first row)
        for i, k in enumerate(keys):
            if k not in self._slot and k not in self._whole and k not in first:
                first[k] = i
        new = list(first.values())[: int(room)]
        if not new:
            return
        sel = np.array(new, dtype=np.int64)
        rows = image[sel]
        code = rows[:, self.binary].reshape(len(sel), -1).view(np.uint32)
        ok = ((code == 0) | (code == _ONE_BITS)).all(axis=1)  # exact bit patterns: -0.0 and NaN are not binary
        good = sel[ok]
        if len(good):
            need = self._used + len(good)
            if need > len(self._bits):
                self._grow(need)
            at = np.arange(self._used, need)
            ones = rows[ok].view(np.uint32) == _ONE_BITS
            ones[:, self.floats] = False
            self._bits[at] = np.packbits(ones.reshape(len(good), -1), axis=1)
            self._float[at] = image[good][:, self.floats]
            for i, slot in zip(good.tolist(), at.tolist(), strict=True):
                self._slot[keys[i]] = slot
            self._used = need
            self.stored_bytes += len(good) * self.row_bytes
        for i in sel[~ok].tolist():
            if self.stored_bytes + image[i].nbytes > self.max_bytes:
                break
            self._whole[keys[i]] = image[i].copy()
            self.stored_bytes += image[i].nbytes

    def _grow(self, need: int) -> None:
        capacity = max(self.max_bytes // self.row_bytes, 1)
        size = min(max(need, 2 * len(self._bits), 256), capacity)
        bits = np.zeros((size, self.bits_bytes), dtype=np.uint8)
        bits[: self._used] = self._bits[: self._used]
        floats = np.zeros((size, *self._float.shape[1:]), dtype=np.float32)
        floats[: self._used] = self._float[: self._used]
        self._bits, self._float = bits, floats
