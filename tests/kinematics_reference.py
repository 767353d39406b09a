"""main's ``estimate_states`` / ``_fitted_acceleration`` (before the per-frame position gathers), kept verbatim as
the oracle of tests/test_kinematics_reference.py."""

from __future__ import annotations

import numpy as np
from numpy.typing import NDArray

from goalnet_data.config import KinematicsConfig
from goalnet_data.geometry.transforms import wrap_angle
from goalnet_data.kinematics import AgentStates, _previous_frame
from goalnet_data.scene.tracks import AgentTracks

Array = NDArray[np.float64]


def old_fitted_acceleration(
    tracks: AgentTracks, frame: int, fit_s: float, window_us: float
) -> tuple[Array, NDArray[np.bool_]]:
    """(A, 2) twice the quadratic coefficient of per-agent least-squares position fits, and (A,) validity."""
    ts = tracks.timestamps_us
    t_now = float(ts[frame])
    start = int(np.searchsorted(ts[: frame + 1], t_now - fit_s * 1e6 - window_us / 2.0))
    tau = (ts[start : frame + 1].astype(np.float64) - t_now) * 1e-6  # (K,) <= 0
    w = tracks.valid[:, start : frame + 1].astype(np.float64)  # (A, K)
    xy_all = tracks.xy()
    rel = xy_all[:, start : frame + 1] - xy_all[:, frame : frame + 1]  # about the current point: conditioning
    xy = np.where(w[:, :, None] > 0, rel, 0.0)  # (A, K, 2)
    n = tracks.num_agents
    earliest = np.where(w > 0, tau[None, :], np.inf).min(axis=1) if tau.size else np.full(n, np.inf)
    ok = (w.sum(axis=1) >= 4) & (earliest <= -fit_s + window_us * 0.5e-6) & tracks.valid[:, frame]
    acc = np.zeros((n, 2))
    if not ok.any():
        return acc, ok
    powers = tau[None, :, None] ** np.arange(3)[None, None, :]  # (1, K, 3): 1, tau, tau^2
    design = powers * w[:, :, None]  # rows of invalid frames are zero
    normal = np.einsum("akp,akq->apq", design[ok], powers[0][None].repeat(int(ok.sum()), axis=0))
    rhs = np.einsum("akp,akd->apd", design[ok], xy[ok])  # (A', 3, 2)
    coef = np.linalg.solve(normal, rhs)  # (A', 3, 2)
    acc[ok] = 2.0 * coef[:, 2, :]
    return acc, ok


def old_estimate_states(tracks: AgentTracks, frame: int, config: KinematicsConfig | None = None) -> AgentStates:
    """Estimate every agent's state at ``frame``.

    Args:
        tracks: the scene's tracks.
        frame: frame index in [0, T).
        config: finite-difference window; defaults to :class:`KinematicsConfig`.

    Returns:
        :class:`AgentStates` for all A agents.
    """
    cfg = config or KinematicsConfig()
    if not 0 <= frame < tracks.num_frames:
        raise ValueError(f"estimate_states: frame {frame} outside [0, {tracks.num_frames})")
    ts = tracks.timestamps_us
    window_us = cfg.window_s * 1e6
    xy = tracks.xy()
    n = tracks.num_agents
    valid = tracks.valid[:, frame]
    vel = np.zeros((n, 2))
    acc = np.zeros((n, 2))
    yaw_rate = np.zeros(n)
    vel_ok = np.zeros(n, dtype=bool)
    acc_ok = np.zeros(n, dtype=bool)
    f1 = _previous_frame(ts, frame, window_us)
    if f1 >= 0:
        dt1 = (ts[frame] - ts[f1]) * 1e-6
        vel_ok = valid & tracks.valid[:, f1]
        vel = np.where(vel_ok[:, None], (xy[:, frame] - xy[:, f1]) / dt1, 0.0)
        yaw_rate = np.where(vel_ok, wrap_angle(tracks.yaw[:, frame] - tracks.yaw[:, f1]) / dt1, 0.0)
        f2 = _previous_frame(ts, f1, window_us)
        if f2 >= 0:
            dt2 = (ts[f1] - ts[f2]) * 1e-6
            acc_ok = vel_ok & tracks.valid[:, f2]
            v_prev = (xy[:, f1] - xy[:, f2]) / dt2
            acc = np.where(acc_ok[:, None], (vel - v_prev) / dt1, 0.0)
    if cfg.acceleration_fit_s is not None:
        acc, acc_ok = old_fitted_acceleration(tracks, frame, cfg.acceleration_fit_s, window_us)
        acc_ok &= vel_ok
        acc = np.where(acc_ok[:, None], acc, 0.0)
    return AgentStates(
        xy=xy[:, frame].copy(),
        yaw=tracks.yaw[:, frame].copy(),
        velocity=vel,
        acceleration=acc,
        yaw_rate=yaw_rate,
        length=tracks.length[:, frame].copy(),
        width=tracks.width[:, frame].copy(),
        valid=valid.copy(),
        velocity_valid=vel_ok,
        acceleration_valid=acc_ok,
    )
