"""Polylines: validation, arc length, fixed-spacing resampling and signed curvature.

A polyline is a ``(L, 2)`` float64 array (batched: ``(..., L, 2)``) with at least two points and no segment
shorter than :data:`MIN_SEGMENT_M`. Functions here raise ``ValueError`` on anything else.
"""

from __future__ import annotations

import numpy as np
from numpy.typing import ArrayLike, NDArray

from goalnet_data.geometry.transforms import wrap_angle

Array = NDArray[np.float64]

MIN_SEGMENT_M = 1e-6
"""Segments shorter than this (a micrometre) count as repeated points."""


def check_polyline(points: ArrayLike, name: str = "polyline") -> Array:
    """Validate and return a polyline as float64.

    Args:
        points: (..., L, 2) points.
        name: what to call the polyline in error messages.

    Returns:
        The points as a float64 array.

    Raises:
        ValueError: wrong shape, fewer than 2 points, non-finite values or a zero-length segment.
    """
    p = np.asarray(points, dtype=np.float64)
    if p.ndim < 2 or p.shape[-1] != 2:
        raise ValueError(f"{name}: expected shape (..., L, 2), got {p.shape}")
    if p.shape[-2] < 2:
        raise ValueError(f"{name}: needs at least 2 points, got {p.shape[-2]}")
    if not np.isfinite(p).all():
        raise ValueError(f"{name}: contains non-finite coordinates")
    seg = np.hypot(*np.moveaxis(np.diff(p, axis=-2), -1, 0))
    if (seg < MIN_SEGMENT_M).any():
        where = np.argwhere(seg < MIN_SEGMENT_M)[0]
        raise ValueError(
            f"{name}: zero-length segment (repeated point) at index {tuple(int(i) for i in where)}; "
            "use remove_repeated_points first"
        )
    return p


def remove_repeated_points(points: ArrayLike) -> Array:
    """Drop consecutive points closer than :data:`MIN_SEGMENT_M` to the last kept point.

    Args:
        points: (L, 2) points, L >= 0.

    Returns:
        (L', 2) float64 points with L' <= L; may have fewer than 2 points (the caller decides what that means).
    """
    p = np.asarray(points, dtype=np.float64).reshape(-1, 2)
    if len(p) < 2:
        return p.copy()
    keep = np.ones(len(p), dtype=bool)
    step = np.hypot(*np.diff(p, axis=0).T)
    if (step >= MIN_SEGMENT_M).all():
        return p.copy()
    last = p[0]
    for i in range(1, len(p)):  # rare path: only polylines that do contain repeats
        if np.hypot(*(p[i] - last)) < MIN_SEGMENT_M:
            keep[i] = False
        else:
            last = p[i]
    return p[keep]


def arc_lengths(points: ArrayLike) -> Array:
    """Cumulative arc length at each point.

    Args:
        points: (..., L, 2) valid polyline(s).

    Returns:
        (..., L) float64, starting at 0.
    """
    p = check_polyline(points)
    seg = np.hypot(*np.moveaxis(np.diff(p, axis=-2), -1, 0))
    zeros = np.zeros(seg.shape[:-1] + (1,))
    return np.concatenate([zeros, np.cumsum(seg, axis=-1)], axis=-1)


def resample_polyline(
    points: ArrayLike, spacing_m: float, start_m: float = 0.0, num_points: int | None = None
) -> tuple[Array, NDArray[np.bool_]]:
    """Sample a polyline at along-track ``start_m + j * spacing_m``, j = 0, 1, ...

    Args:
        points: (L, 2) valid polyline.
        spacing_m: sample spacing, > 0.
        start_m: along-track position of the first sample, in [0, length].
        num_points: number of samples. None: as many as fit on the polyline. Samples past the end are
            extrapolated along the last segment and marked invalid.

    Returns:
        ``(samples, valid)``: (N, 2) float64 and (N,) bool.

    Raises:
        ValueError: invalid polyline, spacing <= 0 or start outside the polyline.
    """
    p = check_polyline(points)
    if p.ndim != 2:
        raise ValueError(f"resample_polyline: expected one (L, 2) polyline, got {p.shape}")
    if not spacing_m > 0:
        raise ValueError(f"resample_polyline: spacing_m must be > 0, got {spacing_m}")
    cum = arc_lengths(p)
    total = float(cum[-1])
    if not 0.0 <= start_m <= total:
        raise ValueError(f"resample_polyline: start_m={start_m} outside [0, {total}]")
    if num_points is None:
        num_points = int(np.floor((total - start_m) / spacing_m + 1e-9)) + 1
    if num_points < 1:
        raise ValueError(f"resample_polyline: num_points must be >= 1, got {num_points}")
    s = start_m + spacing_m * np.arange(num_points, dtype=np.float64)
    valid = s <= total + 1e-9
    s_in = np.minimum(s, total)
    out = np.stack([np.interp(s_in, cum, p[:, 0]), np.interp(s_in, cum, p[:, 1])], axis=-1)
    over = s - s_in
    if (over > 0).any():
        direction = (p[-1] - p[-2]) / np.hypot(*(p[-1] - p[-2]))
        out = out + over[:, None] * direction
    return out, valid


def polyline_curvature(points: ArrayLike) -> Array:
    """Signed curvature (1/m, positive = turning left) at each point.

    At an interior point it is the turning angle between the adjacent segments divided by their mean length;
    the end points repeat their neighbour's value; a two-point polyline is straight.

    Args:
        points: (..., L, 2) valid polyline(s).

    Returns:
        (..., L) float64.
    """
    p = check_polyline(points)
    d = np.diff(p, axis=-2)
    seg = np.hypot(d[..., 0], d[..., 1])
    out = np.zeros(p.shape[:-1])
    if p.shape[-2] < 3:
        return out
    heading = np.arctan2(d[..., 1], d[..., 0])
    turn = wrap_angle(np.diff(heading, axis=-1))
    out[..., 1:-1] = turn / (0.5 * (seg[..., :-1] + seg[..., 1:]))
    out[..., 0] = out[..., 1]
    out[..., -1] = out[..., -2]
    return out
