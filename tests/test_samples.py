"""Track windows with many rows per agent (neighbour windows) equal the windows of each agent on its own."""

from __future__ import annotations

import numpy as np
from hypothesis import given, settings
from hypothesis import strategies as st
from test_kinematics import make_tracks

from goalnet_data.samples import sample_tracks


@settings(max_examples=60, deadline=None)
@given(st.integers(0, 2**32 - 1), st.integers(1, 6), st.integers(1, 30), st.integers(0, 40))
def test_repeated_agents_take_the_whole_track_tables_and_give_the_same_bits(
    seed: int, n_agents: int, n_frames: int, n_rows: int
) -> None:
    """More rows than agents uses the per-track tables of every agent (gathered by agent), fewer uses the
    rows' own: both equal one-agent calls bit for bit, with gaps, invalid frames and times outside the log."""
    rng = np.random.default_rng(seed)
    ts = np.cumsum(rng.uniform(0.05, 0.7, size=n_frames))
    valid = rng.random((n_agents, n_frames)) < 0.7
    x = np.where(valid, rng.normal(0, 50, size=(n_agents, n_frames)), 0.0)
    y = np.where(valid, rng.normal(0, 50, size=(n_agents, n_frames)), -0.0)
    tracks = make_tracks(x, y, ts, valid)
    agents = rng.integers(0, n_agents, size=n_rows)
    times = rng.uniform(-1.0, ts[-1] + 1.0, size=(n_rows, 5)) * 1e6
    times[:, 0] = tracks.timestamps_us[rng.integers(0, n_frames, size=n_rows)]  # exact frame times too
    xy, ok = sample_tracks(tracks, agents, times, 0.05e6, 1.0e6)
    assert xy.shape == (n_rows, 5, 2) and ok.shape == (n_rows, 5)
    for r in range(n_rows):
        one_xy, one_ok = sample_tracks(tracks, agents[r : r + 1], times[r : r + 1], 0.05e6, 1.0e6)
        assert one_xy.tobytes() == xy[r : r + 1].tobytes()
        np.testing.assert_array_equal(one_ok, ok[r : r + 1])
