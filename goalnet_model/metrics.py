"""Trajectory metrics of App. C, the turning subset of App. D.1, and nuScenes' miss rate (numpy, per actor).

Definitions (T = 12 future points at 2 Hz, K modes ranked by predicted probability, ties by mode index):

- ``min_k``: among the k most probable valid modes (all valid modes when there are fewer than k), the one with
  the smallest ADE; ``min_k ADE`` / ``min_k FDE`` are that mode's ADE and FDE (paper). ``devkit_min_k FDE`` is
  nuscenes-devkit's MinFDEK: the smallest FDE among the top k, chosen independently of the ADE.
- ``min_*``: the same over all modes.
- ``E[ADE]`` = sum_k p_k ADE_k over the ``EXPECTED_TOP_K`` = 100 most probable valid modes, probabilities
  renormalised over them (the paper's footnote for CoverNet; models with at most 100 modes use all of them).
- AATE / ACTE (App. C.2): the ground truth, preceded by the current position (the actor-frame origin), is
  resampled every 0.1 m into the path rho*; prediction and ground truth are projected into rho*'s frame with
  the first and last segments extended (so overshooting the end counts as along-track error); ATE_t =
  |a_hat_t - a_t|, CTE_t = |c_hat_t|, averaged over t.
- ``MR_k`` (nuscenes-devkit MissRateTopK, tolerance 2 m): an actor is missed at k when every one of its top-k
  modes has some point at distance >= 2 m from the ground truth.
- turning (App. D.1): |wrap(yaw_T - yaw_0)| > 10 deg with yaw_T from a chord of at least 2 m ending at the last
  waypoint; the rule is defined once in :mod:`goalnet_data.turning` (the realism report uses it too).
- modes: number of valid modes per actor.
"""

from __future__ import annotations

from collections.abc import Iterable

import numpy as np
from numpy.typing import NDArray

from goalnet_data.geometry.frenet import path_from_world
from goalnet_data.turning import is_turning

Array = NDArray[np.float64]
BoolArray = NDArray[np.bool_]

K_VALUES = (1, 3, 5, 10)
MISS_K_VALUES = (1, 5, 10)
MISS_TOLERANCE_M = 2.0
EXPECTED_TOP_K = 100
GT_PATH_RESOLUTION_M = 0.1


def rank_modes(probabilities: NDArray[np.floating], mode_valid: BoolArray) -> NDArray[np.int64]:
    """(B, K) mode indices by descending probability, invalid modes last; ties keep the lower index first."""
    key = np.where(mode_valid, -np.asarray(probabilities, dtype=np.float64), np.inf)
    out: NDArray[np.int64] = np.argsort(key, axis=-1, kind="stable")
    return out


def ground_truth_path(
    future_xy: NDArray[np.floating], resolution_m: float = GT_PATH_RESOLUTION_M
) -> tuple[Array, BoolArray]:
    """The ground-truth path rho* of App. C.2: origin + future, resampled every ``resolution_m``.

    The end point is appended when it lies more than 1 mm past the last sample. An actor that moves less than
    2 resolutions gets a straight 1 m path along +x (its heading), so the frame stays defined.

    Args:
        future_xy: (B, T, 2) ground truth in the actor frame.
        resolution_m: spacing.

    Returns:
        ``(path (B, P, 2), valid (B, P))`` with a valid prefix of at least two points per row.
    """
    gt = np.asarray(future_xy, dtype=np.float64)
    b = gt.shape[0]
    pts = np.concatenate([np.zeros((b, 1, 2)), gt], axis=1)  # (B, T + 1, 2)
    seg = np.diff(pts, axis=1)  # (B, T, 2)
    seg_len = np.hypot(seg[..., 0], seg[..., 1])  # (B, T)
    cum = np.concatenate([np.zeros((b, 1)), np.cumsum(seg_len, axis=1)], axis=1)  # (B, T + 1)
    total = cum[:, -1]  # (B,)
    n = np.floor(total / resolution_m + 1e-9).astype(np.int64) + 1  # samples at j * res <= total
    has_end = total - (n - 1) * resolution_m > 1e-3
    count = n + has_end
    short = total < 2 * resolution_m
    p_max = max(int(count.max()) if b else 2, 2)
    s = np.arange(p_max, dtype=np.float64)[None, :] * resolution_m  # (1, P)
    s = np.where(np.arange(p_max)[None, :] == np.where(has_end, n, -1)[:, None], total[:, None], s)  # end point
    s = np.minimum(s, total[:, None])  # (B, P)
    idx = (cum[:, None, :-1] <= s[:, :, None]).sum(-1) - 1  # (B, P) segment holding s
    idx = np.clip(idx, 0, seg.shape[1] - 1)
    # a stopped actor has zero-length segments: move to the last segment that starts at or before s
    start = np.take_along_axis(pts[:, :-1], idx[..., None], axis=1)  # (B, P, 2)
    vec = np.take_along_axis(seg, idx[..., None], axis=1)  # (B, P, 2)
    length = np.take_along_axis(seg_len, idx, axis=1)  # (B, P)
    frac = np.where(length > 0, (s - np.take_along_axis(cum, idx, axis=1)) / np.maximum(length, 1e-12), 0.0)
    path = start + np.clip(frac, 0.0, 1.0)[..., None] * vec  # (B, P, 2)
    valid = np.arange(p_max)[None, :] < count[:, None]  # (B, P)
    line = np.zeros((p_max, 2))
    line[:, 0] = np.linspace(0.0, 1.0, p_max)
    path = np.where(short[:, None, None], line[None], path)
    valid = np.where(short[:, None], True, valid)
    return path, valid


def along_cross_errors(trajectories: NDArray[np.floating], future_xy: NDArray[np.floating]) -> tuple[Array, Array]:
    """Along- and cross-track errors in the ground-truth path frame (App. C.2).

    Args:
        trajectories: (B, S, T, 2) predictions (any S selected modes).
        future_xy: (B, T, 2) ground truth.

    Returns:
        ``(ate, cte)``, each (B, S, T), metres.
    """
    pred = np.asarray(trajectories, dtype=np.float64)
    b, s, t = pred.shape[:3]
    path, valid = ground_truth_path(future_xy)
    truth = path_from_world(np.asarray(future_xy, dtype=np.float64), path, valid, extend_ends=True)  # (B, T)
    est = path_from_world(pred.reshape(b, s * t, 2), path, valid, extend_ends=True)  # (B, S * T)
    ate = np.abs(est.along_m.reshape(b, s, t) - truth.along_m[:, None, :])
    cte = np.abs(est.cross_m.reshape(b, s, t))
    return ate, cte


def actor_metrics(
    trajectories: NDArray[np.floating],
    probabilities: NDArray[np.floating],
    mode_valid: BoolArray,
    future_xy: NDArray[np.floating],
) -> dict[str, Array]:
    """Every metric per actor.

    Args:
        trajectories: (B, K, T, 2) predictions in the actor frame.
        probabilities: (B, K).
        mode_valid: (B, K), at least one valid mode per actor.
        future_xy: (B, T, 2) ground truth (fully observed).

    Returns:
        name -> (B,) array, plus ``min3_ate_t`` / ``min3_cte_t`` of shape (B, T) (errors per horizon).
    """
    pred = np.asarray(trajectories, dtype=np.float64)
    gt = np.asarray(future_xy, dtype=np.float64)
    valid = np.asarray(mode_valid, dtype=bool)
    if not valid.any(axis=1).all():
        raise ValueError("actor_metrics: every actor needs at least one valid mode")
    b, k_all = pred.shape[:2]
    rows = np.arange(b)
    d = np.linalg.norm(pred - gt[:, None], axis=-1)  # (B, K, T)
    ade = np.where(valid, d.mean(-1), np.inf)  # (B, K)
    fde = np.where(valid, d[..., -1], np.inf)  # (B, K)
    miss = np.where(valid, d.max(-1) >= MISS_TOLERANCE_M, True)  # (B, K)
    order = rank_modes(probabilities, valid)  # (B, K)
    n_valid = valid.sum(-1)  # (B,)
    ade_o = np.take_along_axis(ade, order, axis=1)
    fde_o = np.take_along_axis(fde, order, axis=1)
    miss_o = np.take_along_axis(miss, order, axis=1)
    pos = np.arange(k_all)[None, :]
    out: dict[str, Array] = {}
    selected: dict[str, NDArray[np.int64]] = {}
    for k in (*K_VALUES, k_all):
        name = f"min{k}" if k != k_all or k in K_VALUES else "minstar"
        within = pos < np.minimum(k, n_valid)[:, None]  # (B, K)
        best = np.argmin(np.where(within, ade_o, np.inf), axis=1)  # (B,)
        sel = order[rows, best]
        selected[name] = sel
        out[f"{name}_ade"] = ade[rows, sel]
        out[f"{name}_fde"] = fde[rows, sel]
        if name != "minstar":
            out[f"devkit_{name}_fde"] = np.where(within, fde_o, np.inf).min(axis=1)
    if "minstar" not in selected:  # K is one of K_VALUES: min_* is min over all modes anyway
        best_all = np.argmin(ade, axis=1)
        selected["minstar"] = best_all
        out["minstar_ade"] = ade[rows, best_all]
        out["minstar_fde"] = fde[rows, best_all]
    for k in MISS_K_VALUES:
        out[f"mr{k}"] = np.asarray(miss_o[:, :k].all(axis=1), dtype=np.float64)
    # E[ADE] over the EXPECTED_TOP_K most probable valid modes, renormalised (the paper's CoverNet footnote; it
    # changes nothing for models with fewer modes)
    top = np.zeros_like(valid)
    np.put_along_axis(top, order, pos < np.minimum(EXPECTED_TOP_K, n_valid)[:, None], axis=1)
    p = np.where(top, np.asarray(probabilities, dtype=np.float64), 0.0)
    total = p.sum(-1, keepdims=True)
    p = np.where(total > 0, p / np.where(total > 0, total, 1.0), top / np.maximum(top.sum(-1, keepdims=True), 1))
    out["expected_ade"] = (p * np.where(top, ade, 0.0)).sum(-1)
    names = ("min1", "min3", "minstar")
    chosen = np.stack([pred[rows, selected[n]] for n in names], axis=1)  # (B, 3, T, 2)
    ate, cte = along_cross_errors(chosen, gt)  # (B, 3, T)
    for i, n in enumerate(names):
        out[f"{n}_aate"] = ate[:, i].mean(-1)
        out[f"{n}_acte"] = cte[:, i].mean(-1)
    out["min3_ate_t"] = ate[:, 1]
    out["min3_cte_t"] = cte[:, 1]
    out["modes"] = n_valid.astype(np.float64)
    out["turning"] = is_turning(gt).astype(np.float64)
    return out


class MetricAccumulator:
    """Collects per-actor metrics over batches and summarises them (means; modes as mean and std)."""

    def __init__(self) -> None:
        self._parts: list[dict[str, Array]] = []

    def add(self, metrics: dict[str, Array]) -> None:
        """Add one batch of :func:`actor_metrics`."""
        self._parts.append(metrics)

    def arrays(self) -> dict[str, Array]:
        """All actors' values, concatenated."""
        if not self._parts:
            return {}
        return {k: np.concatenate([p[k] for p in self._parts]) for k in self._parts[0]}

    def summary(self) -> dict[str, dict[str, float | list[float]]]:
        """``{"all": {...}, "turning": {...}}``: counts, metric means, modes mean/std, per-horizon min_3 errors."""
        arrays = self.arrays()
        if not arrays:
            return {"all": {"count": 0}, "turning": {"count": 0}}
        turning = arrays["turning"] > 0
        return {"all": _summarise(arrays, np.ones_like(turning)), "turning": _summarise(arrays, turning)}


def _summarise(arrays: dict[str, Array], keep: BoolArray) -> dict[str, float | list[float]]:
    out: dict[str, float | list[float]] = {"count": int(keep.sum())}
    if not keep.any():
        return out
    for name, values in arrays.items():
        v = values[keep]
        if name == "turning":
            continue
        if v.ndim == 2:
            out[name] = [float(x) for x in v.mean(0)]
        else:
            out[name] = float(v.mean())
    out["modes_std"] = float(arrays["modes"][keep].std())
    return out


TABLE_COLUMNS: tuple[tuple[str, str], ...] = (
    ("min1_ade", "min_1 ADE"),
    ("min1_fde", "min_1 FDE"),
    ("min3_ade", "min_3 ADE"),
    ("min3_fde", "min_3 FDE"),
    ("min5_ade", "min_5 ADE"),
    ("min10_ade", "min_10 ADE"),
    ("expected_ade", "E[ADE]"),
)
"""The paper's Table 2 layout."""

EXTRA_COLUMNS: tuple[tuple[str, str], ...] = (
    ("min1_aate", "min_1 AATE"),
    ("min1_acte", "min_1 ACTE"),
    ("minstar_ade", "min_* ADE"),
    ("minstar_aate", "min_* AATE"),
    ("minstar_acte", "min_* ACTE"),
    ("mr1", "MR_1"),
    ("mr5", "MR_5"),
    ("mr10", "MR_10"),
)


def markdown_table(
    rows: Iterable[tuple[str, dict[str, float | list[float]]]], columns: tuple[tuple[str, str], ...]
) -> str:
    """A Markdown table: one row per (method, summary), the given (key, header) columns, 2 decimals."""
    header = "| Method | " + " | ".join(h for _, h in columns) + " |"
    rule = "|---|" + "---:|" * len(columns)
    lines = [header, rule]
    for name, summary in rows:
        cells = []
        for key, _ in columns:
            v = summary.get(key)
            cells.append(f"{v:.2f}" if isinstance(v, float) else "---")
        lines.append(f"| {name} | " + " | ".join(cells) + " |")
    return "\n".join(lines)
