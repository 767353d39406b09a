"""App. D.1's turning rule, defined once (the model's metrics and the realism report both use it).

An actor turns when |wrap(yaw_T - yaw_0)| > 10 deg. yaw_0 = 0 in the actor frame; yaw_T is the heading at the last
observed future waypoint, taken from the chord to it from the latest earlier point (the current position, the
origin, included) at least :data:`TURN_CHORD_M` away: long enough that annotation noise on a stopped actor does not
decide it. A future that never spans the chord (an actor that stays within 2 m) is not turning.
"""

from __future__ import annotations

import math

import numpy as np
from numpy.typing import NDArray

TURN_THRESHOLD_DEG = 10.0
TURN_CHORD_M = 2.0


def final_heading(
    future_xy: NDArray[np.floating], future_valid: NDArray[np.bool_] | None = None, chord_m: float = TURN_CHORD_M
) -> tuple[NDArray[np.float64], NDArray[np.bool_]]:
    """(R,) heading (rad, actor frame) at the last observed waypoint from a chord of >= ``chord_m``, and whether known.

    Args:
        future_xy: (R, T, 2) future positions in the actor frame.
        future_valid: (R, T) observed points (None: all); the last valid point is the end.
        chord_m: the chord's minimum length.
    """
    gt = np.asarray(future_xy, dtype=np.float64)
    r, t = gt.shape[:2]
    valid = np.ones((r, t), dtype=bool) if future_valid is None else np.asarray(future_valid, dtype=bool)
    pts = np.concatenate([np.zeros((r, 1, 2)), gt], axis=1)  # (R, T + 1, 2): current position first
    ok = np.concatenate([np.ones((r, 1), dtype=bool), valid], axis=1)
    idx = np.arange(t + 1)
    last = np.max(np.where(ok, idx[None, :], -1), axis=1)  # the origin is always observed
    end = pts[np.arange(r), last]  # (R, 2)
    dist = np.hypot(*(end[:, None, :] - pts).transpose(2, 0, 1))  # (R, T + 1)
    far = ok & (dist >= chord_m) & (idx[None, :] < last[:, None])
    known = far.any(axis=1)
    start = pts[np.arange(r), np.maximum(np.max(np.where(far, idx[None, :], -1), axis=1), 0)]  # latest far point
    d = end - start
    heading: NDArray[np.float64] = np.where(known, np.arctan2(d[:, 1], d[:, 0]), 0.0)
    return heading, known


def is_turning(
    future_xy: NDArray[np.floating],
    future_valid: NDArray[np.bool_] | None = None,
    threshold_deg: float = TURN_THRESHOLD_DEG,
    chord_m: float = TURN_CHORD_M,
) -> NDArray[np.bool_]:
    """(R,) App. D.1: |yaw_T| > ``threshold_deg`` with yaw_T from :func:`final_heading`."""
    heading, known = final_heading(future_xy, future_valid, chord_m)
    out: NDArray[np.bool_] = known & (np.abs(heading) > math.radians(threshold_deg))
    return out
