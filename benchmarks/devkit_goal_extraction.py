"""Reference for bench_build.py: the same goal paths and past/future extracted with nuscenes-devkit.

Runs in the devkit's own virtualenv (it pins numpy<2): ``.venv-devkit/bin/python benchmarks/devkit_goal_extraction.py
--dataroot DIR --version v1.0-trainval --limit 300 [--mode tutorial|tuned]``. Imports nothing from goalnet.

- ``tutorial``: straightforward use of the devkit, as its tutorials write it: PredictHelper for 2 s of past and
  6 s of future, NuScenesMap.get_records_in_radius + discretize_lanes for the starting lanes within 2 m, a
  depth-first walk over get_outgoing_lane_ids out to 80 m, each lane discretized at 1 m when reached.
- ``tuned``: the same walk with every lane discretized once per map (cached as arrays with their bounding
  boxes), the starting lanes found by a bounding-box prefilter and one vectorized distance test, and the
  outgoing lanes cached.

Both walk by distance (a lane may come again around a loop; the 80 m bound ends every walk), as goalnet does.
Prints one JSON line with samples/s.
"""

from __future__ import annotations

import argparse
import json
import time

import numpy as np
from nuscenes import NuScenes
from nuscenes.eval.prediction.splits import get_prediction_challenge_split
from nuscenes.map_expansion.map_api import NuScenesMap
from nuscenes.prediction import PredictHelper


def goal_paths(m: NuScenesMap, x: float, y: float, radius: float = 2.0, depth_m: float = 80.0) -> list[np.ndarray]:
    """The tutorial way."""
    recs = m.get_records_in_radius(x, y, radius, ["lane", "lane_connector"])
    cands = recs["lane"] + recs["lane_connector"]
    disc = m.discretize_lanes(cands, 1.0)
    starts = []
    for tok in cands:
        pts = np.array(disc[tok])[:, :2] if disc[tok] else np.zeros((0, 2))
        if len(pts) and np.hypot(*(pts - [x, y]).T).min() <= radius:
            starts.append((tok, pts))
    out = []
    for tok, pts in starts:
        k = int(np.argmin(np.hypot(*(pts - [x, y]).T)))
        stack = [([tok], pts[k:], len(pts) - k - 1.0)]
        while stack:
            seq, acc, length = stack.pop()
            nxt = list(m.get_outgoing_lane_ids(seq[-1])) if length < depth_m else []
            if not nxt:
                out.append(acc)
                continue
            for n in nxt:
                d = np.array(m.discretize_lanes([n], 1.0)[n])[:, :2]
                stack.append((seq + [n], np.vstack([acc, d]), length + len(d) - 1.0))
    return out


class TunedMap:
    """Every lane of a map discretized once, with bounding boxes and outgoing lanes cached."""

    def __init__(self, m: NuScenesMap) -> None:
        tokens = [r["token"] for r in m.lane + m.lane_connector]
        disc = m.discretize_lanes(tokens, 1.0)
        self.tokens = [t for t in tokens if disc.get(t)]
        self.pts = {t: np.array(disc[t])[:, :2] for t in self.tokens}
        self.bbox = np.array([[*self.pts[t].min(axis=0), *self.pts[t].max(axis=0)] for t in self.tokens])
        self.out = {t: [n for n in m.get_outgoing_lane_ids(t) if n in self.pts] for t in self.tokens}

    def goal_paths(self, x: float, y: float, radius: float = 2.0, depth_m: float = 80.0) -> list[np.ndarray]:
        b = self.bbox
        near = np.flatnonzero((b[:, 0] - radius <= x) & (b[:, 2] + radius >= x) & (b[:, 1] - radius <= y)
                              & (b[:, 3] + radius >= y))  # fmt: skip
        out = []
        for i in near.tolist():
            tok = self.tokens[i]
            pts = self.pts[tok]
            d = np.hypot(pts[:, 0] - x, pts[:, 1] - y)
            k = int(np.argmin(d))
            if d[k] > radius:
                continue
            stack = [([tok], [pts[k:]], len(pts) - k - 1.0)]
            while stack:
                seq, parts, length = stack.pop()
                nxt = self.out[seq[-1]] if length < depth_m else []
                if not nxt:
                    out.append(np.vstack(parts))
                    continue
                for n in nxt:
                    p = self.pts[n]
                    stack.append((seq + [n], parts + [p], length + len(p) - 1.0))
        return out


def main() -> None:
    p = argparse.ArgumentParser()
    p.add_argument("--dataroot", required=True)
    p.add_argument("--version", default="v1.0-trainval")
    p.add_argument("--split", default="train")
    p.add_argument("--limit", type=int, default=300)
    p.add_argument("--mode", choices=("tutorial", "tuned"), default="tuned")
    a = p.parse_args()
    t0 = time.perf_counter()
    nusc = NuScenes(a.version, dataroot=a.dataroot, verbose=False)
    helper = PredictHelper(nusc)
    tokens = get_prediction_challenge_split(a.split, dataroot=a.dataroot)[: a.limit]
    maps: dict[str, NuScenesMap] = {}
    tuned: dict[str, TunedMap] = {}
    load_s = time.perf_counter() - t0
    t1 = time.perf_counter()
    n_paths = 0
    for token in tokens:
        inst, sample = token.split("_")
        ann = helper.get_sample_annotation(inst, sample)
        helper.get_past_for_agent(inst, sample, 2, in_agent_frame=False)
        helper.get_future_for_agent(inst, sample, 6, in_agent_frame=False)
        scene = nusc.get("scene", nusc.get("sample", sample)["scene_token"])
        loc = nusc.get("log", scene["log_token"])["location"]
        if loc not in maps:
            maps[loc] = NuScenesMap(a.dataroot, loc)
            if a.mode == "tuned":
                tuned[loc] = TunedMap(maps[loc])
        x, y = ann["translation"][0], ann["translation"][1]
        n_paths += len(tuned[loc].goal_paths(x, y) if a.mode == "tuned" else goal_paths(maps[loc], x, y))
    sec = time.perf_counter() - t1
    print(
        json.dumps(
            {
                "mode": a.mode,
                "samples": len(tokens),
                "goal_paths": n_paths,
                "seconds": sec,
                "load_seconds": load_s,
                "samples_per_s": len(tokens) / sec,
            }
        )
    )


if __name__ == "__main__":
    main()
