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

The projection runs in the optional compiled kernel (``goalnet_data/_ext/_kernels.c``) where it is built, and in
numpy otherwise (or with ``GOALNET_NO_EXT=1``): the same elementwise IEEE operations, bit for bit the same results.
"""

from __future__ import annotations

from types import ModuleType
from typing import Any, NamedTuple

import numpy as np
from numpy.typing import ArrayLike, NDArray

from goalnet_data._ext import kernels
from goalnet_data.geometry.polyline import MIN_SEGMENT_M

Array = NDArray[np.float64]
IntArray = NDArray[np.int64]
BoolArray = NDArray[np.bool_]


_TIE_REL = 1e-14
"""Squared distances within this (relative, plus the same in m^2) of the minimum count as ties."""

_ROWS_ELEMENTS = 1 << 18
"""Point-segment pairs per chunk of rows in :func:`path_from_world_rows` (bounds its copies of the paths)."""

_BLOCK_ELEMENTS = 1 << 16
"""Point-segment pairs per block in :func:`_closest_segment` (512 KiB of float64 per temporary, about L2;
chosen by measurement on a shared machine: 2^16 was the fastest of 2^12 .. 2^17)."""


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
    if not np.isfinite(p).all() and not np.isfinite(np.where(valid[..., None], p, 0.0)).all():
        raise ValueError("path: contains non-finite coordinates")
    seg_vec = np.diff(p, axis=-2)
    seg_len = np.hypot(seg_vec[..., 0], seg_vec[..., 1])
    all_valid = bool(seg_valid.all())
    bad = ~(seg_len >= MIN_SEGMENT_M) if all_valid else seg_valid & ~(seg_len >= MIN_SEGMENT_M)
    if bad.any():
        where = tuple(int(i) for i in np.argwhere(bad)[0])
        raise ValueError(f"path: zero-length segment (repeated point) at {where}")
    if all_valid:  # nothing to pad (the common case: every goal path reaches its full length)
        seg_sum = seg_len
    else:  # padding: unit length along +x, zero arc length (the same values np.where writes)
        invalid = ~seg_valid
        seg_vec[invalid] = (1.0, 0.0)
        seg_sum = np.where(seg_valid, seg_len, 0.0)
        seg_len[invalid] = 1.0
    cum = np.zeros(lead + (n_points,))
    np.cumsum(seg_sum, axis=-1, out=cum[..., 1:])
    return _Prepared(p, p[..., :-1, :], seg_vec, seg_len, seg_valid, cum, n_valid.astype(np.int64))


def _points(points: ArrayLike, name: str) -> Array:
    q = np.asarray(points, dtype=np.float64)
    if q.ndim < 2 or q.shape[-1] != 2:
        raise ValueError(f"{name}: expected shape (..., T, 2), got {q.shape}")
    if not np.isfinite(q).all():
        raise ValueError(f"{name}: contains non-finite coordinates")
    return q


def path_from_world(
    points: ArrayLike,
    path: ArrayLike,
    path_valid: ArrayLike | None = None,
    extend_ends: bool = False,
    prepared: _Prepared | None = None,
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
        prepared: :func:`prepare_paths` of ``path`` and ``path_valid`` ((P, L, 2) paths, (P, T, 2) points):
            skips preparing them again, bit for bit the same result.

    Returns:
        :class:`PathCoordinates` with arrays of shape (..., T).

    Raises:
        ValueError: degenerate paths (see module docstring) or non-finite points.
    """
    if prepared is not None:
        q_in = _points(points, "points")
        n_paths = prepared.seg_len.shape[0]
        if q_in.ndim != 3 or len(q_in) != n_paths or prepared.seg_len.ndim != 2:
            raise ValueError(f"path_from_world: prepared for {n_paths} paths, got points {q_in.shape}")
        return _project_prepared(q_in, prepared, (n_paths,), extend_ends, True)
    return _project(points, path, path_valid, extend_ends, blocked=True)


def _project(
    points: ArrayLike, path: ArrayLike, path_valid: ArrayLike | None, extend_ends: bool, blocked: bool
) -> PathCoordinates:
    """:func:`path_from_world`; ``blocked=False`` runs the one-expression reference search."""
    q_in = _points(points, "points")
    p_in = np.asarray(path, dtype=np.float64)
    lead = tuple(np.broadcast_shapes(q_in.shape[:-2], p_in.shape[:-2]))
    return _project_prepared(q_in, _prepare(p_in, path_valid, lead), lead, extend_ends, blocked)


def path_from_world_rows(
    points: ArrayLike,
    rows: ArrayLike,
    path: ArrayLike,
    path_valid: ArrayLike | None = None,
    extend_ends: bool = False,
    prepared: _Prepared | None = None,
) -> PathCoordinates:
    """:func:`path_from_world` of ``points[m]`` against ``path[rows[m]]``, each path prepared once.

    Equal, bit for bit, to ``path_from_world(points, path[rows], path_valid[rows], extend_ends)`` without
    copying and re-validating a path for every row that uses it (many neighbours or stop lines per path).

    Args:
        points: (M, T, 2) world points.
        rows: (M,) int, the path of each row of points.
        path: (P, L, 2) paths.
        path_valid: (P, L) valid prefixes; None means all valid.
        extend_ends: as in :func:`path_from_world`.
        prepared: :func:`prepare_paths` of ``path`` and ``path_valid`` (not prepared again; the same result).

    Returns:
        :class:`PathCoordinates` with arrays of shape (M, T).
    """
    q_in = _points(points, "points")
    p_in = np.asarray(path, dtype=np.float64)
    r = np.asarray(rows, dtype=np.int64)
    if q_in.ndim != 3 or p_in.ndim != 3 or r.shape != q_in.shape[:1]:
        raise ValueError(f"path_from_world_rows: expected (M, T, 2), (M,), (P, L, 2); got {q_in.shape}, {r.shape}, "
                         f"{p_in.shape}")  # fmt: skip
    if len(r) and (r.min() < 0 or r.max() >= len(p_in)):
        raise ValueError(f"path_from_world_rows: row index outside [0, {len(p_in)})")
    if prepared is not None and prepared.seg_len.shape[0] != len(p_in):
        raise ValueError(f"path_from_world_rows: prepared for {prepared.seg_len.shape[0]} paths, got {len(p_in)}")
    prep = _prepare(p_in, path_valid, p_in.shape[:1]) if prepared is None else prepared
    n_t = q_in.shape[1]
    parts: list[PathCoordinates] = []
    step = max(1, _ROWS_ELEMENTS // max(1, n_t * p_in.shape[1]))
    for lo in range(0, max(len(r), 1), step):  # bounded memory: the rows' copies of their paths, a chunk at a time
        rr = r[lo : lo + step]
        gathered = _Prepared(  # the projection needs only the first point of each path (its local origin)
            prep.path[rr, :1], prep.seg_start[rr], prep.seg_vec[rr], prep.seg_len[rr], prep.seg_valid[rr], prep.cum[rr],
            prep.n_valid[rr],
        )  # fmt: skip
        parts.append(_project_prepared(q_in[lo : lo + step], gathered, rr.shape, extend_ends, True))
    if len(parts) == 1:
        return parts[0]
    return PathCoordinates(*(np.concatenate([getattr(c, f) for c in parts]) for f in PathCoordinates._fields))


def prepare_paths(path: ArrayLike, path_valid: ArrayLike | None = None) -> _Prepared:
    """Validate and prepare (P, L, 2) paths once, for several :func:`path_from_world_masked` calls (``prepared=``).

    Raises:
        ValueError: degenerate paths (see module docstring).
    """
    p_in = np.asarray(path, dtype=np.float64)
    if p_in.ndim != 3:
        raise ValueError(f"prepare_paths: expected (P, L, 2), got {p_in.shape}")
    return _prepare(p_in, path_valid, p_in.shape[:1])


def path_from_world_masked(
    points: ArrayLike,
    mask: ArrayLike,
    path: ArrayLike,
    path_valid: ArrayLike | None = None,
    extend_ends: bool = False,
    prepared: _Prepared | None = None,
) -> PathCoordinates:
    """:func:`path_from_world` of the points ``points[p, k]`` where ``mask[p, k]``, against path p.

    Each path takes all its selected points in one projection (left-aligned in k order, padded by repeating the
    first, paths bucketed by their number of points; paths with none are skipped), no copy of the path per
    point; the compiled kernel, where built, walks the mask directly. Every value is computed elementwise, so
    each point's result is bit for bit that of one projection per point.

    Args:
        points: (P, K, 2) world points.
        mask: (P, K) bool, the points to project.
        path: (P, L, 2) paths.
        path_valid: (P, L) valid prefixes; None means all valid.
        extend_ends: as in :func:`path_from_world`.
        prepared: :func:`prepare_paths` of ``path`` and ``path_valid`` (skips preparing them again; the
            result is the same, bit for bit: each path's prepared values depend only on that path).

    Returns:
        :class:`PathCoordinates` of shape (M,), in ``np.nonzero(mask)`` order.
    """
    q = np.asarray(points, dtype=np.float64)
    m = np.asarray(mask, dtype=bool)
    p_in = np.asarray(path, dtype=np.float64)
    if q.ndim != 3 or m.shape != q.shape[:2] or p_in.ndim != 3 or len(p_in) != len(q):
        raise ValueError(f"path_from_world_masked: expected (P, K, 2), (P, K), (P, L, 2); got {q.shape}, "
                         f"{m.shape}, {p_in.shape}")  # fmt: skip
    valid = None if path_valid is None else np.asarray(path_valid, dtype=bool)
    count = m.sum(axis=1)
    start = np.cumsum(count) - count  # where each path's points go in the output (np.nonzero order)
    n_out = int(count.sum())
    along, cross, segment = np.zeros(n_out), np.zeros(n_out), np.zeros(n_out, dtype=np.int64)
    rows = np.flatnonzero(count)
    if prepared is not None and prepared.seg_len.shape[0] != len(p_in):
        raise ValueError(f"path_from_world_masked: prepared for {prepared.seg_len.shape[0]} paths, got {len(p_in)}")
    if len(rows):  # each path with points validated and prepared once; a bucket gathers its prepared values
        _points(q[m], "points")
        if prepared is None:
            prep = _prepare(p_in[rows], None if valid is None else valid[rows], rows.shape)
        else:
            prep = prepared
    ext = kernels() if len(rows) else None
    if ext is not None:  # the compiled kernel walks the mask itself: no buckets, no gathers (the same values)
        at = rows if prepared is not None else np.arange(len(rows), dtype=np.int64)
        n_b, n_points = prep.seg_len.shape[0], prep.cum.shape[-1]
        ext.project_masked(
            len(q), q.shape[1], len(rows), n_b, n_points - 1, n_points, np.ascontiguousarray(q),
            np.ascontiguousarray(m), rows.astype(np.int64), np.ascontiguousarray(at, dtype=np.int64),
            np.ascontiguousarray(prep.path[:, 0, :]), np.ascontiguousarray(prep.seg_start),
            np.ascontiguousarray(prep.seg_vec), np.ascontiguousarray(prep.seg_len), np.ascontiguousarray(prep.cum),
            np.ascontiguousarray(prep.n_valid, dtype=np.int64), bool(extend_ends), along, cross, segment,
        )  # fmt: skip
        return PathCoordinates(along, cross, segment)
    # paths bucketed by their number of points (1, 2, 3-4, 5-8, ...) so that padding stays under half a bucket
    bucket = np.ceil(np.log2(count[rows])).astype(np.int64)
    for b in np.unique(bucket).tolist():
        rb = rows[bucket == b]
        slot = np.argsort(~m[rb], axis=1, kind="stable")[:, : int(count[rb].max())]  # selected first, in k order
        filled = np.arange(slot.shape[1])[None, :] < count[rb, None]
        slot = np.where(filled, slot, slot[:, :1])
        at = rb if prepared is not None else np.searchsorted(rows, rb)  # rb's rows among the prepared ones
        gathered = _Prepared(  # the projection needs only the first point of each path (its local origin)
            prep.path[at, :1], prep.seg_start[at], prep.seg_vec[at], prep.seg_len[at], prep.seg_valid[at], prep.cum[at],
            prep.n_valid[at],
        )  # fmt: skip
        proj = _project_prepared(q[rb[:, None], slot], gathered, rb.shape, extend_ends, True)
        pos = (start[rb, None] + np.arange(slot.shape[1])[None, :])[filled]
        along[pos], cross[pos], segment[pos] = proj.along_m[filled], proj.cross_m[filled], proj.segment[filled]
    return PathCoordinates(along, cross, segment)


def _project_prepared(
    q_in: Array, prep: _Prepared, lead: tuple[int, ...], extend_ends: bool, blocked: bool
) -> PathCoordinates:
    ext = kernels() if blocked else None
    if ext is not None:  # the compiled kernel: the same values, bit for bit
        return _project_c(ext, q_in, prep, lead, extend_ends)
    q = np.broadcast_to(q_in, lead + q_in.shape[-2:])
    n_seg = prep.seg_vec.shape[-2]
    origin = prep.path[..., :1, :]  # local origin keeps the expanded distance formula well conditioned
    q = q - origin  # (..., T, 2)
    s0 = prep.seg_start - origin  # (..., S, 2)
    v = prep.seg_vec  # (..., S, 2)
    len2 = prep.seg_len**2  # (..., S)
    sv = s0[..., 0] * v[..., 0] + s0[..., 1] * v[..., 1]  # (..., S), elementwise (the C kernel's operations)
    if extend_ends:
        seg_idx = np.arange(n_seg)
        lower = np.broadcast_to(np.where(seg_idx == 0, -np.inf, 0.0), lead + (n_seg,))
        upper = np.broadcast_to(np.where(seg_idx == (prep.n_valid[..., None] - 2), np.inf, 1.0), lead + (n_seg,))
    else:
        lower = np.zeros(lead + (n_seg,))
        upper = np.ones(lead + (n_seg,))
    if blocked:  # the (q . v) products a block at a time: no (..., T, S) array
        k, qv_k = _closest_segment(q, s0, v, len2, sv, lower, upper, prep.seg_valid)
    else:
        qv = q[..., :, None, 0] * v[..., None, :, 0] + q[..., :, None, 1] * v[..., None, :, 1]  # (..., T, S)
        k = _closest_segment_dense(q, s0, v, len2, qv, sv, lower, upper, prep.seg_valid)
        qv_k = np.take_along_axis(qv, k[..., None], axis=-1)[..., 0]
    # the closest point on segment k: the same elementwise operations as in the search, so bit for bit the
    # values that chose k
    kk = k[..., None]
    sv_k = np.take_along_axis(np.broadcast_to(sv, k.shape[:-1] + (n_seg,)), k, axis=-1)
    tk = np.clip(
        (qv_k - sv_k) / np.take_along_axis(len2, k, axis=-1),
        np.take_along_axis(lower, k, axis=-1),
        np.take_along_axis(upper, k, axis=-1),
    )
    s0k = np.take_along_axis(s0, kk, axis=-2)
    vk = np.take_along_axis(v, kk, axis=-2)
    lk = np.take_along_axis(prep.seg_len, k, axis=-1)
    ck = np.take_along_axis(prep.cum, k, axis=-1)
    closest = s0k + tk[..., None] * vk
    d = q - closest
    along = ck + tk * lk
    cross = (vk[..., 0] * d[..., 1] - vk[..., 1] * d[..., 0]) / lk
    return PathCoordinates(along, cross, k.astype(np.int64))


def _project_c(
    ext: ModuleType, q_in: Array, prep: _Prepared, lead: tuple[int, ...], extend_ends: bool
) -> PathCoordinates:
    """:func:`_project_prepared` by the compiled kernel (``_kernels.c``), bit for bit the numpy result."""
    n_t, n_points = q_in.shape[-2], prep.cum.shape[-1]
    n_b = int(np.prod(lead, dtype=np.int64))

    def flat(a: NDArray[Any], tail: tuple[int, ...], dtype: type = np.float64) -> NDArray[Any]:
        return np.ascontiguousarray(np.broadcast_to(a, lead + tail).reshape((n_b,) + tail), dtype=dtype)

    along, cross = np.empty(lead + (n_t,)), np.empty(lead + (n_t,))
    segment = np.empty(lead + (n_t,), dtype=np.int64)
    if n_b and n_t:
        ext.project(
            n_b, n_t, n_points - 1, n_points, flat(q_in, (n_t, 2)), flat(prep.path[..., 0, :], (2,)),
            flat(prep.seg_start, (n_points - 1, 2)), flat(prep.seg_vec, (n_points - 1, 2)),
            flat(prep.seg_len, (n_points - 1,)), flat(prep.cum, (n_points,)), flat(prep.n_valid, (), np.int64),
            bool(extend_ends), along, cross, segment,
        )  # fmt: skip
    return PathCoordinates(along, cross, segment)


def _closest_segment_dense(
    q: Array, s0: Array, v: Array, len2: Array, qv: Array, sv: Array, lower: Array, upper: Array, seg_valid: BoolArray
) -> IntArray:
    """(..., T) index of the first segment within rounding of the closest one, every segment evaluated.

    The exhaustive reference (one broadcast expression per step); :func:`_closest_segment` computes the same.
    """
    t = np.clip((qv - sv[..., None, :]) / len2[..., None, :], lower[..., None, :], upper[..., None, :])
    # exact squared distance to the closest point of every segment (component-wise, no cancellation)
    dx = q[..., :, None, 0] - (s0[..., None, :, 0] + t * v[..., None, :, 0])  # (..., T, S)
    dy = q[..., :, None, 1] - (s0[..., None, :, 1] + t * v[..., None, :, 1])
    dist2 = dx * dx + dy * dy
    dist2 = np.where(seg_valid[..., None, :], dist2, np.inf)
    # first segment within rounding of the minimum: ties (a point equidistant from two parts of the path,
    # or a closest point on a shared vertex) go to the earlier segment
    best = dist2.min(axis=-1, keepdims=True)
    out: IntArray = np.argmax(dist2 <= best + _TIE_REL * (1.0 + best), axis=-1)
    return out


def _closest_segment(
    q: Array, s0: Array, v: Array, len2: Array, sv: Array, lower: Array, upper: Array, seg_valid: BoolArray
) -> tuple[IntArray, Array]:
    """:func:`_closest_segment_dense`, bit for bit, in cache-sized blocks of paths with in-place operations.

    The (T, S) temporaries of a whole batch are far larger than the CPU caches (and, fresh, cost a page fault
    per 4 KiB), so the exhaustive version is memory bound; here every step runs on a block that fits in L2 and
    reuses its buffers, the (q . v) products included (elementwise ``q0 v0 + q1 v1``, not a matrix product,
    whose BLAS rounding depends on the shapes and which C cannot reproduce). Each value is produced by the same
    IEEE operations on the same operands (only commuted: ``a + b`` as ``b + a``), so the minimum, the ties and the
    chosen index are identical; ``_kernels.c`` computes the same, point by point.

    Returns:
        ``(k, qv_k)``: (..., T) the chosen segment and the (q . v) product of each point with it.
    """
    lead = tuple(np.broadcast_shapes(q.shape[:-2], v.shape[:-2]))
    n_t, n_seg = q.shape[-2], v.shape[-2]
    n_b = int(np.prod(lead, dtype=np.int64))
    out = np.empty((n_b, n_t), dtype=np.int64)
    out_qv = np.empty((n_b, n_t))
    if n_b == 0 or n_t == 0:
        return out.reshape(lead + (n_t,)), out_qv.reshape(lead + (n_t,))

    def flat(a: NDArray[Any], tail: tuple[int, ...]) -> NDArray[Any]:
        return np.broadcast_to(a, lead + tail).reshape((n_b,) + tail)

    qf, s0f, vf = flat(q, (n_t, 2)), flat(s0, (n_seg, 2)), flat(v, (n_seg, 2))
    svf, len2f = flat(sv, (n_seg,)), flat(len2, (n_seg,))
    lof, hif, okf = flat(lower, (n_seg,)), flat(upper, (n_seg,)), flat(seg_valid, (n_seg,))
    step = max(1, _BLOCK_ELEMENTS // (n_t * n_seg))
    base = np.arange(min(step, n_b) * n_t, dtype=np.int64) * n_seg  # flat offset of each (b, t) row of a block
    for lo in range(0, n_b, step):
        hi = min(n_b, lo + step)
        qv = np.multiply(qf[lo:hi, :, None, 0], vf[lo:hi, None, :, 0])  # (b, T, S): q0 v0 + q1 v1, elementwise
        t = np.multiply(qf[lo:hi, :, None, 1], vf[lo:hi, None, :, 1])
        qv += t
        np.subtract(qv, svf[lo:hi, None, :], out=t)  # (q . v) - (s0 . v)
        t /= len2f[lo:hi, None, :]
        np.maximum(t, lof[lo:hi, None, :], out=t)  # np.clip's values (t is never NaN), twice as fast with
        np.minimum(t, hif[lo:hi, None, :], out=t)  # array bounds; only the sign of a zero t may differ (squared)
        dx = t * vf[lo:hi, None, :, 0]
        dx += s0f[lo:hi, None, :, 0]
        np.subtract(qf[lo:hi, :, None, 0], dx, out=dx)
        dy = np.multiply(t, vf[lo:hi, None, :, 1], out=t)
        dy += s0f[lo:hi, None, :, 1]
        np.subtract(qf[lo:hi, :, None, 1], dy, out=dy)
        dx *= dx
        dy *= dy
        dx += dy  # dist2
        ok = okf[lo:hi]
        if not ok.all():
            np.copyto(dx, np.inf, where=~ok[:, None, :])
        best = dx.min(axis=-1, keepdims=True)
        thr = 1.0 + best
        thr *= _TIE_REL
        thr += best  # best + tie_rel * (1 + best)
        k = np.argmax(dx <= thr, axis=-1)
        out[lo:hi] = k
        out_qv[lo:hi] = np.take(qv.reshape(-1), base[: k.size] + k.reshape(-1)).reshape(k.shape)  # qv[b, t, k]
    return out.reshape(lead + (n_t,)), out_qv.reshape(lead + (n_t,))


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
