"""Current actor states from tracks by backward finite differences.

For frame f at time t, let p(t) be the position. With window w (``KinematicsConfig.window_s``) and f' the
frame nearest to t - w (within w / 2):

- velocity ``v = (p(t_f) - p(t_f')) / (t_f - t_f')``;
- acceleration ``a = (v(f) - v(f')) / (t_f - t_f')`` with ``v(f')`` computed the same way one window earlier;
- yaw rate ``(yaw(t_f) - yaw(t_f'))`` wrapped, over the same interval.

At nuScenes' 2 Hz with w = 0.5 s this is the previous annotation, as the devkit's PredictHelper does. A state
whose frames are missing is zero with its ``*_valid`` flag False.

With ``KinematicsConfig.acceleration_fit_s`` = F set, the acceleration is instead ``2 c`` of the least-squares
fit ``p(t') ~ a + b (t' - t) + c (t' - t)^2`` through the agent's valid frames with t - F - w / 2 <= t' <= t
(per axis), valid when the frame's velocity is, at least 4 points enter and the earliest is at most
t - F + w / 2: a tracker-like smoothed estimate (on a constant-acceleration track it is exact, and it averages
the box noise that the second difference amplifies).
"""

from __future__ import annotations

import dataclasses

import numpy as np
from numpy.typing import NDArray

from goalnet_data.config import KinematicsConfig
from goalnet_data.geometry.transforms import wrap_angle
from goalnet_data.scene.tracks import AgentTracks

Array = NDArray[np.float64]


@dataclasses.dataclass(frozen=True)
class AgentStates:
    """States of A agents at one frame.

    Attributes:
        xy: (A, 2) position.
        yaw: (A,) heading, rad.
        velocity: (A, 2) m/s, world frame.
        acceleration: (A, 2) m/s^2, world frame.
        yaw_rate: (A,) rad/s.
        length: (A,) box length, m.
        width: (A,) box width, m.
        valid: (A,) observed at the frame.
        velocity_valid: (A,) velocity could be estimated.
        acceleration_valid: (A,) acceleration could be estimated.
    """

    xy: Array
    yaw: Array
    velocity: Array
    acceleration: Array
    yaw_rate: Array
    length: Array
    width: Array
    valid: NDArray[np.bool_]
    velocity_valid: NDArray[np.bool_]
    acceleration_valid: NDArray[np.bool_]

    @property
    def speed(self) -> Array:
        """(A,) speed, m/s."""
        out: Array = np.hypot(self.velocity[:, 0], self.velocity[:, 1])
        return out


def _previous_frame(timestamps_us: NDArray[np.int64], frame: int, window_us: float) -> int:
    """Index of the frame nearest to t_frame - window (within window / 2), or -1."""
    target = timestamps_us[frame] - window_us
    j = int(np.searchsorted(timestamps_us[:frame], target))
    best, best_err = -1, window_us / 2.0
    for k in (j - 1, j):
        if 0 <= k < frame:
            err = abs(float(timestamps_us[k]) - target)
            if err <= best_err:
                best, best_err = k, err
    return best


def _fitted_acceleration(
    tracks: AgentTracks, frame: int, fit_s: float, window_us: float
) -> tuple[Array, NDArray[np.bool_]]:
    """(A, 2) twice the quadratic coefficient of per-agent least-squares position fits, and (A,) validity."""
    ts = tracks.timestamps_us
    t_now = float(ts[frame])
    start = int(np.searchsorted(ts[: frame + 1], t_now - fit_s * 1e6 - window_us / 2.0))
    tau = (ts[start : frame + 1].astype(np.float64) - t_now) * 1e-6  # (K,) <= 0
    w = tracks.valid[:, start : frame + 1].astype(np.float64)  # (A, K)
    win = np.stack([tracks.x[:, start : frame + 1], tracks.y[:, start : frame + 1]], axis=-1)  # (A, K, 2)
    rel = win - win[:, -1:]  # about the current point (frame is the window's last): conditioning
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


def estimate_states(tracks: AgentTracks, frame: int, config: KinematicsConfig | None = None) -> AgentStates:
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

    def xy_at(f: int) -> Array:  # (A, 2) positions at one frame, not the whole (A, T, 2) track per call
        return np.stack([tracks.x[:, f], tracks.y[:, f]], axis=-1)

    xy_now = xy_at(frame)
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
        xy_1 = xy_at(f1)
        vel = np.where(vel_ok[:, None], (xy_now - xy_1) / dt1, 0.0)
        yaw_rate = np.where(vel_ok, wrap_angle(tracks.yaw[:, frame] - tracks.yaw[:, f1]) / dt1, 0.0)
        f2 = _previous_frame(ts, f1, window_us)
        if f2 >= 0:
            dt2 = (ts[f1] - ts[f2]) * 1e-6
            acc_ok = vel_ok & tracks.valid[:, f2]
            v_prev = (xy_1 - xy_at(f2)) / dt2
            acc = np.where(acc_ok[:, None], (vel - v_prev) / dt1, 0.0)
    if cfg.acceleration_fit_s is not None:
        acc, acc_ok = _fitted_acceleration(tracks, frame, cfg.acceleration_fit_s, window_us)
        acc_ok &= vel_ok
        acc = np.where(acc_ok[:, None], acc, 0.0)
    return AgentStates(
        xy=xy_now,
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
