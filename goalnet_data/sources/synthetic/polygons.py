"""Small planar helpers for map polygons: offsets of posed polylines, rectangles, circles, convex hulls."""

from __future__ import annotations

import math

import numpy as np
from numpy.typing import NDArray

Array = NDArray[np.float64]


def offset_polyline(poses: Array, left_m: float) -> Array:
    """Points ``left_m`` to the left of posed points.

    Args:
        poses: (N, 3) ``[x, y, yaw]``.
        left_m: lateral offset, positive to the left of the heading.

    Returns:
        (N, 2) offset points.
    """
    p = np.asarray(poses, dtype=np.float64)
    return np.stack([p[:, 0] - left_m * np.sin(p[:, 2]), p[:, 1] + left_m * np.cos(p[:, 2])], axis=-1)


def rectangle(center: tuple[float, float] | Array, yaw_rad: float, length_m: float, width_m: float) -> Array:
    """(4, 2) corners (counter-clockwise) of a rectangle ``length_m`` along ``yaw_rad`` and ``width_m`` across."""
    c, s = math.cos(yaw_rad), math.sin(yaw_rad)
    hl, hw = length_m / 2, width_m / 2
    local = np.array([[-hl, -hw], [hl, -hw], [hl, hw], [-hl, hw]])
    rot = np.array([[c, -s], [s, c]])
    out: Array = local @ rot.T + np.asarray(center, dtype=np.float64)
    return out


def ring_polygon(center: Array, radius_m: float, n: int) -> Array:
    """(n, 2) regular polygon approximating a circle, counter-clockwise."""
    a = np.linspace(0.0, 2 * math.pi, n, endpoint=False)
    return np.stack([center[0] + radius_m * np.cos(a), center[1] + radius_m * np.sin(a)], axis=-1)


def convex_hull(points: Array) -> Array:
    """(H, 2) convex hull, counter-clockwise (Andrew's monotone chain)."""
    pts = sorted({(float(x), float(y)) for x, y in np.asarray(points, dtype=np.float64)})
    if len(pts) <= 2:
        return np.asarray(pts, dtype=np.float64).reshape(-1, 2)

    def cross(o: tuple[float, float], a: tuple[float, float], b: tuple[float, float]) -> float:
        return (a[0] - o[0]) * (b[1] - o[1]) - (a[1] - o[1]) * (b[0] - o[0])

    lower: list[tuple[float, float]] = []
    for p in pts:
        while len(lower) >= 2 and cross(lower[-2], lower[-1], p) <= 0:
            lower.pop()
        lower.append(p)
    upper: list[tuple[float, float]] = []
    for p in reversed(pts):
        while len(upper) >= 2 and cross(upper[-2], upper[-1], p) <= 0:
            upper.pop()
        upper.append(p)
    return np.asarray(lower[:-1] + upper[:-1], dtype=np.float64)


def lane_polygon(poses: Array, width_m: float) -> Array:
    """(2N, 2) outline of a lane of ``width_m`` around posed centerline points (left edge, then right reversed)."""
    left = offset_polyline(poses, width_m / 2)
    right = offset_polyline(poses, -width_m / 2)
    return np.concatenate([left, right[::-1]])
