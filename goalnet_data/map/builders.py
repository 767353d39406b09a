"""Small builders for lane geometry: straight lanes, circular arcs and junction connectors.

Used by hand-made test maps, benchmarks and procedural worlds. All functions return (K, 2) float64
centerlines without repeated points.
"""

from __future__ import annotations

import numpy as np
from numpy.typing import ArrayLike, NDArray

Array = NDArray[np.float64]


def straight(start: ArrayLike, end: ArrayLike, spacing_m: float = 1.0) -> Array:
    """A straight centerline from ``start`` to ``end`` with points at most ``spacing_m`` apart."""
    a = np.asarray(start, dtype=np.float64)
    b = np.asarray(end, dtype=np.float64)
    length = float(np.hypot(*(b - a)))
    if length <= 0 or not spacing_m > 0:
        raise ValueError(f"straight: need distinct end points and spacing_m > 0, got {a}, {b}, {spacing_m}")
    n = max(int(np.ceil(length / spacing_m)), 1) + 1
    t = np.linspace(0.0, 1.0, n)[:, None]
    out: Array = a + t * (b - a)
    return out


def arc(center: ArrayLike, radius_m: float, start_rad: float, end_rad: float, spacing_m: float = 1.0) -> Array:
    """A circular arc around ``center`` from polar angle ``start_rad`` to ``end_rad`` (CCW if end > start)."""
    c = np.asarray(center, dtype=np.float64)
    if not radius_m > 0 or start_rad == end_rad:
        raise ValueError(f"arc: need radius_m > 0 and distinct angles, got {radius_m}, {start_rad}, {end_rad}")
    length = abs(end_rad - start_rad) * radius_m
    n = max(int(np.ceil(length / spacing_m)), 2) + 1
    th = np.linspace(start_rad, end_rad, n)
    out: Array = c + radius_m * np.stack([np.cos(th), np.sin(th)], axis=-1)
    return out


def connector(start: ArrayLike, start_yaw: float, end: ArrayLike, end_yaw: float, spacing_m: float = 1.0) -> Array:
    """A smooth junction connector: a cubic Hermite curve between two poses.

    Args:
        start: (2,) start point.
        start_yaw: direction at the start, rad.
        end: (2,) end point.
        end_yaw: direction at the end, rad.
        spacing_m: approximate point spacing.

    Returns:
        (K, 2) centerline from ``start`` to ``end``.
    """
    p0 = np.asarray(start, dtype=np.float64)
    p1 = np.asarray(end, dtype=np.float64)
    chord = float(np.hypot(*(p1 - p0)))
    if chord <= 0:
        raise ValueError("connector: start and end coincide")
    m0 = chord * np.array([np.cos(start_yaw), np.sin(start_yaw)])
    m1 = chord * np.array([np.cos(end_yaw), np.sin(end_yaw)])
    n = max(int(np.ceil(1.6 * chord / spacing_m)), 2) + 1
    t = np.linspace(0.0, 1.0, n)[:, None]
    h00 = 2 * t**3 - 3 * t**2 + 1
    h10 = t**3 - 2 * t**2 + t
    h01 = -2 * t**3 + 3 * t**2
    h11 = t**3 - t**2
    out: Array = h00 * p0 + h10 * m0 + h01 * p1 + h11 * m1
    return out
