"""Issue #15 item 3 diagnosis: where trained models lose to constant velocity, and what inputs differ.

Usage: python scripts/transfer_diagnose.py --shards NAME=DIR ... --run NAME=RUN_DIR ... [--out FILE.json]

For every dataset (eval rows, App. B.1) and every run it prints min_1 ADE broken down by speed bin, number of
goals, turning (App. D.1) and history length, next to constant velocity on the same rows; the error of the
velocity estimates a constant-velocity base can use (the row's 0.5 s backward difference, fits over the 2 s
history) against the speed the future actually starts with; and the distribution of what the networks see
(history, state, rollouts, path rasters) per dataset, with the Wasserstein-1 distance to the first dataset.
Diagnosis only: nothing here is used for training.
"""

from __future__ import annotations

import argparse
import itertools
import json
import sys
from pathlib import Path
from typing import Any

import numpy as np
import torch

from goalnet_data.shards import schema as S
from goalnet_data.turning import is_turning
from goalnet_model.augment import without_acceleration
from goalnet_model.batch import Batch
from goalnet_model.checkpoint import load_checkpoint
from goalnet_model.loader import Selection, ShardStream
from goalnet_model.metrics import rank_modes
from goalnet_model.models import build_model
from goalnet_model.predictor import history_speed

SPEED_BINS = (0.0, 0.5, 2.0, 5.0, 10.0, np.inf)
GOAL_BINS = ((0, 0), (1, 1), (2, 3), (4, 1000))


def w1(a: np.ndarray[Any, Any], b: np.ndarray[Any, Any]) -> float:
    """Wasserstein-1 between two 1-d samples (quantile functions on a common grid)."""
    q = np.linspace(0, 1, 201)
    return float(np.mean(np.abs(np.quantile(a, q) - np.quantile(b, q))))


def input_features(b: Batch) -> dict[str, np.ndarray[Any, Any]]:
    """Per-row scalars summarising what the networks see."""
    hv = b.history_valid.numpy()
    hx = b.history_xy.numpy()
    full = hv.all(1)
    step = np.diff(hx, axis=1)  # (B, H-1, 2)
    accel = np.diff(step, axis=1)  # (B, H-2, 2): second differences (jitter + real acceleration)
    jitter = np.where(full, np.linalg.norm(accel, axis=-1).mean(-1), np.nan)
    lateral = np.where(full, np.abs(hx[:, :, 1]).max(1), np.nan)
    mask = b.goal_mask.numpy()
    roll = b.goal_rollouts_ac.numpy()  # (B, N, T, 2)
    roll_cross = np.where(mask, np.abs(roll[..., 1]).max(-1), np.nan)
    rasters = b.goal_rasters.numpy()  # (B, N, C, L, W)
    out = {
        "speed_mps": b.speed_mps.numpy(),
        "accel_long": b.state.numpy()[:, 2],
        "yaw_rate": b.yaw_rate_rps.numpy(),
        "history_points": hv.sum(1).astype(np.float64),
        "history_jitter_m": jitter,
        "history_max_lateral_m": lateral,
        "history_len_m": np.where(full, np.linalg.norm(hx[:, 0] - hx[:, -1], axis=-1), np.nan),
        "rollout_6s_m": np.linalg.norm(b.rollout_xy.numpy()[:, -1], axis=-1),
        "goal_rollout_max_cross_m": np.nanmean(np.where(mask[..., None], roll_cross[..., None], np.nan), axis=(1, 2))
        if mask.any()
        else np.full(len(b), np.nan),
    }
    for c in range(rasters.shape[2]):
        m = rasters[:, :, c].mean((-1, -2))  # (B, N)
        with np.errstate(invalid="ignore"):
            out[f"raster_c{c}_mean"] = np.where(mask.any(1), (m * mask).sum(1) / np.maximum(mask.sum(1), 1), np.nan)
    return out


def collect(shards: str, runs: dict[str, Any]) -> dict[str, np.ndarray[Any, Any]]:
    """Per-row arrays of one eval dataset: features, targets, every run's min_1 ADE."""
    cols: dict[str, list[np.ndarray[Any, Any]]] = {}

    def put(k: str, v: np.ndarray[Any, Any]) -> None:
        cols.setdefault(k, []).append(np.asarray(v, dtype=np.float64))

    streams = {}
    for name, (_model, bev) in runs.items():
        streams[name] = ShardStream(shards, 256, Selection.EVAL, bev=bev)
    plain = ShardStream(shards, 256, Selection.EVAL)
    iters = {name: iter(s) for name, s in streams.items()}
    with torch.no_grad():
        for b in plain:
            fut = b.future_xy.numpy().astype(np.float64)
            v = b.speed_mps.numpy().astype(np.float64)
            t = np.arange(1, S.FUTURE_STEPS + 1) * 0.5
            cv = np.stack([v[:, None] * t, np.zeros((len(v), len(t)))], -1)
            put("cv_ade", np.linalg.norm(cv - fut, axis=-1).mean(-1))
            put("turning", is_turning(fut, b.future_valid.numpy()).astype(np.float64))
            put("num_goals", b.goal_mask.numpy().sum(1))
            put("true_speed_1s", np.linalg.norm(fut[:, 1], axis=-1) / 1.0)  # mean speed over the first second
            for k, val in input_features(b).items():
                put(k, val)
            for fit in ("last2", "fit3", "fit5"):
                put(f"speed_{fit}", history_speed(b, fit).numpy())
            for name, (model, _bev) in runs.items():
                bb = next(iters[name])
                assert bb.sample_id == b.sample_id and bb.actor_id == b.actor_id
                if name.endswith("-noacc"):  # test-time ablation: the row's acceleration removed
                    bb = without_acceleration(bb)
                pred = model.predict(bb)
                order = rank_modes(pred.probabilities.double().numpy(), pred.mode_valid.numpy())[:, 0]
                traj = pred.trajectories.double().numpy()[np.arange(len(order)), order]
                put(f"{name}_ade", np.linalg.norm(traj - fut, axis=-1).mean(-1))
                put(f"{name}_fde", np.linalg.norm(traj[:, -1] - fut[:, -1], axis=-1))
                put(f"{name}_top_from_goal", (order < pred.trajectories.shape[1] - 1).astype(np.float64))
                # along-track speed the top mode implies over its first second, vs the base speed
                put(f"{name}_speed_1s", np.linalg.norm(traj[:, 1], axis=-1) / 1.0)
    return {k: np.concatenate(v) for k, v in cols.items()}


def breakdown(d: dict[str, np.ndarray[Any, Any]], runs: list[str]) -> list[str]:
    """Markdown table rows: subset, count, CV ADE, each run's min_1 ADE."""
    subsets: list[tuple[str, np.ndarray[Any, Any]]] = [("all", np.ones_like(d["cv_ade"], bool))]
    for lo, hi in itertools.pairwise(SPEED_BINS):
        subsets.append((f"speed {lo:g}-{hi:g} m/s", (d["speed_mps"] >= lo) & (d["speed_mps"] < hi)))
    for lo, hi in GOAL_BINS:
        label = f"goals {lo}-{hi}" if hi != lo else f"goals {lo}"
        subsets.append((label, (d["num_goals"] >= lo) & (d["num_goals"] <= hi)))
    subsets.append(("turning", d["turning"] > 0))
    subsets.append(("not turning", d["turning"] == 0))
    subsets.append(("history < 5 points", d["history_points"] < S.HISTORY_POINTS))
    lines = ["| subset | rows | CV | " + " | ".join(runs) + " |", "|---|---:|---:|" + "---:|" * len(runs)]
    for label, keep in subsets:
        if not keep.any():
            continue
        vals = " | ".join(f"{d[f'{r}_ade'][keep].mean():.2f}" for r in runs)
        lines.append(f"| {label} | {int(keep.sum())} | {d['cv_ade'][keep].mean():.2f} | {vals} |")
    return lines


def main() -> int:
    """Print the tables; optionally write the per-dataset summaries as JSON."""
    p = argparse.ArgumentParser()
    p.add_argument("--shards", action="append", required=True, help="NAME=DIR (the first is the reference)")
    p.add_argument("--run", action="append", default=[], help="NAME=RUN_DIR")
    p.add_argument("--out", type=Path, default=None)
    args = p.parse_args()
    torch.set_num_threads(1)
    runs: dict[str, Any] = {}
    for spec in args.run:
        name, path = spec.split("=", 1)  # NAME-noacc: the same run evaluated with the acceleration set to 0
        meta, state = load_checkpoint(Path(path))
        model = build_model(meta.config.model)
        model.load_state_dict(state["model"])
        model.eval()
        runs[name] = (model, meta.config.model.bev if meta.config.model.kind.uses_bev else None)
    data = {}
    for spec in args.shards:
        name, path = spec.split("=", 1)
        data[name] = collect(path, runs)
    summary: dict[str, Any] = {}
    for name, d in data.items():
        print(f"\n## {name}: min_1 ADE by subset (eval rows)\n")
        print("\n".join(breakdown(d, list(runs))))
        print(f"\n{name}: velocity estimate vs the speed over the first future second (moving > 0.5 m/s)")
        mv = d["true_speed_1s"] > 0.5
        for est in ("speed_mps", "speed_last2", "speed_fit3", "speed_fit5", *[f"{r}_speed_1s" for r in runs]):
            err = d[est] - d["true_speed_1s"]
            print(f"  {est:18s} bias {np.mean(err):+.3f}  MAE {np.mean(np.abs(err)):.3f}  "
                  f"(moving: bias {np.mean(err[mv]):+.3f} MAE {np.mean(np.abs(err[mv])):.3f}; "
                  f"stationary rows: MAE {np.mean(np.abs(err[~mv])) if (~mv).any() else float('nan'):.3f})")
        for r in runs:
            zero = d["num_goals"] == 0
            print(f"  {r}: top mode from a goal in {100 * d[f'{r}_top_from_goal'].mean():.1f} % of rows; "
                  f"zero-goal rows {int(zero.sum())}")
        summary[name] = {k: float(np.nanmean(v)) for k, v in d.items()}
    ref_name = next(iter(data))
    ref = data[ref_name]
    print(f"\n## input features: median [p10, p90] per dataset, W1 to {ref_name}\n")
    prefixes = ("history", "raster", "speed_mps", "accel", "yaw", "rollout", "goal_rollout")
    feats = [k for k in ref if k.startswith(prefixes)]
    print("| feature | " + " | ".join(data) + " | " + " | ".join(f"W1 {n}" for n in list(data)[1:]) + " |")
    print("|---|" + "---|" * (2 * len(data) - 1))
    for f in feats:
        cells = []
        for d in data.values():
            v = d[f][np.isfinite(d[f])]
            q = np.quantile(v, [0.1, 0.5, 0.9]) if len(v) else None
            cells.append(f"{q[1]:.3g} [{q[0]:.3g}, {q[2]:.3g}]" if q is not None else "-")
        dists = []
        for d in list(data.values())[1:]:
            a, b = ref[f][np.isfinite(ref[f])], d[f][np.isfinite(d[f])]
            dists.append(f"{w1(a, b):.3g}" if len(a) and len(b) else "-")
        print(f"| {f} | " + " | ".join(cells) + " | " + " | ".join(dists) + " |")
    if args.out:
        args.out.write_text(json.dumps(summary, indent=2, sort_keys=True))
    return 0


if __name__ == "__main__":
    sys.exit(main())
