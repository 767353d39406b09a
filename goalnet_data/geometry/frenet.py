"""The path-relative coordinate frame of the paper (Sec. 3.2, Eqs. 1-2) and its inverse.

For a path rho with points rho^0 .. rho^{L-1} (0-based here; the paper counts from 1) and a world point tau:

- the closest point ``rho~`` on the polyline is found over all segments; ``i`` is the index of the path point
  that precedes it, i.e. the segment it lies on. Ties go to the earlier segment, so a closest point at an
  interior vertex j belongs to segment j-1 and a closest point at the path end to the last segment
  (``i = L-2`` 0-based, the paper's ``L-1``);
- along-track ``a = s(rho^i) + |rho^i - rho~|`` where ``s`` is the arc length at a point. For paths sampled
  at a fixed spacing delta, ``s(rho^i) = i * delta`` exactly as Eq. 1 writes it;
- cross-track ``c = <tau - rho~, unit(rho^{i+1} - rho^i)_perp>`` with ``perp`` the +90 degree rotation, so
  ``c`` is positive to the left (Eq. 2).

A point beyond either end of the path projects onto that end (``a`` is clamped to [0, length]), exactly as
the closest-point definition implies. :func:`world_from_path` extends the first and last segments straight,
so that path-frame predictions past the path end still map back to the world.

Paths may be batched and padded: ``path_valid`` marks the valid points, which must form a prefix of at least
two points. Padding values are ignored.
"""

from __future__ import annotations

from typing import NamedTuple

import numpy as np
from numpy.typing import ArrayLike, NDArray

from goalnet_data.geometry.polyline import MIN_SEGMENT_M

Array = NDArray[np.float64]
IntArray = NDArray[np.int64]
BoolArray = NDArray[np.bool_]


_TIE_REL = 1e-14
"""Squared distances within this (relative, plus the same in m^2) of the minimum count as ties."""


class PathCoordinates(NamedTuple):
    """Path-frame coordinates of T points against a path, leading shape (...).

    Attributes:
        along_m: (..., T) along-track a.
        cross_m: (..., T) cross-track c, positive to the left.
        segment: (..., T) int64, the paper's i^t (0-based): the segment holding the closest point.
    """

    along_m: Array
    cross_m: Array
    segment: IntArray


class _Prepared(NamedTuple):
    path: Array  # (..., L, 2)
    seg_start: Array  # (..., S, 2)
    seg_vec: Array  # (..., S, 2)
    seg_len: Array  # (..., S), 1.0 where invalid
    seg_valid: BoolArray  # (..., S)
    cum: Array  # (..., L)
    n_valid: IntArray  # (...,)


def _prepare(path: ArrayLike, path_valid: ArrayLike | None, lead: tuple[int, ...]) -> _Prepared:
    p = np.asarray(path, dtype=np.float64)
    if p.ndim < 2 or p.shape[-1] != 2:
        raise ValueError(f"path: expected shape (..., L, 2), got {p.shape}")
    n_points = p.shape[-2]
    if n_points < 2:
        raise ValueError(f"path: needs at least 2 points, got {n_points}")
    p = np.broadcast_to(p, lead + (n_points, 2))
    if path_valid is None:
        valid = np.ones(lead + (n_points,), dtype=bool)
    else:
        valid = np.broadcast_to(np.asarray(path_valid, dtype=bool), lead + (n_points,))
    n_valid = valid.sum(axis=-1)
    if (n_valid < 2).any():
        raise ValueError("path: every path needs at least 2 valid points (a one-point path has no direction)")
    if (valid != (np.arange(n_points) < n_valid[..., None])).any():
        raise ValueError("path_valid: valid points must form a prefix of each path")
    seg_valid = valid[..., 1:]
    if not np.isfinite(np.where(valid[..., None], p, 0.0)).all():
        raise ValueError("path: contains non-finite coordinates")
    seg_vec = np.diff(p, axis=-2)
    seg_len = np.hypot(seg_vec[..., 0], seg_vec[..., 1])
    bad = seg_valid & ~(seg_len >= MIN_SEGMENT_M)
    if bad.any():
        where = tuple(int(i) for i in np.argwhere(bad)[0])
        raise ValueError(f"path: zero-length segment (repeated point) at {where}")
    seg_len = np.where(seg_valid, seg_len, 1.0)
    seg_vec = np.where(seg_valid[..., None], seg_vec, np.array([1.0, 0.0]))
    cum = np.concatenate([np.zeros(lead + (1,)), np.cumsum(np.where(seg_valid, seg_len, 0.0), axis=-1)], axis=-1)
    return _Prepared(p, p[..., :-1, :], seg_vec, seg_len, seg_valid, cum, n_valid.astype(np.int64))


def _points(points: ArrayLike, name: str) -> Array:
    q = np.asarray(points, dtype=np.float64)
    if q.ndim < 2 or q.shape[-1] != 2:
        raise ValueError(f"{name}: expected shape (..., T, 2), got {q.shape}")
    if not np.isfinite(q).all():
        raise ValueError(f"{name}: contains non-finite coordinates")
    return q


def path_from_world(
    points: ArrayLike, path: ArrayLike, path_valid: ArrayLike | None = None, extend_ends: bool = False
) -> PathCoordinates:
    """Project world points into the frame of a path (the paper's operator Pi_rho, Eqs. 1-2).

    Vectorized over T points and any leading batch shape: ``points`` (..., T, 2) against ``path`` (..., L, 2),
    leading shapes broadcast.

    Args:
        points: (..., T, 2) world points.
        path: (..., L, 2) path points.
        path_valid: (..., L) bool, valid prefix of each path; None means all valid.
        extend_ends: False (the paper's operator): points beyond an end project onto that end.
            True: the first and last segments are extended into rays, so such points get ``a < 0`` or
            ``a > length`` and :func:`world_from_path` inverts the projection everywhere.

    Returns:
        :class:`PathCoordinates` with arrays of shape (..., T).

    Raises:
        ValueError: degenerate paths (see module docstring) or non-finite points.
    """
    q_in = _points(points, "points")
    p_in = np.asarray(path, dtype=np.float64)
    lead = tuple(np.broadcast_shapes(q_in.shape[:-2], p_in.shape[:-2]))
    prep = _prepare(p_in, path_valid, lead)
    q = np.broadcast_to(q_in, lead + q_in.shape[-2:])
    origin = prep.path[..., :1, :]  # local origin keeps the expanded distance formula well conditioned
    q = q - origin  # (..., T, 2)
    s0 = prep.seg_start - origin  # (..., S, 2)
    v = prep.seg_vec  # (..., S, 2)
    len2 = prep.seg_len**2  # (..., S)
    qv = q @ np.swapaxes(v, -1, -2)  # (..., T, S)
    sv = np.einsum("...si,...si->...s", s0, v)[..., None, :]  # (..., 1, S)
    qsv = qv - sv  # (q - s0) . v
    if extend_ends:
        seg_idx = np.arange(v.shape[-2])
        lower = np.where(seg_idx == 0, -np.inf, 0.0)  # (S,)
        upper = np.where(seg_idx == (prep.n_valid[..., None] - 2), np.inf, 1.0)  # (..., S)
        t = np.clip(qsv / len2[..., None, :], lower, upper[..., None, :])
    else:
        t = np.clip(qsv / len2[..., None, :], 0.0, 1.0)  # (..., T, S)
    # exact squared distance to the closest point of every segment (component-wise, no cancellation)
    dx = q[..., :, None, 0] - (s0[..., None, :, 0] + t * v[..., None, :, 0])  # (..., T, S)
    dy = q[..., :, None, 1] - (s0[..., None, :, 1] + t * v[..., None, :, 1])
    dist2 = dx * dx + dy * dy
    dist2 = np.where(prep.seg_valid[..., None, :], dist2, np.inf)
    # first segment within rounding of the minimum: ties (a point equidistant from two parts of the path,
    # or a closest point on a shared vertex) go to the earlier segment
    best = dist2.min(axis=-1, keepdims=True)
    k = np.argmax(dist2 <= best + _TIE_REL * (1.0 + best), axis=-1)  # (..., T)
    tk = np.take_along_axis(t, k[..., None], axis=-1)[..., 0]
    s0k = np.take_along_axis(s0, k[..., None], axis=-2)
    vk = np.take_along_axis(v, k[..., None], axis=-2)
    lk = np.take_along_axis(prep.seg_len, k, axis=-1)
    ck = np.take_along_axis(prep.cum, k, axis=-1)
    closest = s0k + tk[..., None] * vk
    d = q - closest
    along = ck + tk * lk
    cross = (vk[..., 0] * d[..., 1] - vk[..., 1] * d[..., 0]) / lk
    return PathCoordinates(along, cross, k.astype(np.int64))


def world_from_path(
    along_m: ArrayLike, cross_m: ArrayLike, path: ArrayLike, path_valid: ArrayLike | None = None
) -> Array:
    """Map path-frame coordinates back to the world: the inverse of :func:`path_from_world`.

    ``(a, c)`` maps to the point at arc length ``a`` on the path plus ``c`` times the left normal of the segment
    holding it. ``a`` outside [0, length] continues the first or last segment in a straight line.

    Args:
        along_m: (..., T) along-track.
        cross_m: (..., T) cross-track, same shape as ``along_m``.
        path: (..., L, 2) path points, leading shape broadcasting with ``along_m``'s.
        path_valid: (..., L) valid prefix; None means all valid.

    Returns:
        (..., T, 2) world points.
    """
    a_in = np.asarray(along_m, dtype=np.float64)
    c_in = np.asarray(cross_m, dtype=np.float64)
    if a_in.shape != c_in.shape or a_in.ndim < 1:
        raise ValueError(f"along_m and cross_m: expected equal shapes (..., T), got {a_in.shape}, {c_in.shape}")
    if not (np.isfinite(a_in).all() and np.isfinite(c_in).all()):
        raise ValueError("along_m / cross_m: contain non-finite values")
    p_in = np.asarray(path, dtype=np.float64)
    lead = tuple(np.broadcast_shapes(a_in.shape[:-1], p_in.shape[:-2]))
    prep = _prepare(p_in, path_valid, lead)
    a = np.broadcast_to(a_in, lead + a_in.shape[-1:])
    c = np.broadcast_to(c_in, lead + c_in.shape[-1:])
    n_points = prep.path.shape[-2]
    cum_valid = np.where(np.arange(n_points) < prep.n_valid[..., None], prep.cum, np.inf)  # (..., L)
    k = (cum_valid[..., None, :] <= a[..., None]).sum(axis=-1) - 1  # (..., T)
    k = np.clip(k, 0, prep.n_valid[..., None] - 2)
    s0k = np.take_along_axis(prep.seg_start, k[..., None], axis=-2)
    vk = np.take_along_axis(prep.seg_vec, k[..., None], axis=-2)
    lk = np.take_along_axis(prep.seg_len, k, axis=-1)
    ck = np.take_along_axis(prep.cum, k, axis=-1)
    u = vk / lk[..., None]
    normal = np.stack([-u[..., 1], u[..., 0]], axis=-1)
    out: Array = s0k + (a - ck)[..., None] * u + c[..., None] * normal
    return out
