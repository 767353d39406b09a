"""Finite-difference states, the kinematic rollout and track windows."""

from __future__ import annotations

import numpy as np
import pytest

from goalnet_data.config import KinematicsConfig, TimingConfig
from goalnet_data.kinematics import estimate_states
from goalnet_data.rollout import kinematic_rollout
from goalnet_data.samples import future_window, history_window, sample_tracks
from goalnet_data.scene import AgentCategory, AgentTracks


def make_tracks(x: np.ndarray, y: np.ndarray, ts_s: np.ndarray, valid: np.ndarray | None = None) -> AgentTracks:
    n, t = x.shape
    return AgentTracks(
        ids=np.array([f"a{i}" for i in range(n)]),
        category=np.full(n, AgentCategory.CAR.value),
        timestamps_us=(ts_s * 1e6).astype(np.int64),
        x=x,
        y=y,
        yaw=np.zeros((n, t)),
        length=np.full((n, t), 4.0),
        width=np.full((n, t), 2.0),
        valid=np.ones((n, t), bool) if valid is None else valid,
        parked=np.zeros((n, t), bool),
        is_ego=np.zeros(n, bool),
    )


def test_constant_acceleration_recovered_and_rolled_out() -> None:
    ts = np.arange(0, 10, 0.5)
    v0, acc = 5.0, 1.0
    x = (v0 * ts + 0.5 * acc * ts**2)[None]
    tracks = make_tracks(x, np.zeros_like(x), ts)
    frame = 8  # t = 4 s
    st = estimate_states(tracks, frame)
    # backward differences: v = (x(t) - x(t - 0.5)) / 0.5 = v(t - 0.25)
    assert st.velocity[0, 0] == pytest.approx(v0 + acc * (4.0 - 0.25))
    assert st.acceleration[0, 0] == pytest.approx(acc)
    assert st.velocity_valid[0] and st.acceleration_valid[0]
    roll = kinematic_rollout(st.xy, st.velocity, st.acceleration, 12, 0.5)
    t = 0.5 * np.arange(1, 13)
    np.testing.assert_allclose(roll[0, :, 0], x[0, frame] + st.velocity[0, 0] * t + 0.5 * acc * t**2)
    np.testing.assert_allclose(roll[0, :, 1], 0.0)


def test_states_invalid_without_previous_frames() -> None:
    ts = np.arange(0, 3, 0.5)
    valid = np.ones((2, 6), bool)
    valid[1, 1] = False
    tracks = make_tracks(np.tile(ts, (2, 1)), np.zeros((2, 6)), ts, valid)
    st0 = estimate_states(tracks, 0)
    assert not st0.velocity_valid.any() and (st0.velocity == 0).all()
    st2 = estimate_states(tracks, 2)
    assert st2.velocity_valid.tolist() == [True, False]  # agent 1 misses the previous frame
    st3 = estimate_states(tracks, 3)
    assert st3.velocity_valid.tolist() == [True, True]
    assert st3.acceleration_valid.tolist() == [True, False]  # ... and so the acceleration one frame later
    st10hz = estimate_states(make_tracks(np.arange(0, 3, 0.1)[None], np.zeros((1, 30)), np.arange(0, 3, 0.1)), 20)
    assert st10hz.velocity[0, 0] == pytest.approx(1.0)  # a 0.5 s window on 10 Hz data
    with pytest.raises(ValueError, match="window_s"):
        KinematicsConfig(window_s=0)


def test_windows_take_frames_and_interpolate_gaps() -> None:
    ts = np.arange(0, 10.5, 0.5)
    x = np.tile(ts * 2.0, (2, 1))
    valid = np.ones((2, 21), bool)
    valid[1, 11] = False  # one missing keyframe: interpolated
    valid[1, 14:] = False  # track ends: invalid, never extrapolated
    tracks = make_tracks(x, np.zeros_like(x), ts, valid)
    fut, ok = future_window(tracks, [0, 1], 8, TimingConfig())
    assert fut.shape == (2, 12, 2)
    assert ok[0].all()
    np.testing.assert_allclose(fut[0, :, 0], 2.0 * (4.0 + 0.5 * np.arange(1, 13)))
    assert ok[1].tolist() == [True] * 5 + [False] * 7
    np.testing.assert_allclose(fut[1, :5, 0], fut[0, :5, 0])
    hist, hok = history_window(tracks, [0], 8, TimingConfig())
    assert hist.shape == (1, 5, 2) and hok.all()
    np.testing.assert_allclose(hist[0, :, 0], 2.0 * np.array([2.0, 2.5, 3.0, 3.5, 4.0]))


def test_sample_tracks_jittered_timestamps() -> None:
    ts = np.array([0.0, 0.52, 0.98, 1.51])  # nuScenes-like jitter
    tracks = make_tracks(np.array([[0.0, 5.2, 9.8, 15.1]]), np.zeros((1, 4)), ts)
    xy, ok = sample_tracks(tracks, [0], np.array([0.5e6, 1.0e6, 1.25e6, 2.0e6]), 0.05e6, 1.0e6)
    assert ok.tolist() == [[True, True, True, False]]
    np.testing.assert_allclose(xy[0, :3, 0], [5.2, 9.8, 12.5], atol=1e-9)  # snap, snap, interpolate


def test_track_validation() -> None:
    with pytest.raises(ValueError, match="strictly increasing"):
        make_tracks(np.zeros((1, 2)), np.zeros((1, 2)), np.array([1.0, 1.0]))
    with pytest.raises(ValueError, match="non-finite"):
        make_tracks(np.array([[np.nan, 0.0]]), np.zeros((1, 2)), np.array([0.0, 1.0]))
    t = make_tracks(np.array([[np.nan, 0.0]]), np.zeros((1, 2)), np.array([0.0, 1.0]), np.array([[False, True]]))
    assert np.isfinite(t.x).all()  # invalid entries are zeroed
    with pytest.raises(ValueError, match="rollout"):
        kinematic_rollout(np.zeros((2, 2)), np.zeros((2, 3)), np.zeros((2, 2)), 12, 0.5)
