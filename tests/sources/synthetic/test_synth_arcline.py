import math

import numpy as np
import pytest
from hypothesis import assume, given, settings
from hypothesis import strategies as st

from goalnet_data.geometry.arcline import STRAIGHT_RADIUS_M, ArclinePath, discretize_lane, principal_value
from goalnet_data.sources.synthetic.arcline import Piece, connect, dubins, straight, turning_rad

coord = st.floats(-80, 80, allow_nan=False)
angle = st.floats(-math.pi, math.pi, allow_nan=False)


def test_straight_path_points_lie_on_the_line() -> None:
    p = straight((1.0, 2.0, 0.5), 10.0).to_arcline()
    poses = np.asarray(p.discretize(1.0))
    assert len(poses) == 11
    s = np.hypot(poses[:, 0] - 1.0, poses[:, 1] - 2.0)
    np.testing.assert_allclose(s, np.arange(11.0), atol=1e-9)
    np.testing.assert_allclose(poses[:, 2], 0.5, atol=1e-12)
    assert p.radius == STRAIGHT_RADIUS_M


@pytest.mark.parametrize("turn", [1, -1])
def test_arc_end_pose_matches_circle(turn: int) -> None:
    r, theta = 12.0, math.pi / 2
    p = Piece((0.0, 0.0, 0.0), turn, r, r * theta).to_arcline()
    x, y, yaw = p.end_pose
    assert x == pytest.approx(r, abs=1e-9)
    assert y == pytest.approx(turn * r, abs=1e-9)
    assert yaw == pytest.approx(turn * theta, abs=1e-9)
    # every discretized point is at distance r from the centre (0, turn * r)
    pts = np.asarray(p.discretize(0.7))[:, :2]
    np.testing.assert_allclose(np.hypot(pts[:, 0], pts[:, 1] - turn * r), r, atol=1e-9)


def test_discretize_spacing_and_count_follow_the_devkit_rule() -> None:
    p = ArclinePath((0.0, 0.0, 0.0), "LSR", 20.0, (5.0, 7.3, 4.0))
    poses = np.asarray(p.discretize(1.0))
    assert len(poses) == math.ceil(p.length_m / 1.0) + 1
    step = np.hypot(*np.diff(poses[:, :2], axis=0).T)
    assert step.max() <= 1.0 + 1e-9
    lane = discretize_lane([p, straight(p.end_pose, 3.0).to_arcline()], 1.0)
    assert lane[len(poses) - 1][:2] == pytest.approx(lane[len(poses)][:2], abs=1e-9)  # duplicated junction


@pytest.mark.parametrize(
    ("record", "error"),
    [
        (dict(start_pose=(0, 0, 0), shape="SSS", radius=1.0, segment_length=(1, 0, 0)), "shape"),
        (dict(start_pose=(0, 0, 0), shape="LSL", radius=0.0, segment_length=(1, 0, 0)), "radius"),
        # zero-length parts (even all three) are valid records, as in the devkit; negative ones are not
        (dict(start_pose=(0, 0, 0), shape="LSL", radius=1.0, segment_length=(1, -0.5, 0)), "segment_length"),
        (dict(start_pose=(0, float("nan"), 0), shape="LSL", radius=1.0, segment_length=(1, 0, 0)), "start_pose"),
    ],
)
def test_bad_arcline_records_raise(record: dict, error: str) -> None:
    with pytest.raises(ValueError, match=error):
        ArclinePath(**record)


@settings(max_examples=150, deadline=None)
@given(coord, coord, angle, coord, coord, angle, st.sampled_from([3.0, 6.0, 15.0]))
def test_dubins_reaches_the_goal_pose(
    x0: float, y0: float, a0: float, x1: float, y1: float, a1: float, r: float
) -> None:
    assume(math.hypot(x1 - x0, y1 - y0) > 0.01)
    p = dubins((x0, y0, a0), (x1, y1, a1), r)
    assert p is not None
    x, y, yaw = p.end_pose
    assert math.hypot(x - x1, y - y1) < 1e-6
    assert abs(principal_value(yaw - a1)) < 1e-6


@settings(max_examples=60, deadline=None)
@given(st.floats(-20, 20), st.floats(1.0, 15.0), st.sampled_from([1, -1]), st.floats(-4, 4))
def test_offset_piece_is_parallel(yaw: float, length: float, turn: int, off: float) -> None:
    base = Piece((0.0, 0.0, yaw), turn, 30.0, length)
    par = base.offset(off)
    u = np.linspace(0.0, 1.0, 9)
    a = np.asarray([base.to_arcline().pose_at(f * base.length_m) for f in u])
    b = np.asarray([par.to_arcline().pose_at(f * par.length_m) for f in u])
    np.testing.assert_allclose(np.hypot(*(a[:, :2] - b[:, :2]).T), abs(off), atol=1e-6)
    rev = base.reversed()
    assert rev.end_pose[:2] == pytest.approx(base.start_pose[:2], abs=1e-9)


def test_connect_turns_a_perpendicular_corner_into_one_arc() -> None:
    p = connect((0.0, 0.0, 0.0), (10.0, -10.0, -math.pi / 2))
    assert p.radius == pytest.approx(10.0)
    assert turning_rad(p) == pytest.approx(math.pi / 2, abs=1e-9)
    assert dubins((0.0, 0.0, 0.0), (0.0, 0.0, 0.0), 5.0) is None  # nothing to connect
    s = connect((0.0, 0.0, 0.0), (30.0, 0.0, 0.0))
    assert s.radius == STRAIGHT_RADIUS_M and s.segment_length == (0.0, 30.0, 0.0)
