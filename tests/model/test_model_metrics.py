"""Metrics against hand-computed values (App. C, App. D.1, nuscenes-devkit miss rate)."""

from __future__ import annotations

import math

import numpy as np
import pytest

from goalnet_data.turning import final_heading, is_turning
from goalnet_model.metrics import (
    MetricAccumulator,
    actor_metrics,
    ground_truth_path,
    markdown_table,
    rank_modes,
)

T = 12
STEPS = np.arange(1, T + 1, dtype=np.float64)
STRAIGHT = np.stack([STEPS, np.zeros(T)], axis=-1)  # 1 m per step along +x


def metrics_for(pred: list[np.ndarray], probs: list[float], gt: np.ndarray, valid: list[bool] | None = None):
    p = np.stack(pred)[None]
    v = np.ones((1, len(pred)), dtype=bool) if valid is None else np.array([valid])
    out = actor_metrics(p, np.array([probs]), v, gt[None])
    return {k: x[0] for k, x in out.items()}


def test_min_k_expected_ade_and_k_larger_than_the_mode_count() -> None:
    lateral = STRAIGHT + [0.0, 1.0]  # 1 m off everywhere
    ahead = STRAIGHT + [2.0, 0.0]  # 2 m ahead everywhere
    m = metrics_for([lateral, ahead, STRAIGHT.copy()], [0.5, 0.3, 0.2], STRAIGHT)
    assert m["min1_ade"] == pytest.approx(1.0) and m["min1_fde"] == pytest.approx(1.0)
    assert m["min3_ade"] == pytest.approx(0.0) and m["min3_fde"] == pytest.approx(0.0)
    assert m["min5_ade"] == pytest.approx(0.0) and m["min10_ade"] == pytest.approx(0.0)  # k > K: all modes
    assert m["minstar_ade"] == pytest.approx(0.0)
    assert m["expected_ade"] == pytest.approx(0.5 * 1.0 + 0.3 * 2.0 + 0.2 * 0.0)
    assert m["modes"] == 3
    # along/cross-track of the most probable mode: on track in time, 1 m to the left
    assert m["min1_aate"] == pytest.approx(0.0, abs=1e-9) and m["min1_acte"] == pytest.approx(1.0)
    assert m["minstar_aate"] == pytest.approx(0.0, abs=1e-9) and m["minstar_acte"] == pytest.approx(0.0, abs=1e-9)


def test_min_k_picks_by_ade_and_reports_that_modes_fde() -> None:
    # mode 0: small ADE, large FDE; mode 1: larger ADE, zero FDE
    late = STRAIGHT.copy()
    late[-1, 1] = 6.0  # ADE 0.5, FDE 6
    early = STRAIGHT.copy()
    early[:-1, 1] = 1.0  # ADE 11/12, FDE 0
    m = metrics_for([late, early], [0.6, 0.4], STRAIGHT)
    assert m["min3_ade"] == pytest.approx(0.5) and m["min3_fde"] == pytest.approx(6.0)  # paper: FDE of the ADE pick
    assert m["devkit_min3_fde"] == pytest.approx(0.0)  # devkit MinFDEK: independent minimum


def test_invalid_modes_are_ignored() -> None:
    m = metrics_for([STRAIGHT + [0, 3.0], STRAIGHT.copy()], [0.1, 0.9], STRAIGHT, valid=[True, False])
    assert m["min1_ade"] == pytest.approx(3.0) and m["min10_ade"] == pytest.approx(3.0)
    assert m["expected_ade"] == pytest.approx(3.0)  # renormalised over the valid mode
    assert m["modes"] == 1


def test_cross_track_on_a_turn() -> None:
    # 6 m east, then 6 m north; the prediction cuts 0.5 m inside the turn on the northbound leg
    gt = np.array([[t, 0.0] for t in range(1, 7)] + [[6.0, t] for t in range(1, 7)])
    pred = gt.copy()
    pred[6:, 0] -= 0.5
    m = metrics_for([pred], [1.0], gt)
    assert m["min1_ade"] == pytest.approx(6 * 0.5 / 12)
    assert m["min1_acte"] == pytest.approx(6 * 0.5 / 12)
    assert m["min1_aate"] == pytest.approx(0.0, abs=1e-9)
    assert m["turning"] == 1.0


def test_along_track_error_counts_overshoot_past_the_path_end() -> None:
    m = metrics_for([STRAIGHT * 1.5], [1.0], STRAIGHT)  # 50 % too fast: ATE_t = 0.5 t
    assert m["min1_aate"] == pytest.approx(0.5 * STEPS.mean())
    assert m["min1_acte"] == pytest.approx(0.0, abs=1e-9)


@pytest.mark.parametrize(("offset_m", "missed"), [(2.0, 1.0), (1.999, 0.0), (2.5, 1.0)])
def test_miss_rate_uses_greater_or_equal_2m(offset_m: float, missed: float) -> None:
    m = metrics_for([STRAIGHT + [0.0, offset_m]], [1.0], STRAIGHT)
    assert m["mr1"] == missed and m["mr5"] == missed


def test_miss_rate_top_k_needs_every_top_mode_to_miss() -> None:
    # most probable mode misses, the second does not: MR_1 = 1, MR_5 = 0 (devkit probe in notes §4.2)
    m = metrics_for([STRAIGHT + [0.0, 3.0], STRAIGHT.copy()], [0.6, 0.4], STRAIGHT)
    assert m["mr1"] == 1.0 and m["mr5"] == 0.0 and m["mr10"] == 0.0
    assert m["min1_ade"] == pytest.approx(3.0) and m["min5_ade"] == pytest.approx(0.0)


@pytest.mark.parametrize(
    ("degrees", "turning"), [(9.0, False), (11.0, True), (-11.0, True), (0.0, False), (179.0, True)]
)
def test_turning_threshold_10_degrees(degrees: float, turning: bool) -> None:
    # straight for 8 m, then 4 m on the new heading: the 2 m chord at the end lies on the new heading
    a = math.radians(degrees)
    gt = STRAIGHT.copy()
    gt[8:] = gt[7] + np.arange(1, 5)[:, None] * [math.cos(a), math.sin(a)]
    assert bool(is_turning(gt[None])[0]) is turning


def left_turn(radius_m: float = 10.0, speed_mps: float = 4.0) -> np.ndarray:
    """A 90 degree left turn at constant speed, then straight north (hand-made track, 2 Hz)."""
    s = speed_mps * 0.5 * STEPS
    quarter = radius_m * math.pi / 2
    on_arc = s <= quarter
    th = np.minimum(s, quarter) / radius_m
    x = np.where(on_arc, radius_m * np.sin(th), radius_m)
    y = np.where(on_arc, radius_m * (1 - np.cos(th)), radius_m + (s - quarter))
    return np.stack([x, y], axis=-1)


def test_hand_made_tracks_app_d1() -> None:
    rng = np.random.default_rng(0)
    jitter = rng.normal(0.0, 0.05, (T, 2))  # 5 cm annotation noise
    straight = STRAIGHT * 1.5
    stops_straight = STRAIGHT.copy()
    stops_straight[6:] = stops_straight[5]
    stops_straight = stops_straight + jitter  # stopped at a light for 3 s: its last moves are pure noise
    turn_then_stop = left_turn(speed_mps=6.0)
    turn_then_stop[9:] = turn_then_stop[8]
    lane_change = np.stack([STEPS * 2.0, 3.5 / (1 + np.exp(-(STEPS - 5.0)))], axis=-1)  # ends parallel to +x
    never_moves = jitter * 0.2
    creeps = np.stack([STEPS * 0.1, STEPS * 0.05], axis=-1)  # 1.3 m in 6 s, at 27 degrees: too short to count
    tracks = np.stack([straight, stops_straight, left_turn(), turn_then_stop, lane_change, never_moves, creeps])
    assert is_turning(tracks).tolist() == [False, False, True, True, False, False, False]
    heading, known = final_heading(tracks)
    assert heading[2] == pytest.approx(math.pi / 2, abs=1e-6) and known[:5].all() and not known[5:].any()
    # the old rule (direction of the last segment longer than 5 cm) called the stopped actor turning
    seg = np.diff(np.concatenate([np.zeros((1, 2)), stops_straight]), axis=0)
    moving = np.hypot(seg[:, 0], seg[:, 1]) > 0.05
    last = seg[np.flatnonzero(moving)[-1]]
    assert abs(math.degrees(math.atan2(last[1], last[0]))) > 10.0


def test_turning_chord_reaches_back_to_the_current_position() -> None:
    gt = np.zeros((T, 2))
    gt[:, 0] = np.linspace(0.2, 2.4, T)
    gt[-1] = [2.4, 1.0]  # 2.6 m from the origin, 1 m to the left: the chord from the origin is at ~23 degrees
    assert bool(is_turning(gt[None])[0])
    assert not bool(is_turning(gt[None], chord_m=3.0)[0])  # nothing 3 m away: heading unknown, not turning


def test_ground_truth_path_is_resampled_every_10cm_with_the_end_point() -> None:
    gt = STRAIGHT.copy()
    gt[-1, 0] = 12.05
    path, valid = ground_truth_path(gt[None])
    pts = path[0, valid[0]]
    assert len(pts) == 122  # 0.0, 0.1, ..., 12.0 and the end 12.05
    np.testing.assert_allclose(np.diff(pts[:-1, 0]), 0.1, atol=1e-9)
    np.testing.assert_allclose(pts[-1], [12.05, 0.0])
    np.testing.assert_allclose(pts[0], [0.0, 0.0])
    # a stationary actor still gets a valid frame
    path0, valid0 = ground_truth_path(np.zeros((1, T, 2)))
    assert valid0[0].sum() >= 2 and np.ptp(path0[0, valid0[0], 0]) > 0


def test_rank_modes_ties_keep_index_order() -> None:
    order = rank_modes(np.array([[0.2, 0.5, 0.5, 0.9]]), np.array([[True, True, True, False]]))
    assert order.tolist() == [[1, 2, 0, 3]]


def test_accumulator_summary_all_and_turning_and_modes_std() -> None:
    acc = MetricAccumulator()
    gt_turn = np.array([[t, 0.0] for t in range(1, 7)] + [[6.0, t] for t in range(1, 7)])
    acc.add(
        actor_metrics(
            np.stack([STRAIGHT, STRAIGHT + [0, 1]])[None], np.array([[0.5, 0.5]]), np.ones((1, 2), bool), STRAIGHT[None]
        )
    )
    acc.add(actor_metrics(gt_turn[None, None] + [0, 0.0], np.array([[1.0]]), np.ones((1, 1), bool), gt_turn[None]))
    s = acc.summary()
    assert s["all"]["count"] == 2 and s["turning"]["count"] == 1
    assert s["all"]["modes"] == pytest.approx(1.5) and s["all"]["modes_std"] == pytest.approx(0.5)
    assert s["all"]["min1_ade"] == pytest.approx(0.0)
    assert len(s["all"]["min3_ate_t"]) == T
    table = markdown_table([("X", s["all"])], (("min1_ade", "min_1 ADE"), ("nope", "missing")))
    assert table.splitlines()[2] == "| X | 0.00 | --- |"


def test_expected_ade_keeps_the_top_100_modes_renormalised() -> None:
    # 150 modes: the 100 most probable are 1 m off, the 50 least probable 10 m off
    good = [STRAIGHT + [0.0, 1.0]] * 100
    bad = [STRAIGHT + [0.0, 10.0]] * 50
    probs = [0.009] * 100 + [0.002] * 50  # sums to 1; the bad modes hold 10 % of the mass
    m = metrics_for(good + bad, probs, STRAIGHT)
    assert m["expected_ade"] == pytest.approx(1.0)  # the 50 tail modes are dropped, the rest renormalised
    m2 = metrics_for(good[:60] + bad[:40], [0.009] * 60 + [0.0115] * 40, STRAIGHT)
    assert m2["expected_ade"] == pytest.approx(0.54 * 1.0 + 0.46 * 10.0)  # 100 modes: all kept
