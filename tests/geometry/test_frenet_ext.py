"""The compiled projection kernel (goalnet_data/_ext/_kernels.c) against the numpy code, bit for bit.

Every comparison runs the numpy fallback (``GOALNET_NO_EXT=1``), the one-expression dense reference, and, when
the extension is built, the C kernel; the C half is skipped where it is not. Inputs are adversarial: exact ties
between segments, points on vertices, garbage (NaN, inf, huge) in the padding, both end modes, segments just
above the minimum length, coordinates whose squares overflow, signed zeros, one-segment paths, empty batches.
"""

from __future__ import annotations

import hashlib
import importlib.util
import os
from collections.abc import Callable
from pathlib import Path
from typing import Any

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from goalnet_data import _ext
from goalnet_data.geometry import frenet, path_from_world_masked, path_from_world_rows
from goalnet_data.geometry.frenet import PathCoordinates
from goalnet_data.geometry.polyline import MIN_SEGMENT_M

HAVE_EXT = _ext.kernels() is not None  # built, and not switched off by GOALNET_NO_EXT=1 in this run
BUILT = importlib.util.find_spec("goalnet_data._ext._kernels") is not None


def _bits(result: PathCoordinates) -> list[np.ndarray]:
    return [np.ascontiguousarray(a).view(np.int64) for a in result]


def _equal(a: PathCoordinates, b: PathCoordinates, what: str) -> None:
    for name, x, y in zip(PathCoordinates._fields, _bits(a), _bits(b), strict=True):
        assert x.shape == y.shape, f"{what}: {name} shape {x.shape} vs {y.shape}"
        np.testing.assert_array_equal(x, y, err_msg=f"{what}: {name} bits differ")


def _run_both(monkeypatch: pytest.MonkeyPatch, fn: Callable[[], PathCoordinates]) -> dict[str, PathCoordinates]:
    out: dict[str, PathCoordinates] = {}
    with monkeypatch.context() as m:
        m.setenv("GOALNET_NO_EXT", "1")
        assert _ext.kernels() is None and _ext.backend() == "numpy"
        out["numpy"] = fn()
    if HAVE_EXT:
        with monkeypatch.context() as m:
            m.delenv("GOALNET_NO_EXT", raising=False)
            assert _ext.backend() == "c"
            out["c"] = fn()
    return out


def _check_project(
    monkeypatch: pytest.MonkeyPatch, pts: np.ndarray, paths: np.ndarray, valid: np.ndarray | None, extend: bool
) -> dict[str, PathCoordinates]:
    with np.errstate(all="ignore"):  # overflowing inputs are part of the test
        got = _run_both(monkeypatch, lambda: frenet._project(pts, paths, valid, extend, blocked=True))
        dense = frenet._project(pts, paths, valid, extend, blocked=False)
    for name, r in got.items():
        _equal(r, dense, f"{name} vs dense reference")
    return got


def _adversarial_cases() -> list[tuple[str, np.ndarray, np.ndarray, np.ndarray | None]]:
    cases: list[tuple[str, np.ndarray, np.ndarray, np.ndarray | None]] = []
    # a U: the point in the middle is equidistant from both arms (a tie), the vertices are closest points
    u = np.array([[0.0, 0.0], [10.0, 0.0], [10.0, 4.0], [0.0, 4.0]])
    q = np.array([[5.0, 2.0], [10.0, 0.0], [10.0, 4.0], [0.0, 0.0], [0.0, 4.0], [12.0, 2.0], [-3.0, 2.0], [5.0, 2.0]])
    cases.append(("u-ties-vertices", q[None], u[None], None))
    # a zigzag with every point on a vertex or on the bisector of two segments
    zz = np.array([[0.0, 0.0], [1.0, 1.0], [2.0, 0.0], [3.0, 1.0], [4.0, 0.0]])
    qz = np.array([[1.0, 0.0], [2.0, 1.0], [3.0, 0.0], [1.0, 1.0], [2.0, 0.0], [0.5, 0.5], [-1.0, -1.0], [5.0, -1.0]])
    cases.append(("zigzag", qz[None], zz[None], None))
    # padding full of garbage: NaN, inf, huge, repeated points (only the valid prefix counts)
    pad = np.array([[[0.0, 0.0], [1.0, 0.0], [2.0, 0.0], [np.nan, np.nan], [np.inf, -np.inf]],
                    [[0.0, 0.0], [0.0, 2.0], [1e300, -1e300], [1e300, -1e300], [0.0, 0.0]],
                    [[5.0, 5.0], [6.0, 5.0], [6.0, 5.0], [6.0, 5.0], [6.0, 5.0]]])  # fmt: skip
    vpad = np.array([[1, 1, 1, 0, 0], [1, 1, 0, 0, 0], [1, 1, 0, 0, 0]], dtype=bool)
    qpad = np.array([[[1.5, 1.0], [3.0, 0.0], [-1.0, 0.0]], [[0.5, 1.0], [0.0, 3.0], [0.0, -3.0]],
                     [[5.5, 4.0], [8.0, 5.0], [4.0, 5.0]]])  # fmt: skip
    cases.append(("padding-garbage", qpad, pad, vpad))
    # segments just above the minimum length, next to long ones
    tiny = np.array([[0.0, 0.0], [2 * MIN_SEGMENT_M, 0.0], [2 * MIN_SEGMENT_M, 3 * MIN_SEGMENT_M], [5.0, 5.0]])
    qt = np.array([[MIN_SEGMENT_M, 1e-7], [0.0, 0.0], [2 * MIN_SEGMENT_M, MIN_SEGMENT_M], [1.0, 1.0]])
    cases.append(("tiny-segments", qt[None], tiny[None], None))
    # huge coordinates: squared distances overflow to inf, (q . v) - (s0 . v) to inf - inf = NaN
    for scale in (1e150, 1e155, 1e200, 1e300):
        big = np.array([[0.0, 0.0], [1.0, 0.0], [1.0, 1.0], [2.0, 1.0]]) * scale
        qb = np.array([[0.5, 0.5], [3.0, -2.0], [-1.0, 4.0], [1.0, 1.0]]) * scale
        cases.append((f"huge-{scale:g}", qb[None], big[None], None))
    # far from the path origin: the local origin keeps it conditioned, but the points are 1e8 m away
    far = np.array([[1e8, -1e8], [1e8 + 1.0, -1e8], [1e8 + 1.0, -1e8 + 1.0]])
    qf = np.array([[1e8 + 0.5, -1e8 + 0.5], [1e8 + 0.5, -1e8 - 1e-9], [0.0, 0.0]])
    cases.append(("far", qf[None], far[None], None))
    # signed zeros everywhere
    sz = np.array([[-0.0, 0.0], [-0.0, -1.0], [-1.0, -1.0]])
    qs = np.array([[0.0, -0.0], [-0.0, -0.0], [-0.0, 0.5], [-0.5, -1.0], [-0.0, -1.0]])
    cases.append(("signed-zeros", qs[None], sz[None], None))
    # one segment: with extend_ends both of its ends are rays
    one = np.array([[1.0, 1.0], [3.0, 2.0]])
    qo = np.array([[-5.0, 0.0], [2.0, 1.5], [10.0, 10.0], [1.0, 1.0], [3.0, 2.0]])
    cases.append(("one-segment", qo[None], one[None], None))
    # one path broadcast against a batch of point sets
    cases.append(("broadcast", np.stack([q, q[::-1] + 0.25]), u, None))
    # an empty batch and empty point sets
    cases.append(("no-points", np.zeros((2, 0, 2)), np.stack([u, u + 1.0]), None))
    cases.append(("no-paths", np.zeros((0, 3, 2)), np.zeros((0, 4, 2)), None))
    return cases


@pytest.mark.parametrize("extend", [False, True])
@pytest.mark.parametrize("case", _adversarial_cases(), ids=lambda c: c[0])
def test_kernel_equals_numpy_on_adversarial_inputs(
    monkeypatch: pytest.MonkeyPatch, case: tuple[str, np.ndarray, np.ndarray, np.ndarray | None], extend: bool
) -> None:
    _, pts, paths, valid = case
    got = _check_project(monkeypatch, pts, paths, valid, extend)
    if HAVE_EXT:
        _equal(got["c"], got["numpy"], "c vs numpy")


def test_ties_go_to_the_earlier_segment_in_both_paths(monkeypatch: pytest.MonkeyPatch) -> None:
    u = np.array([[0.0, 0.0], [10.0, 0.0], [10.0, 4.0], [0.0, 4.0]])
    got = _check_project(monkeypatch, np.array([[[5.0, 2.0], [10.0, 0.0], [10.0, 4.0]]]), u[None], None, False)
    for r in got.values():  # the middle point is 2 m from both arms; vertices belong to the segment before them
        assert r.segment.tolist() == [[0, 0, 1]]
        assert r.cross_m[0, 0] == 2.0 and r.along_m[0, 0] == 5.0


def test_overflow_picks_the_first_segment_as_numpy_does(monkeypatch: pytest.MonkeyPatch) -> None:
    path = np.array([[0.0, 0.0], [1.0, 0.0], [1.0, 1.0]]) * 1e300
    got = _check_project(monkeypatch, np.array([[[3e300, -2e300]]]), path[None], None, False)
    for r in got.values():
        assert r.segment.tolist() == [[0]]


@st.composite
def random_batches(draw: Any) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """Grid-walk paths (exact ties and vertex hits are common), garbage padding, points on a half grid."""
    rng = np.random.default_rng(draw(st.integers(0, 2**32 - 1)))
    n_b, n_l, n_t = draw(st.integers(1, 6)), draw(st.integers(2, 30)), draw(st.integers(1, 10))
    steps = rng.choice(np.array([[1.0, 0.0], [0.0, 1.0], [-1.0, 0.0], [0.0, -1.0], [1.0, 1.0]]), size=(n_b, n_l - 1))
    scale = draw(st.sampled_from([1.0, 0.1, 3.7, 1e3, 1e-5, 1e160]))
    paths = np.concatenate([np.zeros((n_b, 1, 2)), np.cumsum(steps, axis=1)], axis=1) * scale
    paths += rng.integers(-3, 4, size=(n_b, 1, 2)) * draw(st.sampled_from([0.0, 1.0, 1e6, -0.0]))
    valid = np.arange(n_l)[None, :] < rng.integers(2, n_l + 1, size=n_b)[:, None]
    garbage = rng.choice(np.array([np.nan, np.inf, -np.inf, 1e308, 0.0]), size=paths.shape)
    paths = np.where(valid[..., None], paths, garbage)
    pts = paths[:, :1] + np.round(rng.uniform(-8, 8, size=(n_b, n_t, 2)) * 2) / 2 * scale
    if draw(st.booleans()):
        pts = pts + rng.uniform(-1, 1, size=pts.shape) * scale
    return paths, valid, pts


@settings(max_examples=120, deadline=None)
@given(random_batches(), st.booleans())
def test_kernel_equals_numpy_on_random_grid_paths(
    batch: tuple[np.ndarray, np.ndarray, np.ndarray], extend: bool
) -> None:
    paths, valid, pts = batch
    with pytest.MonkeyPatch.context() as mp:
        got = _check_project(mp, pts, paths, valid, extend)
    if HAVE_EXT:
        _equal(got["c"], got["numpy"], "c vs numpy")


@settings(max_examples=40, deadline=None)
@given(random_batches(), st.booleans(), st.integers(0, 2**32 - 1))
def test_masked_and_rows_variants_equal_in_both_paths(
    batch: tuple[np.ndarray, np.ndarray, np.ndarray], extend: bool, seed: int
) -> None:
    paths, valid, pts = batch
    rng = np.random.default_rng(seed)
    mask = rng.random(pts.shape[:2]) < 0.6
    rows = rng.integers(0, len(paths), size=int(rng.integers(0, 2 * len(paths) + 1)))
    q_rows = pts[rows] if len(rows) else np.zeros((0, pts.shape[1], 2))
    with pytest.MonkeyPatch.context() as mp, np.errstate(all="ignore"):
        masked = _run_both(mp, lambda: path_from_world_masked(pts, mask, paths, valid, extend_ends=extend))
        by_rows = _run_both(mp, lambda: path_from_world_rows(q_rows, rows, paths, valid, extend_ends=extend))
        prep = frenet.prepare_paths(paths, valid)
        with_prep = _run_both(mp, lambda: path_from_world_masked(pts, mask, paths, valid, extend, prepared=prep))
        rows_prep = _run_both(mp, lambda: path_from_world_rows(q_rows, rows, paths, valid, extend, prepared=prep))
    if HAVE_EXT:
        _equal(masked["c"], masked["numpy"], "masked: c vs numpy")
        _equal(by_rows["c"], by_rows["numpy"], "rows: c vs numpy")
        _equal(with_prep["c"], with_prep["numpy"], "masked, prepared: c vs numpy")
    _equal(with_prep["numpy"], masked["numpy"], "masked: prepared vs not")
    for name in rows_prep:
        _equal(rows_prep[name], by_rows[name], f"rows, {name}: prepared vs not")


def test_env_var_forces_the_fallback(monkeypatch: pytest.MonkeyPatch) -> None:
    monkeypatch.setenv("GOALNET_NO_EXT", "1")
    assert _ext.kernels() is None and _ext.backend() == "numpy"
    monkeypatch.setenv("GOALNET_NO_EXT", "0")
    assert _ext.backend() == ("c" if BUILT else "numpy")


@pytest.mark.skipif(os.environ.get("GOALNET_REQUIRE_EXT", "") != "1", reason="GOALNET_REQUIRE_EXT=1 not set")
def test_extension_was_built_where_required() -> None:
    """.ci/run sets GOALNET_REQUIRE_EXT=1: there `pip install -e .` must have compiled the kernels."""
    assert BUILT, "goalnet_data._ext._kernels is not importable: the optional C build failed (see pip's log)"
    assert _ext.kernels() is not None, "the kernels are built but switched off (GOALNET_NO_EXT)"


@pytest.mark.skipif(not HAVE_EXT, reason="the C extension is not built")
def test_kernel_rejects_inconsistent_buffers() -> None:
    k = _ext.kernels()
    assert k is not None
    b, t, s, n = 2, 3, 4, 5
    args: list[Any] = [np.zeros((b, t, 2)), np.zeros((b, 2)), np.zeros((b, s, 2)), np.ones((b, s, 2)), np.ones((b, s)),
                       np.zeros((b, n)), np.full(b, n, np.int64), False, np.empty((b, t)), np.empty((b, t)),
                       np.empty((b, t), np.int64)]  # fmt: skip
    k.project(b, t, s, n, *args)  # consistent: runs
    with pytest.raises(ValueError, match="seg_len"):
        k.project(b, t, s, n, *args[:4], np.ones(b * s - 1), *args[5:])
    with pytest.raises(ValueError, match="n_valid"):
        k.project(b, t, s, n, *args[:6], np.full(b, n + 1, np.int64), *args[7:])
    with pytest.raises(ValueError, match="dimensions"):
        k.project(b, t, s, n + 1, *args)
    with pytest.raises((TypeError, BufferError)):  # outputs must be writable
        k.project(b, t, s, n, *args[:8], np.empty((b, t)).tobytes(), *args[9:])


def test_a_module_built_from_other_source_is_refused() -> None:
    """A checkout whose _kernels.c changed after the build (git pull, no rebuild) runs the numpy code, warned."""
    import types

    source = Path(_ext.__file__).with_name("_kernels.c")
    current = hashlib.sha256(source.read_bytes()).hexdigest()
    stale = types.ModuleType("_kernels")
    stale.SOURCE_SHA256 = "0" * 64  # type: ignore[attr-defined]
    with pytest.warns(RuntimeWarning, match="another version of _kernels.c"):
        assert not _ext._current(stale)
    fresh = types.ModuleType("_kernels")
    fresh.SOURCE_SHA256 = current  # type: ignore[attr-defined]
    assert _ext._current(fresh)
    if BUILT and os.environ.get("GOALNET_NO_EXT", "") in ("", "0"):  # the module this checkout built is current
        assert _ext.kernels() is not None
