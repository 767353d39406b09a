"""Track windows: past and future positions of actors at fixed times around the current frame.

A wanted time takes the track's frame within ``match_tolerance_s`` of it when there is one (nuScenes
keyframes, 10 Hz logs on the grid); otherwise the position is linearly interpolated between the bracketing
valid frames when they are at most ``max_gap_s`` apart; otherwise the point is invalid. Positions are never
extrapolated.
"""

from __future__ import annotations

import numpy as np
from numpy.typing import ArrayLike, NDArray

from goalnet_data.config import TimingConfig
from goalnet_data.scene.tracks import AgentTracks

Array = NDArray[np.float64]


def sample_tracks(
    tracks: AgentTracks,
    agents: ArrayLike,
    times_us: ArrayLike,
    match_tolerance_us: float,
    max_gap_us: float,
) -> tuple[Array, NDArray[np.bool_]]:
    """Positions of ``agents`` at ``times_us``.

    Args:
        tracks: the scene's tracks.
        agents: (A,) agent indices.
        times_us: (A, K) or (K,) wanted times.
        match_tolerance_us: take a frame this close to the wanted time as is.
        max_gap_us: interpolate only between valid frames at most this far apart.

    Returns:
        ``(xy, valid)``: (A, K, 2) float64 (zeros where invalid) and (A, K) bool.
    """
    idx = np.asarray(agents, dtype=np.int64).reshape(-1)
    want = np.broadcast_to(np.asarray(times_us, dtype=np.float64), (len(idx), np.shape(times_us)[-1]))
    ts = tracks.timestamps_us.astype(np.float64)
    n_frames = len(ts)
    if n_frames == 0 or len(idx) == 0:
        return np.zeros(want.shape + (2,)), np.zeros(want.shape, dtype=bool)
    # the per-frame tables of every track once when the rows repeat agents (neighbour windows: k per row),
    # else of the rows' agents only; integer tables, so the same values either way
    whole = len(idx) > len(tracks.valid)
    valid = tracks.valid if whole else tracks.valid[idx]  # (A, T)
    frame_no = np.arange(n_frames)
    # prev_valid[a, f]: last valid frame <= f (or -1); next_valid[a, f]: first valid frame >= f (or T)
    prev_valid = np.maximum.accumulate(np.where(valid, frame_no, -1), axis=1)
    next_valid = np.minimum.accumulate(np.where(valid, frame_no, n_frames)[:, ::-1], axis=1)[:, ::-1]
    rows = idx[:, None] if whole else np.arange(len(idx))[:, None]
    f_le = np.searchsorted(ts, want, side="right") - 1  # last frame with t <= w (or -1)
    f_ge = np.searchsorted(ts, want, side="left")  # first frame with t >= w (or T)
    lo = np.where(f_le >= 0, prev_valid[rows, np.clip(f_le, 0, n_frames - 1)], -1)
    hi = np.where(f_ge < n_frames, next_valid[rows, np.clip(f_ge, 0, n_frames - 1)], n_frames)
    has_lo, has_hi = lo >= 0, hi < n_frames
    lo_c, hi_c = np.clip(lo, 0, n_frames - 1), np.clip(hi, 0, n_frames - 1)
    err_lo = np.where(has_lo, np.abs(want - ts[lo_c]), np.inf)
    err_hi = np.where(has_hi, np.abs(ts[hi_c] - want), np.inf)
    near = np.where(err_lo <= err_hi, lo_c, hi_c)
    exact = np.minimum(err_lo, err_hi) <= match_tolerance_us
    inside = has_lo & has_hi & (hi_c > lo_c) & ((ts[hi_c] - ts[lo_c]) <= max_gap_us)
    frac = np.where(inside, (want - ts[lo_c]) / np.where(hi_c > lo_c, ts[hi_c] - ts[lo_c], 1.0), 0.0)
    agent = idx[:, None]
    x, y = tracks.x, tracks.y
    px = np.where(exact, x[agent, near], x[agent, lo_c] + frac * (x[agent, hi_c] - x[agent, lo_c]))
    py = np.where(exact, y[agent, near], y[agent, lo_c] + frac * (y[agent, hi_c] - y[agent, lo_c]))
    ok = exact | inside
    out = np.stack([np.where(ok, px, 0.0), np.where(ok, py, 0.0)], axis=-1)
    return out, ok


def future_window(
    tracks: AgentTracks, agents: ArrayLike, frames: ArrayLike, timing: TimingConfig
) -> tuple[Array, NDArray[np.bool_]]:
    """Ground-truth future: (A, F, 2) world positions at t + k * future_step_s, k = 1..F, and validity.

    ``frames`` is one frame for all agents or (A,) a frame per agent.
    """
    t0 = _row_times(tracks, agents, frames)
    times = t0 + 1e6 * timing.future_step_s * np.arange(1, timing.future_steps + 1)[None, :]
    return sample_tracks(tracks, agents, times, timing.match_tolerance_s * 1e6, timing.max_gap_s * 1e6)


def history_window(
    tracks: AgentTracks, agents: ArrayLike, frames: ArrayLike, timing: TimingConfig
) -> tuple[Array, NDArray[np.bool_]]:
    """Past and current positions, oldest first: (A, H + 1, 2) at t - H*step .. t, and validity.

    ``frames`` is one frame for all agents or (A,) a frame per agent.
    """
    t0 = _row_times(tracks, agents, frames)
    times = t0 - 1e6 * timing.history_step_s * np.arange(timing.history_steps, -1, -1)[None, :]
    return sample_tracks(tracks, agents, times, timing.match_tolerance_s * 1e6, timing.max_gap_s * 1e6)


def _row_times(tracks: AgentTracks, agents: ArrayLike, frames: ArrayLike) -> Array:
    """(A, 1) float64 time of each agent's frame."""
    n = len(np.asarray(agents).reshape(-1))
    fr = np.broadcast_to(np.asarray(frames, dtype=np.int64).reshape(-1), (n,))
    out: Array = tracks.timestamps_us[fr].astype(np.float64)[:, None]
    return out
