"""Issue #15 item 3 via item 2: do synthetic moving vehicles brake over their 6 s future? A quick numpy check.

Usage:
    python scripts/sim_brake_check.py [--city grid|organic] [--scenes N] [--seed S] [--set NAME=VALUE ...]
    python scripts/sim_brake_check.py --shards DIR [--shards DIR ...]

Simulator mode generates a world in memory (no files) and measures its annotated vehicle tracks; ``--set``
overrides a :mod:`goalnet_data.sources.synthetic.calibration` constant for this run (an ablation: which behaviour
causes the braking). Shard mode measures built shards (``goalnet-data build``) the same way, so that the
simulator figures can be checked against real nuScenes-mini rows.

Rows: vehicle rows (not parked) with the previous keyframe and the full 6 s future (12 keyframes at 2 Hz),
moving (speed >= 5 m/s, from the 0.5 s backward difference). Printed: the mean along-track offset of the 6 s
position from the constant-velocity base (``x(6 s) - 6 v`` in the row's heading frame), split by whether an
intersection lane lies 2-36 m ahead within 2.5 m of the heading line (the BEV check of ``results/realism/
transfer.md``; simulator mode only, from the lane graph's intersection lanes), the median along-track
acceleration over the next 2 s, the share of rows that slow below 2 m/s within the 6 s, the path-length offset
(speed loss without the turn geometry) and the offset of the rows that do not turn (heading change <= 10 deg).
Simulator mode runs 24 grid scenes in about 10 s. Diagnosis only.
"""

from __future__ import annotations

import argparse
import ast
import sys
from typing import Any

import numpy as np

Arr = np.ndarray[Any, Any]
HORIZON = 12
AHEAD_M = (2.0, 36.0)
HALF_WIDTH_M = 2.5
MOVING_MPS = 5.0


def _rows(x: Arr, y: Arr, yaw: Arr, valid: Arr, pts: Arr, inter: Arr) -> dict[str, Arr]:
    """Moving rows of one scene's vehicle tracks (A, T) with the intersection-lane points ``pts[inter]``."""
    out: dict[str, list[Arr]] = {k: [] for k in ("offset", "ahead", "acc2", "slow", "v", "arc", "turn")}
    ipts = pts[inter]
    n_t = x.shape[1]
    for t in range(1, n_t - HORIZON):
        ok = valid[:, t - 1 : t + HORIZON + 1].all(axis=1)
        if not ok.any():
            continue
        a = np.flatnonzero(ok)
        v = np.hypot(x[a, t] - x[a, t - 1], y[a, t] - y[a, t - 1]) / 0.5
        m = v >= MOVING_MPS
        a, v = a[m], v[m]
        if len(a) == 0:
            continue
        c, s = np.cos(yaw[a, t]), np.sin(yaw[a, t])
        dx = x[a, t + 1 : t + HORIZON + 1] - x[a, t : t + 1]
        dy = y[a, t + 1 : t + HORIZON + 1] - y[a, t : t + 1]
        along = dx * c[:, None] + dy * s[:, None]
        out["offset"].append(along[:, -1] - HORIZON * 0.5 * v)
        out["acc2"].append((along[:, 3] - 2.0 * v) / 2.0)
        step = np.hypot(np.diff(x[a, t : t + HORIZON + 1], axis=1), np.diff(y[a, t : t + HORIZON + 1], axis=1))
        out["slow"].append((step / 0.5 < 2.0).any(axis=1))
        out["v"].append(v)
        out["arc"].append(step.sum(axis=1) - HORIZON * 0.5 * v)
        dyaw = np.angle(np.exp(1j * (yaw[a, t + HORIZON] - yaw[a, t])))
        out["turn"].append(np.abs(dyaw) > np.radians(10.0))
        ahead = np.zeros(len(a), dtype=bool)
        for k in range(len(a)):
            px = ipts[:, 0] - x[a[k], t]
            py = ipts[:, 1] - y[a[k], t]
            lo = px * c[k] + py * s[k]
            la = -px * s[k] + py * c[k]
            ahead[k] = bool(((lo > AHEAD_M[0]) & (lo < AHEAD_M[1]) & (np.abs(la) < HALF_WIDTH_M)).any())
        out["ahead"].append(ahead)
    return {k: np.concatenate(val) if val else np.zeros(0) for k, val in out.items()}


def _merge(parts: list[dict[str, Arr]]) -> dict[str, Arr]:
    return {k: np.concatenate([p[k] for p in parts]) for k in parts[0]}


def report(name: str, r: dict[str, Arr]) -> str:
    """One table row."""
    off, ah = r["offset"], r["ahead"].astype(bool)
    if len(off) == 0:
        return f"| {name} | 0 | | | | | |"
    if "ahead_known" in r:  # shards: no BEV raster here
        split = "n/a | n/a"
    else:
        w = off[ah].mean() if ah.any() else float("nan")
        wo = off[~ah].mean() if (~ah).any() else float("nan")
        split = f"{100 * ah.mean():.0f} % | {w:+.1f} / {wo:+.1f}"
    return (
        f"| {name} | {len(off)} | {off.mean():+.1f} | {split} | "
        f"{np.median(r['acc2']):+.2f} | {100 * r['slow'].astype(bool).mean():.0f} % |" + _extra(r)
    )


def _extra(r: dict[str, Arr]) -> str:
    """Simulator-only columns: path-length offset (speed loss without the turn geometry), straight rows' offset."""
    if "arc" not in r:
        return " | |"
    st = ~r["turn"].astype(bool)
    return f" {r['arc'].mean():+.1f} | {100 * (~st).mean():.0f} % / {r['offset'][st].mean():+.1f} |"


HEADER = (
    "| dataset | moving rows | mean offset at 6 s (m) | intersection ahead | offset with / without (m) | "
    "median accel next 2 s (m/s^2) | slow below 2 m/s in 6 s | path-length offset (m) | turning / straight rows' "
    "offset (m) |\n|---|---:|---:|---:|---:|---:|---:|---:|---:|"
)


def from_world(city: str, scenes: int, seed: int) -> dict[str, Arr]:
    """Rows of a generated world."""
    from goalnet_data.scene.categories import AgentCategory as Category
    from goalnet_data.sources.synthetic.network import CityStyle
    from goalnet_data.sources.synthetic.world import WorldConfig, iter_scenes

    parts = []
    for sc in iter_scenes(WorldConfig(style=CityStyle(city), num_scenes=scenes, seed=seed)):
        tr = sc.scene.tracks
        g = sc.scene.lanes
        pt_lane = np.repeat(np.arange(len(g.length_m)), np.diff(g.offsets))
        veh = np.array([Category(int(c)).is_vehicle for c in tr.category]) & ~tr.parked.any(axis=1)
        parts.append(_rows(tr.x[veh], tr.y[veh], tr.yaw[veh], tr.valid[veh], g.points, g.is_intersection[pt_lane]))
    return _merge(parts)


def from_shards(path: str) -> dict[str, Arr]:
    """Rows of built shards (eval rows, App. B.1): the same measure on the stored future in the actor frame.

    The intersection-ahead split needs the BEV raster and is left out here (``ahead`` is all False); the turning
    split uses the heading of the future's last 0.5 s step.
    """
    from goalnet_model.loader import Selection, ShardStream

    out: dict[str, list[Arr]] = {k: [] for k in ("offset", "ahead", "acc2", "slow", "v", "arc", "turn")}
    for b in ShardStream(path, 512, Selection.EVAL):
        v = b.speed_mps.numpy().astype(np.float64)
        fut = b.future_xy.numpy().astype(np.float64)
        m = (v >= MOVING_MPS) & b.future_valid.numpy().all(axis=1)
        f = fut[m]
        out["offset"].append(f[:, -1, 0] - 6.0 * v[m])
        out["acc2"].append((f[:, 3, 0] - 2.0 * v[m]) / 2.0)
        prev = np.concatenate([np.zeros((len(f), 1, 2)), f], axis=1)
        step = np.linalg.norm(np.diff(prev, axis=1), axis=-1)
        out["slow"].append((step / 0.5 < 2.0).any(axis=1))
        out["arc"].append(step.sum(axis=1) - 6.0 * v[m])
        last = f[:, -1] - f[:, -2]
        out["turn"].append(np.abs(np.arctan2(last[:, 1], last[:, 0])) > np.radians(10.0))
        out["ahead"].append(np.zeros(len(f), dtype=bool))
        out["v"].append(v[m])
    res = {k: np.concatenate(val) for k, val in out.items()}
    res["ahead_known"] = np.zeros(0)
    return res


def main() -> int:
    """Print the table for a generated world or for shard directories."""
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--city", default="grid", choices=("grid", "organic"))
    ap.add_argument("--scenes", type=int, default=12)
    ap.add_argument("--seed", type=int, default=0)
    ap.add_argument("--set", action="append", default=[], metavar="NAME=VALUE")
    ap.add_argument("--label", default="")
    ap.add_argument("--shards", action="append", default=[], metavar="[NAME=]DIR")
    ap.add_argument("--no-header", action="store_true")
    args = ap.parse_args()
    from goalnet_data.sources.synthetic import calibration as C

    for item in args.set:
        name, _, value = item.partition("=")
        if not hasattr(C, name):
            print(f"unknown calibration constant {name!r}", file=sys.stderr)
            return 2
        setattr(C, name, ast.literal_eval(value))
    if not args.no_header:
        print(HEADER)
    if args.shards:
        for item in args.shards:
            name, _, path = item.rpartition("=")
            print(report(name or path, from_shards(path)), flush=True)
        return 0
    label = args.label or f"{args.city} {args.scenes} scenes seed {args.seed} {' '.join(args.set)}"
    print(report(label, from_world(args.city, args.scenes, args.seed)), flush=True)
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
