from __future__ import annotations

import math

import numpy as np
import pytest

from goalnet_data.geometry import (
    actor_from_world,
    arc_lengths,
    polyline_curvature,
    remove_repeated_points,
    resample_polyline,
    world_from_actor,
    wrap_angle,
)
from goalnet_data.map.builders import arc


def test_resample_fixed_spacing_and_true_end() -> None:
    line = np.array([[0.0, 0.0], [3.0, 0.0], [3.0, 2.5]])
    pts, valid = resample_polyline(line, 1.0)
    assert len(pts) == 6 and valid.all()  # 0, 1, ..., 5 m of a 5.5 m polyline
    np.testing.assert_allclose(np.hypot(*np.diff(pts, axis=0).T)[:2], 1.0)
    np.testing.assert_allclose(pts[4], [3.0, 1.0])


def test_resample_fixed_count_marks_and_extrapolates_past_end() -> None:
    line = np.array([[0.0, 0.0], [2.5, 0.0]])
    pts, valid = resample_polyline(line, 1.0, start_m=0.5, num_points=5)
    assert valid.tolist() == [True, True, True, False, False]
    np.testing.assert_allclose(pts[:, 0], [0.5, 1.5, 2.5, 3.5, 4.5])
    assert np.isfinite(pts).all()


@pytest.mark.parametrize(
    ("line", "kwargs", "message"),
    [
        (np.array([[0.0, 0.0]]), {"spacing_m": 1.0}, "at least 2"),
        (np.array([[0.0, 0.0], [0.0, 0.0]]), {"spacing_m": 1.0}, "zero-length"),
        (np.array([[0.0, 0.0], [1.0, 0.0]]), {"spacing_m": 0.0}, "spacing_m"),
        (np.array([[0.0, 0.0], [1.0, 0.0]]), {"spacing_m": 1.0, "start_m": 2.0}, "outside"),
    ],
)
def test_resample_errors(line: np.ndarray, kwargs: dict[str, float], message: str) -> None:
    with pytest.raises(ValueError, match=message):
        resample_polyline(line, **kwargs)  # type: ignore[arg-type]


def test_remove_repeated_points() -> None:
    line = np.array([[0.0, 0.0], [0.0, 0.0], [1.0, 0.0], [1.0, 0.0], [2.0, 0.0]])
    np.testing.assert_array_equal(remove_repeated_points(line), [[0.0, 0.0], [1.0, 0.0], [2.0, 0.0]])
    assert len(remove_repeated_points(np.array([[1.0, 1.0], [1.0, 1.0]]))) == 1


def test_arc_lengths() -> None:
    np.testing.assert_allclose(arc_lengths(np.array([[0.0, 0.0], [3.0, 4.0], [3.0, 5.0]])), [0.0, 5.0, 6.0])


@pytest.mark.parametrize("radius", [5.0, 20.0, 100.0])
def test_curvature_of_circle(radius: float) -> None:
    left = arc([0.0, 0.0], radius, 0.0, 1.0, spacing_m=0.5)  # counter-clockwise: turning left
    np.testing.assert_allclose(polyline_curvature(left), 1.0 / radius, rtol=1e-3)
    right = left[::-1]
    np.testing.assert_allclose(polyline_curvature(right), -1.0 / radius, rtol=1e-3)
    straight = np.stack([np.arange(5.0), np.zeros(5)], axis=-1)
    np.testing.assert_array_equal(polyline_curvature(straight), 0.0)


def test_wrap_angle_range() -> None:
    a = wrap_angle(np.array([-3 * math.pi, -math.pi, math.pi, 2 * math.pi + 0.1, 7.0]))
    assert ((a >= -math.pi) & (a < math.pi)).all()
    np.testing.assert_allclose(np.cos(a), np.cos([-3 * math.pi, -math.pi, math.pi, 2 * math.pi + 0.1, 7.0]))


def test_actor_frame_round_trip_and_convention() -> None:
    pose = np.array([10.0, -5.0, math.pi / 2])  # heading +y
    world = np.array([[10.0, -3.0], [9.0, -5.0]])
    local = actor_from_world(world, pose)
    np.testing.assert_allclose(local, [[2.0, 0.0], [0.0, 1.0]], atol=1e-12)  # ahead, then left
    np.testing.assert_allclose(world_from_actor(local, pose), world, atol=1e-12)
