"""estimate_states against main's implementation (tests/kinematics_reference.py), bit for bit."""

from __future__ import annotations

import dataclasses

import numpy as np
from hypothesis import given, settings
from hypothesis import strategies as st
from kinematics_reference import old_estimate_states
from test_kinematics import make_tracks

from goalnet_data.config import KinematicsConfig
from goalnet_data.kinematics import estimate_states


@settings(max_examples=50, deadline=None)
@given(st.integers(0, 2**32 - 1), st.integers(1, 5), st.integers(1, 40), st.sampled_from([None, 1.5, 2.0]))
def test_states_equal_mains_bit_for_bit(seed: int, n_agents: int, n_frames: int, fit_s: float | None) -> None:
    """Jittered 2 Hz / 10 Hz timestamps, random gaps, -0.0 coordinates; finite differences and the optional
    least-squares acceleration (``acceleration_fit_s``, the tracked pipeline) at every frame."""
    rng = np.random.default_rng(seed)
    step = rng.choice([0.1, 0.5])
    ts = np.cumsum(step + rng.uniform(-0.02, 0.02, size=n_frames))
    valid = rng.random((n_agents, n_frames)) < 0.8
    x = np.where(valid, np.cumsum(rng.normal(1, 2, size=(n_agents, n_frames)), axis=1), 0.0)
    y = np.where(valid & (rng.random((n_agents, n_frames)) < 0.5), -0.0, rng.normal(0, 30, (n_agents, n_frames)))
    tracks = make_tracks(x, np.where(valid, y, 0.0), ts, valid)
    cfg = KinematicsConfig(acceleration_fit_s=fit_s)
    for frame in range(n_frames):
        got, ref = estimate_states(tracks, frame, cfg), old_estimate_states(tracks, frame, cfg)
        for f in dataclasses.fields(got):
            a, b = getattr(got, f.name), getattr(ref, f.name)
            assert a.dtype == b.dtype and a.shape == b.shape and a.tobytes() == b.tobytes(), f.name
