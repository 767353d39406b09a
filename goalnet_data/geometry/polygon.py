"""Small vectorized polygon and segment geometry (no shapely dependency).

Polygons are (V, 2) float64 vertex arrays, closed implicitly (the last vertex connects to the first);
holes are not represented.
"""

from __future__ import annotations

import numpy as np
from numpy.typing import ArrayLike, NDArray

_F64 = NDArray[np.float64]
_I64 = NDArray[np.int64]
Box = tuple[float, float, float, float]
"""An axis-aligned window ``(x0, x1, y0, y1)``."""


def points_in_polygon(points: ArrayLike, polygon: ArrayLike) -> NDArray[np.bool_]:
    """Even-odd (ray casting) point-in-polygon test.

    Args:
        points: (P, 2) query points.
        polygon: (V, 2) vertices, V >= 3.

    Returns:
        (P,) bool, True for points inside (points exactly on an edge may go either way).
    """
    p = np.asarray(points, dtype=np.float64).reshape(-1, 2)
    v = np.asarray(polygon, dtype=np.float64).reshape(-1, 2)
    if len(v) < 3:
        return np.zeros(len(p), dtype=bool)
    a = v[None, :, :]  # (1, V, 2)
    b = np.roll(v, -1, axis=0)[None, :, :]
    px = p[:, None, 0]
    py = p[:, None, 1]
    straddles = (a[..., 1] > py) != (b[..., 1] > py)  # (P, V)
    dy = b[..., 1] - a[..., 1]
    safe = np.where(dy == 0, 1.0, dy)
    x_cross = a[..., 0] + (py - a[..., 1]) * (b[..., 0] - a[..., 0]) / safe
    crossings = straddles & (px < x_cross)
    out: NDArray[np.bool_] = (crossings.sum(axis=1) % 2) == 1
    return out


def distance_to_polygon(points: ArrayLike, polygon: ArrayLike) -> NDArray[np.float64]:
    """Distance from each point to the polygon area (0 inside).

    Args:
        points: (P, 2) query points.
        polygon: (V, 2) vertices, V >= 1.

    Returns:
        (P,) float64 distances, metres.
    """
    p = np.asarray(points, dtype=np.float64).reshape(-1, 2)
    v = np.asarray(polygon, dtype=np.float64).reshape(-1, 2)
    a = v[None, :, :]
    b = np.roll(v, -1, axis=0)[None, :, :]
    ab = b - a
    ap = p[:, None, :] - a
    denom = np.maximum((ab**2).sum(-1), 1e-300)
    t = np.clip((ap * ab).sum(-1) / denom, 0.0, 1.0)
    closest = a + t[..., None] * ab
    d = np.hypot(*(p[:, None, :] - closest).transpose(2, 0, 1)).min(axis=1)
    out: NDArray[np.float64] = np.where(points_in_polygon(p, v), 0.0, d)
    return out


def clip_polygons(verts: _F64, offsets: _I64, box: tuple[float, float, float, float]) -> tuple[_F64, _I64]:
    """Sutherland-Hodgman clip of many polygons to the box (``box`` = x0, x1, y0, y1) at once.

    (V, 2) vertices and (P + 1,) offsets in, the same for the clips out: polygon p is
    ``verts[offsets[p]:offsets[p + 1]]``, and its clip (which may have fewer than 3 vertices; empty when nothing is
    left) is what the one-vertex-at-a-time loop gives: per window edge, vertex i emits itself when inside, then the
    crossing of edge (i, i+1) when that edge crosses the clip line (the tests keep that loop as the oracle).
    """
    x0, x1, y0, y1 = box
    out, off = verts, np.asarray(offsets, dtype=np.int64)
    for axis, limit, keep_below in ((0, x1, True), (0, x0, False), (1, y1, True), (1, y0, False)):
        if len(out) == 0:
            break
        sizes = np.diff(off)
        owner = np.repeat(np.arange(len(sizes)), sizes)
        nxt_i = np.arange(1, len(out) + 1)
        last = off[1:][sizes > 0] - 1
        nxt_i[last] = off[:-1][sizes > 0]  # each polygon's last vertex is followed by its first
        v = out[:, axis] - limit
        inside = v <= 0 if keep_below else v >= 0
        nxt = out[nxt_i]
        cross = inside != inside[nxt_i]
        with np.errstate(divide="ignore", invalid="ignore"):  # t is only used where the edge crosses
            t = v / (v - v[nxt_i])
            hit = out + t[:, None] * (nxt - out)
        both = np.empty((len(out), 2, 2))
        both[:, 0] = out
        both[:, 1] = hit
        keep = np.stack([inside, cross], axis=1)
        out = both[keep]
        new_sizes = np.bincount(owner, weights=keep.sum(axis=1), minlength=len(sizes)).astype(np.int64)
        off = np.concatenate([[0], np.cumsum(new_sizes)]).astype(np.int64)
    return out, off


def clip_polygon(poly: _F64, box: tuple[float, float, float, float]) -> _F64:
    """:func:`clip_polygons` of one (M, 2) polygon (used to tile large source polygons)."""
    verts, _ = clip_polygons(np.asarray(poly, dtype=np.float64), np.array([0, len(poly)], dtype=np.int64), box)
    return verts


def clip_segments(a: _F64, b: _F64, box: Box) -> tuple[_F64, _F64, NDArray[np.bool_]]:
    """Liang-Barsky: segments a -> b (S, 2) against ``[x0, x1] x [y0, y1]``: ``(t0, t1, hit)`` each (S,).

    The clipped segment is ``a + t (b - a)`` for t in ``[t0, t1]``; ``hit`` is False where it misses the box.
    """
    x0, x1, y0, y1 = box
    d = b - a
    p = np.stack([-d[:, 0], d[:, 0], -d[:, 1], d[:, 1]], axis=1)  # (S, 4)
    q = np.stack([a[:, 0] - x0, x1 - a[:, 0], a[:, 1] - y0, y1 - a[:, 1]], axis=1)  # (S, 4)
    zero = p == 0
    with np.errstate(divide="ignore", invalid="ignore"):
        r = np.where(zero, 0.0, q / np.where(zero, 1.0, p))
    t0 = np.max(np.where(p < 0, r, 0.0), axis=1, initial=0.0)
    t1 = np.min(np.where(p > 0, r, 1.0), axis=1, initial=1.0)
    outside_parallel = (zero & (q < 0)).any(axis=1)
    return t0, t1, (t0 <= t1) & ~outside_parallel


_NEAR_SLACK_M = 1.0
"""Margin of :func:`near_boxes`' coarse test: far above the rounding of the exact per-row test it precedes."""


def near_boxes(bbox: _F64, pose: _F64, reach_m: float) -> _I64:
    """(ascending) indices of the boxes ``[x0, y0, x1, y1]`` within ``reach_m`` (+ slack) of the poses' bounding box.

    A box farther than that from the box around all poses is farther than ``reach_m`` from each pose, so the exact
    per-row test drops it anyway: this only saves that test the rows x boxes work of the far ones.
    """
    lo, hi = np.fmin.reduce(pose[:, :2], axis=0), np.fmax.reduce(pose[:, :2], axis=0)  # NaN rows: dropped per row
    dx = np.maximum(np.maximum(bbox[:, 0] - hi[0], lo[0] - bbox[:, 2]), 0.0)
    dy = np.maximum(np.maximum(bbox[:, 1] - hi[1], lo[1] - bbox[:, 3]), 0.0)
    out: _I64 = np.flatnonzero(np.hypot(dx, dy) <= reach_m + _NEAR_SLACK_M)
    return out
