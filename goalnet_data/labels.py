"""Path auto-labels (App. A.1) and the target spatial distribution (Sec. 3.4).

For each goal path n of an actor: ``c_max^n = max_t |c_t|``, the maximum cross-track deviation of the
actor's ground-truth future projected onto the path (valid future points only). Let ``m = min_n c_max^n``.
Paths with ``c_max^n <= m + tolerance`` (0.1 m, inclusive) are followed when ``m < max_deviation``
(5.0 m, strict); otherwise no path is followed. The target spatial distribution is 1/G on each of the G
followed paths, else 1 on the goal-free mode, which comes last.

An actor with no valid future point gets ``c_max = +inf`` on every path, follows nothing and has
``label_valid`` False; its target is the goal-free mode.
"""

from __future__ import annotations

import dataclasses

import numpy as np
from numpy.typing import ArrayLike, NDArray

from goalnet_data.config import LabelConfig

Array = NDArray[np.float64]
IntArray = NDArray[np.int64]

_TOLERANCE_SLACK_M = 1e-9
"""Added to the tolerance so that 'within 0.1 m' stays inclusive under float rounding."""


@dataclasses.dataclass(frozen=True)
class PathLabels:
    """Auto-labels of P paths of A actors.

    Attributes:
        max_cross_track_m: (P,) c_max per path (+inf when the actor has no valid future).
        followed: (P,) bool.
        target_offsets: (A + 1,) int64; actor a's target is ``target_probs[target_offsets[a]:...]``, its N_a goal
            modes in path order followed by the goal-free mode.
        target_probs: (P + A,) float64, each actor's block sums to 1.
        label_valid: (A,) bool, the actor has at least one valid future point.
    """

    max_cross_track_m: Array
    followed: NDArray[np.bool_]
    target_offsets: IntArray
    target_probs: Array
    label_valid: NDArray[np.bool_]


def auto_label(
    cross_m: ArrayLike,
    future_valid: ArrayLike,
    path_offsets: ArrayLike,
    config: LabelConfig | None = None,
) -> PathLabels:
    """Label which goal paths each actor follows.

    Args:
        cross_m: (P, T) cross-track of the ground-truth future on each path (paths sorted by actor).
        future_valid: (A, T) validity of each actor's future points.
        path_offsets: (A + 1,) actor a owns paths ``path_offsets[a]:path_offsets[a + 1]``.
        config: thresholds; defaults to the paper's.

    Returns:
        :class:`PathLabels`.
    """
    cfg = config or LabelConfig()
    c = np.abs(np.asarray(cross_m, dtype=np.float64))
    fv = np.asarray(future_valid, dtype=bool)
    offsets = np.asarray(path_offsets, dtype=np.int64)
    n_actors = len(offsets) - 1
    counts = np.diff(offsets)
    if fv.ndim != 2 or fv.shape[0] != n_actors:
        raise ValueError(f"auto_label: future_valid must be ({n_actors}, T), got {fv.shape}")
    if c.ndim != 2 or c.shape[0] != offsets[-1] or c.shape[1] != fv.shape[1]:
        raise ValueError(f"auto_label: cross_m must be ({offsets[-1]}, {fv.shape[1]}), got {c.shape}")
    actor = np.repeat(np.arange(n_actors), counts)
    path_valid = fv[actor]  # (P, T)
    c_max = np.where(path_valid, c, -np.inf).max(axis=1) if c.shape[1] else np.full(len(actor), -np.inf)
    label_valid = np.asarray(fv.any(axis=1), dtype=bool)
    c_max = np.where(label_valid[actor], c_max, np.inf)
    best = np.full(n_actors, np.inf)
    np.minimum.at(best, actor, c_max)
    followed = (c_max <= best[actor] + cfg.tolerance_m + _TOLERANCE_SLACK_M) & (best[actor] < cfg.max_deviation_m)
    g = np.bincount(actor, weights=followed, minlength=n_actors)
    target_offsets = offsets + np.arange(n_actors + 1)
    probs = np.zeros(int(target_offsets[-1]))
    goal_slots = np.arange(len(actor)) + actor  # position of path p in the flat target array
    probs[goal_slots] = np.where(followed, 1.0 / np.maximum(g[actor], 1.0), 0.0)
    probs[target_offsets[1:] - 1] = np.where(g > 0, 0.0, 1.0)
    return PathLabels(c_max, followed, target_offsets.astype(np.int64), probs, label_valid)
