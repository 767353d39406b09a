"""The transfer table of issue #15 item 3: min_1 ADE / FDE on real eval rows against constant velocity.

Usage: python scripts/transfer_table.py --real DIR --synthetic DIR --run MODEL=RUN_DIR [--run MODEL=RUN_DIR ...]

Synthetic columns: the run's validation (held-out scenes of the training world, from its checkpoint) and
every eval row of the synthetic dataset given (training scenes included). Runs that share MODEL are seeds of
one model: the table gives the mean over seeds and their spread (min..max),
and for the real rows the paired difference to constant velocity (evaluated on the same rows, the row's
0.5 s backward-difference speed along the heading) with two 95 % bootstrap intervals of the seed-mean
difference: over rows, and over scenes (whole scenes resampled, since the rows of one scene are not
independent). The constant-velocity reference needs no run.
"""

from __future__ import annotations

import argparse
import sys
from pathlib import Path
from typing import Any

import numpy as np
import torch

from goalnet_model.checkpoint import load_checkpoint
from goalnet_model.config import ModelConfig, ModelKind
from goalnet_model.evaluate import predict_stream
from goalnet_model.loader import Selection, ShardStream
from goalnet_model.metrics import actor_metrics
from goalnet_model.models import build_model
from goalnet_model.predictor import Predictor

RESAMPLES = 2000


def per_row(model: Predictor, bev: Any, shards: str) -> tuple[dict[str, np.ndarray[Any, Any]], list[str]]:
    """min_1 ADE / FDE per eval row and the rows' scene ids, in stream order."""
    ade, fde, scenes = [], [], []
    for batch, pred in predict_stream(model, ShardStream(shards, 256, Selection.EVAL, bev=bev), torch.device("cpu")):
        m = actor_metrics(
            pred.trajectories.double().numpy(),
            pred.probabilities.double().numpy(),
            pred.mode_valid.numpy(),
            batch.future_xy.double().numpy(),
        )
        ade.append(m["min1_ade"])
        fde.append(m["min1_fde"])
        scenes.extend(batch.scene_id)
    return {"ade": np.concatenate(ade), "fde": np.concatenate(fde)}, scenes


def paired_ci(diff: np.ndarray[Any, Any], scenes: list[str], seed: int = 0) -> tuple[tuple[float, float], ...]:
    """95 % percentile bootstrap intervals of mean(diff): resampling rows, then resampling whole scenes."""
    rng = np.random.default_rng(seed)
    n = len(diff)
    rows = diff[rng.integers(0, n, (RESAMPLES, n))].mean(1)
    ids = sorted(set(scenes))
    index = np.array([ids.index(s) for s in scenes])
    sums = np.bincount(index, weights=diff, minlength=len(ids))
    counts = np.bincount(index, minlength=len(ids)).astype(np.float64)
    pick = rng.integers(0, len(ids), (RESAMPLES, len(ids)))
    by_scene = sums[pick].sum(1) / counts[pick].sum(1)
    q = (0.025, 0.975)
    r, s = np.quantile(rows, q), np.quantile(by_scene, q)
    return (float(r[0]), float(r[1])), (float(s[0]), float(s[1]))


def main() -> int:
    """Print the markdown table."""
    p = argparse.ArgumentParser()
    p.add_argument("--real", required=True)
    p.add_argument("--synthetic", required=True)
    p.add_argument("--run", action="append", default=[], help="MODEL=RUN_DIR (repeat MODEL for seeds)")
    args = p.parse_args()
    torch.set_num_threads(1)
    cv = build_model(ModelConfig(kind=ModelKind.CV))
    groups: dict[str, list[Path]] = {}
    for spec in args.run:
        name, path = spec.split("=", 1)
        groups.setdefault(name, []).append(Path(path))
    cv_real, scenes = per_row(cv, None, args.real)
    cv_syn, _ = per_row(cv, None, args.synthetic)
    print(f"real eval rows {len(scenes)} in {len(set(scenes))} scenes; synthetic eval rows {len(cv_syn['ade'])}\n")
    print("| model | seeds | synthetic val min_1 ADE | synthetic all min_1 ADE | real min_1 ADE (seeds min..max) "
          "| real min_1 FDE | real ADE - CV, 95 % CI rows | 95 % CI scenes |")
    print("|---|---:|---:|---:|---:|---:|---:|---:|")
    print(f"| Constant velocity | - | - | {cv_syn['ade'].mean():.2f} | {cv_real['ade'].mean():.2f} | "
          f"{cv_real['fde'].mean():.2f} | - | - |")
    for name, paths in groups.items():
        real_ade, real_fde, syn_ade, val_ade = [], [], [], []
        for path in paths:
            meta, state = load_checkpoint(path)
            val_ade.append(float(meta.metrics.get("val", {}).get("min1_ade", float("nan"))))
            model = build_model(meta.config.model)
            model.load_state_dict(state["model"])
            bev = meta.config.model.bev if meta.config.model.kind.uses_bev else None
            real, real_scenes = per_row(model, bev, args.real)
            if real_scenes != scenes:
                raise SystemExit(f"{path}: eval rows differ from constant velocity's")
            syn, _ = per_row(model, bev, args.synthetic)
            real_ade.append(real["ade"])
            real_fde.append(real["fde"])
            syn_ade.append(syn["ade"].mean())
        seed_means = [float(a.mean()) for a in real_ade]
        diff = np.mean(real_ade, axis=0) - cv_real["ade"]
        (r0, r1), (s0, s1) = paired_ci(diff, scenes)
        spread = f"{min(seed_means):.2f}..{max(seed_means):.2f}" if len(paths) > 1 else "-"
        print(f"| {name} | {len(paths)} | {np.mean(val_ade):.2f} | {np.mean(syn_ade):.2f} | "
              f"{np.mean(seed_means):.2f} ({spread}) | "
              f"{np.mean([f.mean() for f in real_fde]):.2f} | {diff.mean():+.2f} [{r0:+.2f}, {r1:+.2f}] | "
              f"[{s0:+.2f}, {s1:+.2f}] |")
    return 0


if __name__ == "__main__":
    sys.exit(main())
