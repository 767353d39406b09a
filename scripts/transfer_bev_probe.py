"""Issue #15 item 3, the BEV baselines: test-time interventions on trained BEV models (MTP, MultiPath, CoverNet).

Usage: python scripts/transfer_bev_probe.py --shards NAME=DIR ... --run NAME=RUN_DIR ... [--out FILE.json]

For every dataset (eval rows, App. B.1) and every run it evaluates the checkpoint with its input changed at test
time, and prints min_1 ADE (most probable mode), min_K ADE over all modes, the top mode's mean probability, the
size of the top mode's offset from the constant-velocity base at 6 s, and the share of rows whose top mode moves
less than the base; next to constant velocity on the same rows. Interventions (the rest of the input unchanged):

- ``none``; ``zero:GROUP`` / ``shuffle:GROUP``: the BEV channel group set to 0 / taken from another row of the
  same batch (a fixed permutation), for the groups of :data:`GROUPS` and ``all`` (every channel);
- ``zero-state``: the actor-state features the encoder reads set to 0 (the constant-velocity base keeps the
  row's speed); ``zero-acc`` / ``zero-speed`` / ``zero-size``: only the acceleration / the velocity and speed /
  the length and width features set to 0.

Also prints the mean pixel value of every BEV channel per dataset (what the CNN sees). Diagnosis only.
"""

from __future__ import annotations

import argparse
import dataclasses
import json
import sys
from pathlib import Path
from typing import Any

import numpy as np
import torch

from goalnet_model.batch import Batch
from goalnet_model.checkpoint import load_checkpoint
from goalnet_model.config import BevChannel
from goalnet_model.loader import Selection, ShardStream
from goalnet_model.metrics import rank_modes
from goalnet_model.models import build_model
from goalnet_model.predictor import Predictor, constant_speed_base

C = BevChannel
GROUPS: dict[str, tuple[int, ...]] = {
    "lanes": (C.VEHICLE_LANE, C.LANE_COS, C.LANE_SIN, C.INTERSECTION_LANE, C.BIKE_LANE),
    "intersection": (C.INTERSECTION_LANE,),
    "areas": (C.CROSSWALK, C.DRIVABLE_AREA),
    "controls": (C.STOP_LINE, C.STOP_SIGN, C.YIELD_SIGN, C.RED_LIGHT, C.YELLOW_LIGHT, C.GREEN_LIGHT, C.LIGHT),
    "neighbours": (C.NEIGHBOR_BOX, C.NEIGHBOR_SPEED, C.NEIGHBOR_HISTORY),
    "actor": (C.ACTOR_HISTORY, C.ACTOR_BOX),
    "all": tuple(C),
}
FAST_MPS = 10.0
"""Rows at or above this speed get their own columns (where MTP lost most)."""
INTERVENTIONS = (
    "none",
    *[f"zero:{g}" for g in GROUPS],
    *[f"shuffle:{g}" for g in GROUPS if g != "all"],
    "zero-state",
    "zero-acc",
    "zero-speed",
    "zero-size",
)
STATE_PARTS = {"zero-acc": (2, 3), "zero-speed": (0, 1, 4), "zero-size": (6, 7)}
"""Columns of ``Batch.state`` each state intervention sets to 0 (``zero-state``: all of them)."""


def intervene(batch: Batch, name: str, perm: torch.Tensor) -> Batch:
    """``batch`` with the input change ``name`` (see the module docstring)."""
    if name == "none":
        return batch
    if name == "zero-state" or name in STATE_PARTS:
        state = torch.zeros_like(batch.state) if name == "zero-state" else batch.state.clone()
        state[:, list(STATE_PARTS.get(name, ()))] = 0.0
        return dataclasses.replace(batch, state=state)
    kind, group = name.split(":")
    assert batch.bev is not None
    bev = batch.bev.clone()
    idx = list(GROUPS[group])
    bev[:, idx] = 0.0 if kind == "zero" else batch.bev[perm][:, idx]
    return dataclasses.replace(batch, bev=bev)


def collect(shards: str, runs: dict[str, Predictor], bev_cfg: Any, interventions: list[str]) -> dict[str, Any]:
    """Per-row arrays: CV ADE, and per run and intervention the top-mode ADE, min-K ADE, probability, offset."""
    out: dict[str, list[np.ndarray[Any, Any]]] = {}
    channel_sum = None
    rows = 0

    def put(k: str, v: Any) -> None:
        out.setdefault(k, []).append(np.asarray(v, dtype=np.float64))

    gen = torch.Generator().manual_seed(0)
    with torch.no_grad():
        for batch in ShardStream(shards, 256, Selection.EVAL, bev=bev_cfg):
            assert batch.bev is not None
            s = batch.bev.double().mean((2, 3)).sum(0)
            channel_sum = s if channel_sum is None else channel_sum + s
            rows += len(batch)
            fut = batch.future_xy.double()
            base = constant_speed_base(batch).double()  # (B, T, 2)
            put("cv_ade", torch.linalg.vector_norm(base - fut, dim=-1).mean(-1))
            put("speed", batch.speed_mps)
            put("gt_dx6", fut[:, -1, 0] - base[:, -1, 0])
            perm = torch.randperm(len(batch), generator=gen)
            for rname, model in runs.items():
                for iv in interventions:
                    p = model.predict(intervene(batch, iv, perm))
                    probs = p.probabilities.double()
                    order = rank_modes(probs.numpy(), p.mode_valid.numpy())[:, 0]
                    ar = np.arange(len(order))
                    traj = p.trajectories.double()
                    top = traj[ar, order]  # (B, T, 2)
                    errs = torch.linalg.vector_norm(traj - fut[:, None], dim=-1).mean(-1)  # (B, K)
                    key = f"{rname}|{iv}"
                    put(f"{key}|ade", torch.linalg.vector_norm(top - fut, dim=-1).mean(-1))
                    put(f"{key}|minK", errs.min(-1).values)
                    put(f"{key}|prob", probs[ar, order])
                    put(f"{key}|offset6", torch.linalg.vector_norm(top[:, -1] - base[:, -1], dim=-1))
                    put(f"{key}|shorter", (top[:, -1].norm(dim=-1) < base[:, -1].norm(dim=-1) - 1.0).double())
                    put(f"{key}|dx6", top[:, -1, 0] - base[:, -1, 0])
    assert channel_sum is not None
    res: dict[str, Any] = {k: np.concatenate(v) for k, v in out.items()}
    res["channel_mean"] = (channel_sum / rows).numpy()
    return res


def main() -> int:
    """Print the tables; optionally write the summaries as JSON."""
    p = argparse.ArgumentParser()
    p.add_argument("--shards", action="append", required=True, help="NAME=DIR")
    p.add_argument("--run", action="append", required=True, help="NAME=RUN_DIR (a BEV model)")
    p.add_argument("--only", default=None, help="comma-separated interventions (default: all of them)")
    p.add_argument("--out", type=Path, default=None)
    args = p.parse_args()
    interventions = args.only.split(",") if args.only else list(INTERVENTIONS)
    if set(interventions) - set(INTERVENTIONS):
        raise SystemExit(f"unknown interventions {sorted(set(interventions) - set(INTERVENTIONS))}")
    torch.set_num_threads(1)
    runs: dict[str, Predictor] = {}
    bev_cfg = None
    for spec in args.run:
        name, path = spec.split("=", 1)
        meta, state = load_checkpoint(Path(path))
        if not meta.config.model.kind.uses_bev:
            raise SystemExit(f"{path}: {meta.config.model.display_name} reads no BEV raster")
        model = build_model(meta.config.model)
        model.load_state_dict(state["model"])
        model.eval()
        runs[name] = model
        if bev_cfg is not None and meta.config.model.bev != bev_cfg:
            raise SystemExit(f"{path}: a different BEV configuration than the first run's")
        bev_cfg = meta.config.model.bev
    summary: dict[str, Any] = {}
    data = {name: collect(path, runs, bev_cfg, interventions) for name, path in (s.split("=", 1) for s in args.shards)}
    for dname, d in data.items():
        print(f"\n## {dname}: {len(d['cv_ade'])} eval rows, constant velocity min_1 ADE {d['cv_ade'].mean():.2f}\n")
        fast = d["speed"] >= FAST_MPS
        print(f"ground truth along-track offset from the base at 6 s: all rows {d['gt_dx6'].mean():+.2f} m, rows at "
              f">= {FAST_MPS:g} m/s ({int(fast.sum())}) {d['gt_dx6'][fast].mean():+.2f} m; CV there "
              f"{d['cv_ade'][fast].mean():.2f}\n")
        print("| run | intervention | min_1 ADE | min_K ADE | top-mode prob | |offset| at 6 s, m | top shorter than CV "
              f"| top along-track offset at 6 s, m | >= {FAST_MPS:g} m/s: min_1 ADE | along-track offset |")
        print("|---|---|---:|---:|---:|---:|---:|---:|---:|---:|")
        for rname in runs:
            for iv in interventions:
                k = f"{rname}|{iv}"
                vals = {m: float(d[f"{k}|{m}"].mean()) for m in ("ade", "minK", "prob", "offset6", "shorter", "dx6")}
                vals["fast_ade"] = float(d[f"{k}|ade"][fast].mean())
                vals["fast_dx6"] = float(d[f"{k}|dx6"][fast].mean())
                summary[f"{dname}|{k}"] = vals
                print(f"| {rname} | {iv} | {vals['ade']:.2f} | {vals['minK']:.2f} | {vals['prob']:.2f} | "
                      f"{vals['offset6']:.2f} | {100 * vals['shorter']:.0f} % | {vals['dx6']:+.2f} | "
                      f"{vals['fast_ade']:.2f} | {vals['fast_dx6']:+.2f} |")
        summary[f"{dname}|cv"] = float(d["cv_ade"].mean())
    print("\n## mean pixel value per BEV channel\n")
    print("| channel | " + " | ".join(data) + " |")
    print("|---|" + "---:|" * len(data))
    for ch in C:
        print(f"| {ch.name} | " + " | ".join(f"{d['channel_mean'][ch]:.4f}" for d in data.values()) + " |")
    if args.out:
        args.out.write_text(json.dumps(summary, indent=2, sort_keys=True))
    return 0


if __name__ == "__main__":
    sys.exit(main())
