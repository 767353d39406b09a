"""The path projection operator (paper Eqs. 1-2), its inverse, and a slow reference loop as oracle."""

from __future__ import annotations

import math

import numpy as np
import pytest
from hypothesis import assume, given, settings
from hypothesis import strategies as st

from goalnet_data.geometry import path_from_world, world_from_path


def slow_project(point: np.ndarray, path: np.ndarray) -> tuple[float, float, int]:
    """Obvious reference: loop over segments; the first segment whose squared distance is within rounding
    (1e-14 relative) of the minimum wins, so ties go to the earlier segment."""
    rows = []
    s_start = 0.0
    for i in range(len(path) - 1):
        a, b = path[i], path[i + 1]
        v = b - a
        seg_len = math.hypot(v[0], v[1])
        t = ((point[0] - a[0]) * v[0] + (point[1] - a[1]) * v[1]) / (seg_len * seg_len)
        t = min(max(t, 0.0), 1.0)
        cx, cy = a[0] + t * v[0], a[1] + t * v[1]
        d2 = (point[0] - cx) ** 2 + (point[1] - cy) ** 2
        cross = (v[0] * (point[1] - cy) - v[1] * (point[0] - cx)) / seg_len
        rows.append((d2, s_start + t * seg_len, cross, i))
        s_start += seg_len
    best = min(r[0] for r in rows)
    d2, along, cross, i = next(r for r in rows if r[0] <= best + 1e-14 * (1.0 + best))
    return along, cross, i


@st.composite
def smooth_paths(draw: st.DrawFn, min_points: int = 3, max_points: int = 30) -> np.ndarray:
    """Paths with 0.5-3 m segments turning at most 25 degrees per vertex (road-like)."""
    n = draw(st.integers(min_points, max_points))
    steps = draw(st.lists(st.floats(0.5, 3.0), min_size=n - 1, max_size=n - 1))
    turns = draw(st.lists(st.floats(-0.44, 0.44), min_size=n - 1, max_size=n - 1))
    heading = draw(st.floats(-math.pi, math.pi))
    x0 = draw(st.floats(-500, 500))
    y0 = draw(st.floats(-500, 500))
    pts = [(x0, y0)]
    for step, turn in zip(steps, turns, strict=True):
        heading += turn
        pts.append((pts[-1][0] + step * math.cos(heading), pts[-1][1] + step * math.sin(heading)))
    return np.array(pts)


@st.composite
def random_polylines(draw: st.DrawFn) -> np.ndarray:
    n = draw(st.integers(2, 12))
    coords = draw(st.lists(st.floats(-50, 50), min_size=2 * n, max_size=2 * n))
    p = np.array(coords).reshape(n, 2)
    assume((np.hypot(*np.diff(p, axis=0).T) > 1e-3).all())
    return p


@settings(max_examples=200, deadline=None)
@given(random_polylines(), st.lists(st.tuples(st.floats(-80, 80), st.floats(-80, 80)), min_size=1, max_size=8))
def test_fast_projection_equals_slow_reference(path: np.ndarray, points: list[tuple[float, float]]) -> None:
    q = np.array(points)
    fast = path_from_world(q, path)
    for t, point in enumerate(q):
        along, cross, seg = slow_project(point, path)
        assert fast.along_m[t] == pytest.approx(along, abs=1e-6)
        # at an exact tie between segments the cross-track may legitimately differ; compare distances then
        if fast.segment[t] == seg:
            assert fast.cross_m[t] == pytest.approx(cross, abs=1e-6)
        else:
            assert abs(fast.cross_m[t]) <= abs(cross) + 1e-6 or abs(cross) <= abs(fast.cross_m[t]) + 1e-6


@settings(max_examples=200, deadline=None)
@given(smooth_paths(), st.floats(0.05, 0.95), st.floats(-0.3, 0.3))
def test_path_world_path_round_trip_interior(path: np.ndarray, frac: float, cross: float) -> None:
    length = float(np.hypot(*np.diff(path, axis=0).T).sum())
    along = frac * length
    world = world_from_path(np.array([along]), np.array([cross]), path)
    back = path_from_world(world, path)
    # interior: the closest point must be unique; check with the slow oracle that no other segment ties
    _, ref_cross, _ = slow_project(world[0], path)
    assume(abs(abs(ref_cross) - abs(cross)) < 1e-9)
    assert back.along_m[0] == pytest.approx(along, abs=1e-6)
    assert back.cross_m[0] == pytest.approx(cross, abs=1e-6)
    assert np.allclose(world_from_path(back.along_m, back.cross_m, path), world, atol=1e-6)


@settings(max_examples=100, deadline=None)
@given(smooth_paths(), st.integers(0, 2**32 - 1))
def test_along_track_is_monotone_along_the_path(path: np.ndarray, seed: int) -> None:
    # points moving forward along the path (jittered spacing, past both ends too) never go back in along-track
    length = float(np.hypot(*np.diff(path, axis=0).T).sum())
    rng = np.random.default_rng(seed)
    along = np.sort(rng.uniform(-5.0, length + 5.0, 300))
    world = world_from_path(along, np.zeros_like(along), path)
    back = path_from_world(world, path)
    assert (np.diff(back.along_m) >= -1e-9).all()
    inside = (along >= 0) & (along <= length)
    np.testing.assert_allclose(back.along_m[inside], along[inside], atol=1e-6)


@settings(max_examples=100, deadline=None)
@given(smooth_paths(), st.floats(0.1, 0.9), st.floats(0.05, 0.3), st.booleans())
def test_cross_track_flips_sign_on_reversed_path(path: np.ndarray, frac: float, mag: float, left: bool) -> None:
    length = float(np.hypot(*np.diff(path, axis=0).T).sum())
    cross = mag if left else -mag
    world = world_from_path(np.array([frac * length]), np.array([cross]), path)
    assume(abs(abs(slow_project(world[0], path)[1]) - mag) < 1e-9)
    fwd = path_from_world(world, path)
    # at a vertex the closest point is shared by two segments and c depends on which one (paper's operator)
    cum = np.concatenate([[0.0], np.cumsum(np.hypot(*np.diff(path, axis=0).T))])
    assume(np.abs(cum - fwd.along_m[0]).min() > 1e-6)
    rev = path_from_world(world, path[::-1])
    assert rev.cross_m[0] == pytest.approx(-fwd.cross_m[0], abs=1e-9)
    assert rev.along_m[0] == pytest.approx(length - fwd.along_m[0], abs=1e-6)


def test_equation_values_on_a_straight_path() -> None:
    path = np.stack([np.arange(5.0), np.zeros(5)], axis=-1)  # 1 m spacing, delta = 1
    pts = np.array([[2.25, 1.5], [2.25, -0.5], [0.0, 0.0], [-3.0, 2.0], [7.0, -1.0], [3.0, 0.3]])
    r = path_from_world(pts, path)
    np.testing.assert_allclose(r.along_m, [2.25, 2.25, 0.0, 0.0, 4.0, 3.0])
    np.testing.assert_allclose(r.cross_m, [1.5, -0.5, 0.0, 2.0, -1.0, 0.3])
    # i^t: preceding point; at the path end it is the last segment (the paper's L-1, 0-based L-2);
    # a closest point on an interior vertex belongs to the earlier segment
    assert r.segment.tolist() == [2, 2, 0, 0, 3, 2]


def test_extend_ends_inverts_everywhere() -> None:
    path = np.array([[0.0, 0.0], [1.0, 0.0], [2.0, 1.0]])
    pts = np.array([[-2.0, 0.5], [4.0, 3.5], [1.0, 0.2]])
    r = path_from_world(pts, path, extend_ends=True)
    assert r.along_m[0] == pytest.approx(-2.0)
    assert r.along_m[1] > 1.0 + math.sqrt(2.0)
    np.testing.assert_allclose(world_from_path(r.along_m, r.cross_m, path), pts, atol=1e-12)


def test_batched_and_padded_equals_single() -> None:
    rng = np.random.default_rng(0)
    paths = np.cumsum(rng.uniform(0.5, 1.5, size=(4, 10, 2)), axis=1)
    valid = np.ones((4, 10), dtype=bool)
    valid[1, 6:] = False
    valid[3, 2:] = False
    pts = rng.uniform(0, 10, size=(4, 7, 2))
    batched = path_from_world(pts, paths, valid)
    for b in range(4):
        single = path_from_world(pts[b], paths[b, valid[b]])
        np.testing.assert_allclose(batched.along_m[b], single.along_m, atol=1e-9)
        np.testing.assert_allclose(batched.cross_m[b], single.cross_m, atol=1e-9)
        np.testing.assert_array_equal(batched.segment[b], single.segment)
        back = world_from_path(batched.along_m[b], batched.cross_m[b], paths[b], valid[b])
        np.testing.assert_allclose(back, world_from_path(single.along_m, single.cross_m, paths[b, valid[b]]), atol=1e-9)


@pytest.mark.parametrize(
    ("path", "valid", "message"),
    [
        (np.array([[0.0, 0.0]]), None, "at least 2 points"),
        (np.array([[0.0, 0.0], [0.0, 0.0], [1.0, 0.0]]), None, "zero-length segment"),
        (np.array([[0.0, 0.0], [1.0, 0.0], [1.0, 0.0]]), None, "zero-length segment"),
        (np.array([[0.0, 0.0], [np.nan, 0.0]]), None, "non-finite"),
        (np.array([[0.0, 0.0], [1.0, 0.0], [2.0, 0.0]]), np.array([True, False, False]), "2 valid points"),
        (np.array([[0.0, 0.0], [1.0, 0.0], [2.0, 0.0]]), np.array([True, False, True]), "prefix"),
        (np.zeros((3, 3)), None, "shape"),
    ],
)
def test_degenerate_paths_raise(path: np.ndarray, valid: np.ndarray | None, message: str) -> None:
    with pytest.raises(ValueError, match=message):
        path_from_world(np.array([[0.5, 0.5]]), path, valid)
    with pytest.raises(ValueError, match=message):
        world_from_path(np.array([0.5]), np.array([0.0]), path, valid)


def test_non_finite_points_raise() -> None:
    path = np.array([[0.0, 0.0], [1.0, 0.0]])
    with pytest.raises(ValueError, match="non-finite"):
        path_from_world(np.array([[np.inf, 0.0]]), path)
    with pytest.raises(ValueError, match="non-finite"):
        world_from_path(np.array([np.nan]), np.array([0.0]), path)


@st.composite
def batches(draw: st.DrawFn) -> tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray]:
    """Batches of padded paths with many exact ties: integer-grid paths (shared vertices, equidistant
    segments, loops back onto themselves) and points on a half-metre grid."""
    n_b = draw(st.integers(1, 6))
    n_l = draw(st.integers(2, 40))
    n_t = draw(st.integers(1, 12))
    seed = draw(st.integers(0, 2**32 - 1))
    rng = np.random.default_rng(seed)
    steps = rng.choice(np.array([[1.0, 0.0], [0.0, 1.0], [-1.0, 0.0], [0.0, -1.0]]), size=(n_b, n_l - 1))
    scale = draw(st.sampled_from([1.0, 0.37, 1000.0]))
    paths = np.concatenate([np.zeros((n_b, 1, 2)), np.cumsum(steps, axis=1)], axis=1) * scale
    paths += rng.integers(-3, 4, size=(n_b, 1, 2)) * draw(st.sampled_from([0.0, 1.0, 1e5]))
    valid = np.arange(n_l)[None, :] < rng.integers(2, n_l + 1, size=n_b)[:, None]
    pts = paths[:, :1] + np.round(rng.uniform(-6, 6, size=(n_b, n_t, 2)) * 2) / 2 * scale
    return paths, valid, pts, rng.uniform(-1, 1, size=(n_b, n_t, 2))


@settings(max_examples=150, deadline=None)
@given(batches(), st.booleans(), st.booleans())
def test_blocked_search_is_bit_identical_to_the_one_expression_reference(
    batch: tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray], extend: bool, jitter: bool
) -> None:
    from goalnet_data.geometry import frenet

    paths, valid, pts, noise = batch
    if jitter:
        pts = pts + noise
    old = frenet._BLOCK_ELEMENTS
    try:
        for block in (1, 64, old):  # one path per block, a few, and the default
            frenet._BLOCK_ELEMENTS = block
            fast = frenet._project(pts, paths, valid, extend, blocked=True)
            ref = frenet._project(pts, paths, valid, extend, blocked=False)
            for a, b in zip(fast, ref, strict=True):
                assert a.dtype == b.dtype and a.shape == b.shape
                np.testing.assert_array_equal(a.view(np.int64), b.view(np.int64))  # bits, not values
    finally:
        frenet._BLOCK_ELEMENTS = old
    # and the reference is the slow loop of the paper's operator
    if not extend:
        for b in range(len(paths)):
            for t, point in enumerate(pts[b]):
                along, _, _ = slow_project(point, paths[b, valid[b]])
                assert fast.along_m[b, t] == pytest.approx(along, abs=1e-6 * max(1.0, abs(along)))


@settings(max_examples=60, deadline=None)
@given(batches(), st.booleans(), st.integers(0, 2**32 - 1))
def test_rows_variant_equals_the_replicated_call_bit_for_bit(
    batch: tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray], extend: bool, seed: int
) -> None:
    from goalnet_data.geometry import path_from_world_rows

    paths, valid, pts, noise = batch
    rng = np.random.default_rng(seed)
    rows = rng.integers(0, len(paths), size=int(rng.integers(0, 3 * len(paths) + 1)))
    q = (pts[rows] + noise[rows])[:, : int(rng.integers(1, pts.shape[1] + 1))]
    from goalnet_data.geometry import frenet

    old = frenet._ROWS_ELEMENTS
    try:
        frenet._ROWS_ELEMENTS = int(rng.integers(1, 200))  # several chunks of rows
        got = path_from_world_rows(q, rows, paths, valid, extend_ends=extend)
    finally:
        frenet._ROWS_ELEMENTS = old
    if len(rows):
        ref = path_from_world(q, paths[rows], valid[rows], extend_ends=extend)
    else:
        ref = tuple(np.zeros((0, q.shape[1]), dtype=a.dtype) for a in got)  # type: ignore[assignment]
    for a, b in zip(got, ref, strict=True):
        assert a.shape == b.shape == q.shape[:2]
        np.testing.assert_array_equal(a.view(np.int64), b.view(np.int64))


def test_rows_variant_checks_its_arguments() -> None:
    from goalnet_data.geometry import path_from_world_rows

    path = np.array([[[0.0, 0.0], [1.0, 0.0]]])
    with pytest.raises(ValueError, match="row index"):
        path_from_world_rows(np.zeros((1, 1, 2)), np.array([1]), path)
    with pytest.raises(ValueError, match=r"\(M, T, 2\)"):
        path_from_world_rows(np.zeros((1, 2)), np.array([0]), path)


def test_masked_variant_equals_one_projection_per_point() -> None:
    from goalnet_data.geometry import path_from_world_masked

    rng = np.random.default_rng(11)
    paths = np.cumsum(rng.uniform(0.5, 1.5, size=(5, 12, 2)), axis=1)
    valid = np.arange(12)[None, :] < np.array([12, 3, 7, 12, 2])[:, None]
    pts = paths[:, :1] + rng.uniform(-4, 16, size=(5, 6, 2))
    mask = rng.random((5, 6)) < 0.5
    mask[0] = True  # six points: the 5-8 bucket
    mask[1] = False
    mask[3] = [False, True, False, False, False, False]  # one point: the 1 bucket
    mask[4] = [True, False, False, True, False, True]  # three: the 3-4 bucket
    for extend in (False, True):
        got = path_from_world_masked(pts, mask, paths, valid, extend_ends=extend)
        p_idx, k_idx = np.nonzero(mask)
        assert got.along_m.shape == got.cross_m.shape == got.segment.shape == (len(p_idx),)
        for i, (p, k) in enumerate(zip(p_idx.tolist(), k_idx.tolist(), strict=True)):
            ref = path_from_world(pts[p, k][None], paths[p], valid[p], extend_ends=extend)
            assert got.segment[i] == ref.segment[0]
            assert got.along_m[i] == pytest.approx(ref.along_m[0], abs=1e-9)
            assert got.cross_m[i] == pytest.approx(ref.cross_m[0], abs=1e-9)
    none = path_from_world_masked(pts, np.zeros((5, 6), dtype=bool), paths, valid)
    assert none.along_m.shape == (0,) and none.segment.dtype == np.int64
    with pytest.raises(ValueError, match=r"\(P, K\)"):
        path_from_world_masked(pts, mask[:, :2], paths, valid)


@settings(max_examples=40, deadline=None)
@given(batches(), st.booleans(), st.integers(1, 5))
def test_masked_variant_with_equal_counts_is_bit_identical_to_one_call(
    batch: tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray], extend: bool, count: int
) -> None:
    """Every path with the same number of selected points (one bucket): the masked projection, which prepares
    each path once and gathers its prepared values, equals path_from_world of those points bit for bit; a
    degenerate path with no selected point is never looked at."""
    from goalnet_data.geometry import path_from_world_masked

    paths, valid, pts, noise = batch
    q = np.concatenate([pts + noise, pts - noise], axis=1)  # (B, 2T, 2)
    if q.shape[1] < count:
        return
    rng = np.random.default_rng(int(abs(q).sum() * 1e3) % 2**32)
    mask = np.zeros(q.shape[:2], dtype=bool)
    for b in range(len(q)):
        mask[b, rng.choice(q.shape[1], size=count, replace=False)] = True
    ref = path_from_world(q[mask].reshape(len(q), count, 2), paths, valid, extend_ends=extend)
    # a degenerate extra path (a repeated point) that no point selects
    bad = np.concatenate([paths, np.zeros((1,) + paths.shape[1:])])
    bad_valid = np.concatenate([valid, np.ones((1, valid.shape[1]), bool)])
    none = np.zeros((1, q.shape[1]), bool)
    got = path_from_world_masked(np.concatenate([q, q[:1]]), np.concatenate([mask, none]), bad, bad_valid, extend)
    for a, b in zip(got, ref, strict=True):
        np.testing.assert_array_equal(a.view(np.int64), b.reshape(-1).view(np.int64))


def _old_prepare(path: np.ndarray, path_valid: np.ndarray | None, lead: tuple[int, ...]) -> tuple[np.ndarray, ...]:
    """main's ``frenet._prepare`` before the all-valid fast path, kept as the oracle (values only)."""
    p = np.broadcast_to(np.asarray(path, dtype=np.float64), lead + np.shape(path)[-2:])
    n_points = p.shape[-2]
    valid = np.ones(lead + (n_points,), bool) if path_valid is None else np.broadcast_to(path_valid, lead + (n_points,))
    n_valid = valid.sum(axis=-1)
    seg_valid = valid[..., 1:]
    if not np.isfinite(np.where(valid[..., None], p, 0.0)).all():
        raise ValueError("path: contains non-finite coordinates")
    seg_vec = np.diff(p, axis=-2)
    seg_len = np.hypot(seg_vec[..., 0], seg_vec[..., 1])
    if (seg_valid & ~(seg_len >= 1e-6)).any():
        raise ValueError("path: zero-length segment (repeated point)")
    seg_len = np.where(seg_valid, seg_len, 1.0)
    seg_vec = np.where(seg_valid[..., None], seg_vec, np.array([1.0, 0.0]))
    cum = np.concatenate([np.zeros(lead + (1,)), np.cumsum(np.where(seg_valid, seg_len, 0.0), axis=-1)], axis=-1)
    return p, p[..., :-1, :], seg_vec, seg_len, seg_valid, cum, n_valid.astype(np.int64)


@settings(max_examples=80, deadline=None)
@given(batches(), st.sampled_from(["none", "all", "prefix"]), st.sampled_from([0.0, -0.0, np.nan, np.inf]))
def test_prepare_equals_the_old_one_bit_for_bit(
    batch: tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray], kind: str, pad: float
) -> None:
    """The fast path for all-valid paths and the in-place padding give main's prepared values, bit for bit;
    padding values (here 0, -0.0, NaN or inf) are ignored; a non-finite valid point or a repeated one raises."""
    from goalnet_data.geometry import frenet
    from goalnet_data.geometry.polyline import MIN_SEGMENT_M

    assert MIN_SEGMENT_M == 1e-6  # the oracle's copy of the threshold
    paths, valid, _, _ = batch
    paths = paths.copy()
    v = None if kind == "none" else (np.ones_like(valid) if kind == "all" else valid)
    if v is not None:
        paths[~v] = pad
    got = frenet._prepare(paths, v, paths.shape[:1])
    ref = _old_prepare(paths, v, paths.shape[:1])
    for a, b in zip(got, ref, strict=True):
        a, b = np.asarray(a), np.asarray(b)
        assert a.shape == b.shape and a.dtype == b.dtype
        if a.dtype == np.float64:
            np.testing.assert_array_equal(a.view(np.int64), b.view(np.int64))
        else:
            np.testing.assert_array_equal(a, b)
    bad = paths.copy()
    bad[0, 0] = np.nan
    with pytest.raises(ValueError, match="non-finite"):
        frenet._prepare(bad, v, paths.shape[:1])
    rep = paths.copy()
    rep[0, 1] = rep[0, 0]
    with pytest.raises(ValueError, match="zero-length"):
        frenet._prepare(rep, v, paths.shape[:1])


@settings(max_examples=60, deadline=None)
@given(batches(), st.booleans(), st.integers(0, 2**32 - 1))
def test_prepared_paths_give_the_unprepared_results_bit_for_bit(
    batch: tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray], extend: bool, seed: int
) -> None:
    """``prepared=`` (one preparation for both feature projections) changes nothing: path_from_world and the
    masked variant against prepare_paths' output equal the calls that prepare the paths themselves."""
    from goalnet_data.geometry import path_from_world_masked, prepare_paths

    paths, valid, pts, noise = batch
    q = pts + noise
    prep = prepare_paths(paths, valid)
    for a, b in zip(path_from_world(q, paths, valid, extend, prepared=prep), path_from_world(q, paths, valid, extend),
                    strict=True):  # fmt: skip
        np.testing.assert_array_equal(a.view(np.int64), b.view(np.int64))
    mask = np.random.default_rng(seed).random(q.shape[:2]) < 0.4
    got = path_from_world_masked(q, mask, paths, valid, extend, prepared=prep)
    ref = path_from_world_masked(q, mask, paths, valid, extend)
    for a, b in zip(got, ref, strict=True):
        np.testing.assert_array_equal(a.view(np.int64), b.view(np.int64))
    with pytest.raises(ValueError, match="prepared for"):
        path_from_world_masked(q[:0], mask[:0], paths[:0], valid[:0], extend, prepared=prep)
    with pytest.raises(ValueError, match="prepared for"):
        path_from_world(np.concatenate([q, q]), paths, valid, extend, prepared=prep)
