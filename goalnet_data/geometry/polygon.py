"""Small vectorized polygon predicates (no shapely dependency).

Polygons are (V, 2) float64 vertex arrays, closed implicitly (the last vertex connects to the first);
holes are not represented.
"""

from __future__ import annotations

import numpy as np
from numpy.typing import ArrayLike, NDArray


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
