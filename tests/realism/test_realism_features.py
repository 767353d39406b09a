"""Motion features on hand-made rows, and the evaluation selection against the model's."""

from __future__ import annotations

import math
from pathlib import Path

import numpy as np
import pytest

from goalnet_data.pipeline.build import build_dataset
from goalnet_data.pipeline.config import BuildOptions, PipelineConfig
from goalnet_data.realism.features import (
    FEATURES,
    dataset_features,
    eval_mask,
    lane_change,
    stop_durations,
    time_headway,
    turning,
)
from goalnet_data.shards.dataset import open_dataset
from goalnet_data.testing import ToySource


def _future(points: list[tuple[float, float]]) -> tuple[np.ndarray, np.ndarray]:
    xy = np.zeros((1, 12, 2))
    ok = np.zeros((1, 12), dtype=bool)
    xy[0, : len(points)] = points
    ok[0, : len(points)] = True
    return xy, ok


def _arc(total_deg: float, radius_m: float = 20.0) -> list[tuple[float, float]]:
    th = np.radians(np.linspace(total_deg / 12, total_deg, 12))
    return [(radius_m * math.sin(t), radius_m * (1 - math.cos(t))) for t in th]


@pytest.mark.parametrize(
    ("points", "expected"),
    [
        ([(3.0 * k, 0.0) for k in range(1, 13)], False),  # straight on
        (_arc(90.0), True),  # a right-angle left turn
        ([(x, -y) for x, y in _arc(60.0)], True),  # a right turn
        (_arc(6.0), False),  # a gentle curve, under 10 deg
        ([(0.01 * k, 0.0) for k in range(1, 13)], False),  # standing: no end heading to measure
        # straight for 11 points, then a 1.5 m sideways step over the last 3 m: the chord back to the previous
        # point (3.4 m >= 2 m) points ~27 deg off the heading
        ([(3.0 * k, 0.0) for k in range(1, 12)] + [(33.0, 1.5)], True),
        # end valid points only: a truncated future is measured at its last valid point
        ([(2.0 * k, 0.0) for k in range(1, 7)], False),
    ],
)
def test_turning(points: list[tuple[float, float]], expected: bool) -> None:
    xy, ok = _future(points)
    assert bool(turning(xy, ok)[0]) is expected


def test_turning_uses_the_chord_of_the_last_two_metres() -> None:
    # a 90 deg turn done in the first half, then straight on along +y: the end heading is +90 deg
    pts = [(float(k), 0.0) for k in range(1, 4)] + [(3.0, float(k)) for k in range(1, 10)]
    xy, ok = _future(pts)
    assert turning(xy, ok)[0]
    # the same shape mirrored back onto the heading: a lane-change-like S ending parallel, not a turn
    s = [(3.0 * k, 0.0) for k in range(1, 5)] + [(12.0 + 3.0 * k, 3.5) for k in range(1, 9)]
    xy, ok = _future(s)
    assert not turning(xy, ok)[0]


def test_time_headway() -> None:
    k = 4
    nb_xy = np.zeros((3, k, 2))
    nb_yaw = np.zeros((3, k))
    nb_size = np.full((3, k, 2), [4.0, 2.0])
    nb_ok = np.zeros((3, k), dtype=bool)
    # row 0: a leader 24.5 m ahead (gap 24.5 - 2.25 - 2 = 20.25 m) and a closer car in the next lane
    nb_xy[0, 0], nb_ok[0, 0] = (8.0, 3.5), True
    nb_xy[0, 1], nb_ok[0, 1] = (24.5, 0.2), True
    # row 1: only oncoming and behind
    nb_xy[1, 0], nb_yaw[1, 0], nb_ok[1, 0] = (10.0, 0.0), math.pi, True
    nb_xy[1, 1], nb_ok[1, 1] = (-10.0, 0.0), True
    # row 2: a leader but the actor is crawling
    nb_xy[2, 0], nb_ok[2, 0] = (12.0, 0.0), True
    out = time_headway(np.array([10.0, 10.0, 1.0]), np.array([4.5, 4.5, 4.5]), nb_xy, nb_yaw, nb_size, nb_ok)
    assert out[0] == pytest.approx(20.25 / 10.0)
    assert np.isnan(out[1]) and np.isnan(out[2])


def test_stop_durations() -> None:
    scene = np.array(["s"] * 9 + ["t"] * 3)
    actor = np.array(["a"] * 6 + ["b"] * 3 + ["a"] * 3)
    ts = np.array([0, 5, 10, 15, 20, 25, 0, 5, 30, 0, 5, 10], dtype=np.int64) * 100_000
    stopped = np.array([1, 1, 0, 1, 1, 1, 1, 1, 1, 0, 1, 0], dtype=bool)
    # shuffled input gives the same runs
    perm = np.random.default_rng(0).permutation(len(ts))
    got = sorted(stop_durations(scene[perm], actor[perm], ts[perm], stopped[perm]).tolist())
    # s/a: [0, 5] -> 1.0 s, [15..25] -> 1.5 s; s/b: [0, 5] -> 1.0 s, then a 2.5 s gap breaks the run -> 0.5 s;
    # t/a: [5] -> 0.5 s
    assert got == pytest.approx([0.5, 0.5, 1.0, 1.0, 1.5])


def test_lane_change() -> None:
    t = np.arange(1, 13) / 12
    keep = np.stack([10 * t, 0.1 * np.sin(6 * t)], axis=-1)  # follows the path
    change = np.stack([10 * t, 3.4 * np.clip(2 * t - 0.5, 0, 1)], axis=-1)  # drifts one lane left
    wander = np.stack([10 * t, 9.0 * t], axis=-1)  # leaves the map: too far for a lane change
    other = np.stack([10 * t, -3.5 + 0 * t], axis=-1)  # the neighbouring lane's path, never close
    fac = np.stack([change, other, keep, change, wander])
    offsets = np.array([0, 2, 4, 5, 5])
    got = lane_change(np.array([2, 2, 1, 0]), fac, offsets)
    assert got.tolist() == [True, False, False, False]


@pytest.fixture(scope="module")
def toy(tmp_path_factory: pytest.TempPathFactory) -> Path:
    out = tmp_path_factory.mktemp("realism") / "toy"
    build_dataset(ToySource(3), out, PipelineConfig(build=BuildOptions(shard_max_rows=200)), workers=1)
    return out


def test_eval_mask_is_the_model_selection(toy: Path) -> None:
    loader = pytest.importorskip("goalnet_model.loader")
    table = open_dataset(str(toy)).read_all()
    ours = eval_mask(table)
    theirs = np.asarray(loader.selection_mask(table, loader.Selection.EVAL).to_numpy(zero_copy_only=False))
    assert 0 < ours.sum() < len(ours)
    assert (ours == theirs).all()


def test_dataset_features(toy: Path) -> None:
    f = dataset_features(open_dataset(str(toy)))
    assert list(f.values) == list(FEATURES)
    table = open_dataset(str(toy)).read_all()
    keep = eval_mask(table)
    assert f.eval_rows == int(keep.sum()) and f.rows == table.num_rows
    speed = np.asarray(table.column("speed_mps").to_numpy())[keep]
    assert np.array_equal(f.values["speed_mps"], speed.astype(np.float64))
    assert f.values["stopped"].mean() == pytest.approx((speed < 0.5).mean())
    for name in ("stopped", "turning", "lane_change", "follows_goal"):
        assert set(np.unique(f.values[name])) <= {0.0, 1.0}


def test_stop_series_leaves_out_rows_without_a_speed(toy: Path) -> None:
    table = open_dataset(str(toy)).read_all()

    def col(name: str) -> np.ndarray:
        return np.asarray(table.column(name).to_numpy(zero_copy_only=False))

    parked, vel_ok, speed = col("is_parked").astype(bool), col("velocity_valid").astype(bool), col("speed_mps")
    assert (~parked & ~vel_ok).any() and (speed[~vel_ok] == 0).all()  # first observations store speed 0
    scene, actor, ts = col("scene_id").astype(str), col("actor_id").astype(str), col("timestamp_us")

    def runs(keep: np.ndarray) -> list[float]:
        return sorted(stop_durations(scene[keep], actor[keep], ts[keep], speed[keep] < 0.5).tolist())

    got = sorted(dataset_features(open_dataset(str(toy))).values["stop_duration_s"].tolist())
    assert got == runs(~parked & vel_ok)
    assert got != runs(~parked)  # counting the speed-less first rows as stopped adds runs
