"""The least-squares acceleration estimate (``KinematicsConfig.acceleration_fit_s``) on hand-made tracks."""

from __future__ import annotations

import dataclasses
from pathlib import Path

import numpy as np
import pytest

from goalnet_data.config import KinematicsConfig
from goalnet_data.kinematics import estimate_states
from goalnet_data.pipeline.config import PipelineConfigError, load_pipeline
from tests.test_kinematics import make_tracks

FIT = KinematicsConfig(acceleration_fit_s=2.0)


def test_default_is_the_second_backward_difference() -> None:
    assert KinematicsConfig().acceleration_fit_s is None
    rng = np.random.default_rng(0)
    ts = np.arange(0, 5, 0.5)
    x = rng.normal(size=(3, ts.size)).cumsum(axis=1)
    y = rng.normal(size=(3, ts.size)).cumsum(axis=1)
    st = estimate_states(make_tracks(x, y, ts), 6)
    v = (x[:, 6] - x[:, 5]) / 0.5
    v_prev = (x[:, 5] - x[:, 4]) / 0.5
    np.testing.assert_allclose(st.acceleration[:, 0], (v - v_prev) / 0.5)


def test_constant_acceleration_recovered_exactly_in_both_axes() -> None:
    ts = np.arange(0, 10, 0.5)
    x = (1000.0 + 5.0 * ts + 0.5 * 1.5 * ts**2)[None]
    y = (-300.0 - 2.0 * ts + 0.5 * -0.8 * ts**2)[None]
    tracks = make_tracks(x, y, ts)
    st = estimate_states(tracks, 10, FIT)
    assert st.acceleration_valid[0]
    np.testing.assert_allclose(st.acceleration[0], [1.5, -0.8], atol=1e-9)
    base = estimate_states(tracks, 10)  # velocity and yaw rate do not depend on the option
    np.testing.assert_array_equal(st.velocity, base.velocity)
    np.testing.assert_array_equal(st.yaw_rate, base.yaw_rate)


def test_box_noise_is_reduced() -> None:
    rng = np.random.default_rng(1)
    ts = np.arange(0, 4.5, 0.5)
    agents = 2000
    truth = 5.0 * ts + 0.5 * 1.0 * ts**2
    x = truth[None] + rng.normal(0.0, 0.2, size=(agents, ts.size))
    tracks = make_tracks(x, np.zeros_like(x), ts)
    diff = estimate_states(tracks, 8).acceleration[:, 0] - 1.0
    fit = estimate_states(tracks, 8, FIT).acceleration[:, 0] - 1.0
    # both unbiased; the second difference's std is 0.2 * sqrt(6) / 0.25 = 1.96, the 5-point fit's ~0.55
    assert abs(np.mean(fit)) < 0.05
    assert np.std(fit) < 0.4 * np.std(diff)
    assert np.std(diff) == pytest.approx(0.2 * np.sqrt(6) / 0.25, rel=0.1)


def test_too_few_or_too_short_history_is_invalid() -> None:
    ts = np.arange(0, 5, 0.5)
    x = np.tile(3.0 * ts + 0.25 * ts**2, (5, 1))
    valid = np.ones(x.shape, bool)
    valid[1, [5, 6]] = False  # frame 8: only 3 points in [2 s, 4 s] -> invalid
    valid[2, [4]] = False  # the span's first point missing: the fit reaches back only 1.5 s -> invalid
    valid[3, [5]] = False  # one middle point missing: 4 points over 2 s -> still exact
    valid[4, [7]] = False  # no velocity at frame 8 -> no acceleration either
    st = estimate_states(make_tracks(x, np.zeros_like(x), ts, valid), 8, FIT)
    assert st.acceleration_valid.tolist() == [True, False, False, True, False]
    np.testing.assert_allclose(st.acceleration[[0, 3], 0], 0.5, atol=1e-9)
    assert (st.acceleration[~st.acceleration_valid] == 0).all()
    early = estimate_states(make_tracks(x, np.zeros_like(x), ts), 3, FIT)  # t = 1.5 s: history too short
    assert not early.acceleration_valid.any() and early.velocity_valid.all()


@pytest.mark.parametrize("bad", [0.0, 1.0, -2.0, True, "2"])
def test_bad_span_rejected(bad: object) -> None:
    with pytest.raises(ValueError, match="acceleration_fit_s"):
        KinematicsConfig(acceleration_fit_s=bad)  # type: ignore[arg-type]


def test_pipeline_toml_round_trip(tmp_path: Path) -> None:
    path = tmp_path / "p.toml"
    path.write_text('name = "p"\n[kinematics]\nacceleration_fit_s = 2.0\n')
    pipe = load_pipeline(path)
    assert pipe.features.kinematics == KinematicsConfig(acceleration_fit_s=2.0)
    assert pipe.to_dict()["features"]["kinematics"] == {"window_s": 0.5, "acceleration_fit_s": 2.0}
    again = KinematicsConfig(**pipe.to_dict()["features"]["kinematics"])
    assert again == pipe.features.kinematics
    assert (
        pipe.config_hash()
        != dataclasses.replace(
            pipe, features=dataclasses.replace(pipe.features, kinematics=KinematicsConfig())
        ).config_hash()
    )
    path.write_text("[kinematics]\nacceleration_fit_s = 1.0\n")
    with pytest.raises(PipelineConfigError, match=r"\[kinematics\].*acceleration_fit_s"):
        load_pipeline(path)


def test_irregular_timestamps_and_denser_sampling_are_exact() -> None:
    rng = np.random.default_rng(2)
    ts_us = np.cumsum(rng.integers(80_000, 120_000, size=60))  # ~10 Hz with jitter
    ts = ts_us * 1e-6
    x = (4.0 * ts - 0.5 * 2.5 * ts**2)[None]
    y = (0.5 * 0.3 * ts**2)[None]
    tracks = dataclasses.replace(make_tracks(x, y, ts), timestamps_us=ts_us.astype(np.int64))
    st = estimate_states(tracks, 50, FIT)
    assert st.acceleration_valid[0]
    np.testing.assert_allclose(st.acceleration[0], [-2.5, 0.3], atol=1e-7)
