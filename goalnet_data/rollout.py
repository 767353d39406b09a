"""Kinematic state rollout (Sec. 3.3): ``s_t = s_0 + v_0 t + 0.5 a_0 t^2``, vectorized over actors."""

from __future__ import annotations

import numpy as np
from numpy.typing import ArrayLike, NDArray

Array = NDArray[np.float64]


def kinematic_rollout(xy: ArrayLike, velocity: ArrayLike, acceleration: ArrayLike, steps: int, step_s: float) -> Array:
    """Extrapolate positions with constant acceleration, in the world frame.

    Args:
        xy: (A, 2) current positions s_0.
        velocity: (A, 2) current velocities v_0, m/s.
        acceleration: (A, 2) current accelerations a_0, m/s^2.
        steps: number of future points (12 = 6 s at 2 Hz).
        step_s: time between points (0.5 s).

    Returns:
        (A, steps, 2) positions at t = step_s, 2 step_s, ..., steps * step_s.
    """
    s0 = np.asarray(xy, dtype=np.float64)
    v0 = np.asarray(velocity, dtype=np.float64)
    a0 = np.asarray(acceleration, dtype=np.float64)
    if s0.shape != v0.shape or s0.shape != a0.shape or s0.ndim != 2 or s0.shape[1] != 2:
        raise ValueError(
            f"kinematic_rollout: xy, velocity, acceleration must be (A, 2), got {s0.shape}, {v0.shape}, {a0.shape}"
        )
    if steps < 1 or not step_s > 0:
        raise ValueError(f"kinematic_rollout: steps >= 1 and step_s > 0 required, got {steps}, {step_s}")
    t = step_s * np.arange(1, steps + 1, dtype=np.float64)[None, :, None]  # (1, R, 1)
    out: Array = s0[:, None, :] + v0[:, None, :] * t + 0.5 * a0[:, None, :] * t * t
    return out
