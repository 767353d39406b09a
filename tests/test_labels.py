"""Path auto-labels per App. A.1, at their boundaries."""

from __future__ import annotations

import numpy as np
import pytest

from goalnet_data.config import LabelConfig
from goalnet_data.labels import auto_label


def label_one_actor(c_max: list[float], t: int = 3) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """Cross-track series whose max |c| per path is the given value (reached at one time step)."""
    cross = np.zeros((len(c_max), t))
    for p, c in enumerate(c_max):
        cross[p] = np.linspace(0.0, c, t) * (-1 if p % 2 else 1)  # sign must not matter
    out = auto_label(cross, np.ones((1, t), dtype=bool), np.array([0, len(c_max)]))
    return out.max_cross_track_m, out.followed, out.target_probs


@pytest.mark.parametrize(
    ("c_max", "followed"),
    [
        ([1.0, 1.1], [True, True]),  # exactly at the 0.1 m tolerance: inclusive
        ([1.0, 1.1001], [True, False]),  # just past it
        ([0.0, 0.1, 0.2], [True, True, False]),
        ([4.999, 5.05], [True, True]),  # minimum below 5 m: followed, tolerance still applies
        ([5.0, 5.05], [False, False]),  # minimum at 5 m: nothing is followed (strict)
        ([7.0], [False]),
        ([0.3], [True]),
    ],
)
def test_tolerance_and_cut_boundaries(c_max: list[float], followed: list[bool]) -> None:
    got_cmax, got_followed, probs = label_one_actor(c_max)
    np.testing.assert_allclose(got_cmax, c_max)
    assert got_followed.tolist() == followed
    g = sum(followed)
    expected = [1.0 / g if f else 0.0 for f in followed] + [0.0 if g else 1.0]
    np.testing.assert_allclose(probs, expected)
    assert probs.sum() == pytest.approx(1.0)


def test_max_is_over_valid_future_points_only() -> None:
    cross = np.array([[0.2, 0.4, 9.0]])
    valid = np.array([[True, True, False]])
    out = auto_label(cross, valid, np.array([0, 1]))
    assert out.max_cross_track_m.tolist() == [0.4]
    assert out.followed.tolist() == [True]


def test_many_actors_zero_goals_and_no_future() -> None:
    # actor 0: 2 paths (second followed); actor 1: no goals; actor 2: 1 path but no valid future
    cross = np.array([[3.0, 3.0], [0.5, 0.2], [0.1, 0.1]])
    valid = np.array([[True, True], [True, True], [False, False]])
    out = auto_label(cross, valid, np.array([0, 2, 2, 3]))
    assert out.followed.tolist() == [False, True, False]
    assert out.target_offsets.tolist() == [0, 3, 4, 6]
    np.testing.assert_allclose(out.target_probs, [0, 1, 0, 1, 0, 1])
    assert out.label_valid.tolist() == [True, True, False]
    assert np.isinf(out.max_cross_track_m[2])


def test_custom_thresholds_and_shape_errors() -> None:
    out = auto_label(np.array([[1.0], [1.4]]), np.ones((1, 1), bool), np.array([0, 2]), LabelConfig(0.5, 1.2))
    assert out.followed.tolist() == [True, True]
    with pytest.raises(ValueError, match="cross_m"):
        auto_label(np.zeros((3, 2)), np.ones((1, 2), bool), np.array([0, 2]))
    with pytest.raises(ValueError, match="future_valid"):
        auto_label(np.zeros((2, 2)), np.ones((2, 2), bool), np.array([0, 2]))
