"""Arcline math: golden values from the notes (section 3), exact sampling, and the centerline chord bound."""

from __future__ import annotations

import math

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from goalnet_data.geometry.arcline import (
    SHAPES,
    ArclinePath,
    discretize,
    discretize_lane,
    lane_centerline,
    num_points,
    pose_at,
    principal_value,
    sample_lane,
    sample_path,
    segment_signs,
)

STRAIGHT = ArclinePath((0.0, 0.0, 0.0), "LSR", 999.999, (0.0, 50.0, 0.0))
LEFT_TURN = ArclinePath((50.0, 0.0, 0.0), "LSL", 10.0, (math.pi * 5, 0.0, 0.0))
NORTH = ArclinePath((60.0, 10.0, math.pi / 2), "RSL", 999.999, (0.0, 40.0, 0.0))


def test_signs_table() -> None:
    expected = {"LSL": (1, 0, 1), "LSR": (1, 0, -1), "RSL": (-1, 0, 1), "RSR": (-1, 0, -1), "LRL": (1, -1, 1),
                "RLR": (-1, 1, -1)}  # fmt: skip
    assert {s: segment_signs(s) for s in SHAPES} == expected


def test_principal_value_range() -> None:
    assert principal_value(math.pi) == -math.pi
    assert principal_value(-math.pi) == -math.pi
    assert principal_value(3 * math.pi / 2) == pytest.approx(-math.pi / 2)


def test_golden_connector_at_1m_has_17_points() -> None:
    poses = discretize(LEFT_TURN, 1.0)
    assert len(poses) == 17  # 15.708 m: ceil(15.708) + 1
    assert poses[0] == (50.0, 0.0, 0.0)
    x, y, yaw = poses[-1]
    assert (x, y, yaw) == pytest.approx((60.0, 10.0, math.pi / 2), abs=1e-12)
    assert len(discretize(STRAIGHT, 1.0)) == 51
    assert len(discretize(NORTH, 0.3)) == num_points(40.0, 0.3) == 135


def test_discretize_lane_keeps_junction_duplicates() -> None:
    poses = discretize_lane([STRAIGHT, LEFT_TURN], 1.0)
    assert poses.shape == (51 + 17, 3)
    np.testing.assert_allclose(poses[50], poses[51], atol=1e-9)
    assert discretize_lane([], 1.0).shape == (0, 3)


def test_quarter_circle_points_lie_on_the_circle() -> None:
    poses = np.array(discretize(LEFT_TURN, 0.5))
    r = np.hypot(poses[:, 0] - 50.0, poses[:, 1] - 10.0)
    np.testing.assert_allclose(r, 10.0, atol=1e-12)
    np.testing.assert_allclose(
        poses[:, 2], np.arctan2(poses[:, 1] - 10.0, poses[:, 0] - 50.0) + math.pi / 2, atol=1e-12
    )


paths = st.builds(
    ArclinePath,
    st.tuples(st.floats(-2000, 2000), st.floats(-2000, 2000), st.floats(-math.pi, math.pi)),
    st.sampled_from(SHAPES),
    st.one_of(st.floats(3.0, 200.0), st.just(999.999)),
    st.tuples(st.floats(0, 30), st.floats(0, 30), st.floats(0, 30)).filter(lambda t: sum(t) > 0.01),
)


@settings(max_examples=200, deadline=None)
@given(paths, st.floats(0.05, 3.0))
def test_vectorized_sampling_equals_pose_at(path: ArclinePath, res: float) -> None:
    n = num_points(path.length_m, res)
    s = np.arange(n) * (path.length_m / (n - 1))
    exact = np.array([pose_at(path, float(v)) for v in s])
    fast = sample_path(path, s)
    np.testing.assert_allclose(fast[:, :2], exact[:, :2], atol=1e-9)
    dyaw = (fast[:, 2] - exact[:, 2] + math.pi) % (2 * math.pi) - math.pi
    np.testing.assert_allclose(dyaw, 0.0, atol=1e-9)
    # the devkit's anchor scheme equals pose_at at j * h (notes section 3.3)
    disc = np.array(discretize(path, res))
    np.testing.assert_allclose(disc[:, :2], exact[:, :2], atol=1e-9)


def test_sample_lane_runs_over_paths_at_exact_spacing() -> None:
    lane = [STRAIGHT, LEFT_TURN, NORTH]
    s = np.arange(0.0, 105.0, 1.0)
    poses = sample_lane(lane, s)
    np.testing.assert_allclose(poses[:51, 0], s[:51], atol=1e-9)
    np.testing.assert_allclose(poses[60], pose_at(LEFT_TURN, 10.0), atol=1e-12)
    np.testing.assert_allclose(poses[-1], pose_at(NORTH, 104.0 - 50.0 - math.pi * 5), atol=1e-12)
    with pytest.raises(ValueError):
        sample_lane([], s)


@pytest.mark.parametrize("radius", [8.0, 15.0, 50.0])
def test_centerline_chord_error_bound(radius: float) -> None:
    """At 0.25 m the polyline stays within h^2 / (8 R) < 1 mm of the true arc (R >= 8 m)."""
    turn = ArclinePath((0.0, 0.0, 0.0), "LSL", radius, (radius * math.pi / 2, 0.0, 0.0))
    line = lane_centerline([turn], 0.25)[:, :2]
    mids = (line[1:] + line[:-1]) / 2  # the chord midpoints are the farthest polyline points from the arc
    dev = radius - np.hypot(mids[:, 0], mids[:, 1] - radius)
    h = turn.length_m / (len(line) - 1)  # arc-length spacing; the sagitta is R (1 - cos(h / 2R)) <= h^2 / 8R
    assert h <= 0.25
    assert dev.max() <= h**2 / (8 * radius) + 1e-12
    assert dev.max() < 1e-3


def test_lane_centerline_drops_junction_duplicates() -> None:
    line = lane_centerline([STRAIGHT, LEFT_TURN], 1.0)
    assert len(line) == 51 + 16
    assert np.hypot(*np.diff(line[:, :2], axis=0).T).min() > 0.5
    with pytest.raises(ValueError):
        lane_centerline([STRAIGHT], 0.0)


@pytest.mark.parametrize(
    ("kwargs", "match"),
    [
        ({"shape": "XYZ"}, "shape"),
        ({"radius": 0.0}, "radius"),
        ({"radius": math.inf}, "radius"),
        ({"segment_length": (1.0, -1.0, 0.0)}, "segment_length"),
        ({"start_pose": (math.nan, 0.0, 0.0)}, "start_pose"),
    ],
)
def test_arcline_path_checks_itself(kwargs: dict[str, object], match: str) -> None:
    fields: dict[str, object] = {"start_pose": (0.0, 0.0, 0.0), "shape": "LSL", "radius": 5.0,
                                 "segment_length": (1.0, 1.0, 1.0), **kwargs}  # fmt: skip
    with pytest.raises(ValueError, match=match):
        ArclinePath(**fields)  # type: ignore[arg-type]


def test_non_finite_lengths_are_refused_before_any_point_is_made() -> None:
    from goalnet_data.geometry.arcline import ArclinePath, num_points

    with pytest.raises(ValueError, match="not finite"):
        ArclinePath((0.0, 0.0, 0.0), "LSL", 10.0, (1e308, 1e308, 1e308))
    with pytest.raises(ValueError, match="finite point count"):
        num_points(1e308, 1e-10)
    assert num_points(1e7, 0.25) == 40_000_001  # what a reader must bound before it allocates
