"""Benchmark: per-actor feature computation (goals + rollout + labels + raster) and the lane index.

Runs on one core (thread pools pinned to 1) on a procedural grid city of >= 10k lanes with 60 target actors per
frame among 400 cars, and reports medians over repeats together with a reference measured in the same process:

- features: the batched frame computation vs. the same features computed one actor at a time;
- lane index: ``LaneGraph.lanes_within`` vs. a brute-force scan over every centerline segment.

Usage::

    python benchmarks/bench_features.py [--grid 22] [--actors 60] [--repeats 7] [--json out.json]
"""

from __future__ import annotations

import os

for _var in ("OMP_NUM_THREADS", "OPENBLAS_NUM_THREADS", "MKL_NUM_THREADS"):
    os.environ.setdefault(_var, "1")

import argparse  # noqa: E402
import json  # noqa: E402
import statistics  # noqa: E402
import time  # noqa: E402

import numpy as np  # noqa: E402

from goalnet_data.features import compute_frame_features  # noqa: E402
from goalnet_data.raster import SceneControls  # noqa: E402
from goalnet_data.scene import Scene  # noqa: E402
from goalnet_data.testing import grid_city, lane_following_tracks  # noqa: E402


def brute_force_within(
    seg_a: np.ndarray, seg_v: np.ndarray, seg_lane: np.ndarray, x: float, y: float, r: float
) -> np.ndarray:
    dx, dy = x - seg_a[:, 0], y - seg_a[:, 1]
    t = np.clip((dx * seg_v[:, 0] + dy * seg_v[:, 1]) / (seg_v**2).sum(1), 0, 1)
    d = np.hypot(dx - t * seg_v[:, 0], dy - t * seg_v[:, 1])
    return np.unique(seg_lane[d <= r])


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--grid", type=int, default=22, help="intersections per side (22 -> ~10.7k lanes)")
    parser.add_argument("--actors", type=int, default=60, help="target actors per frame")
    parser.add_argument("--cars", type=int, default=400, help="cars in the scene")
    parser.add_argument("--frames", type=int, default=10, help="frames per repeat")
    parser.add_argument("--repeats", type=int, default=7)
    parser.add_argument("--json", help="write the results here")
    args = parser.parse_args()

    t0 = time.perf_counter()
    city = grid_city(args.grid, args.grid, duration_s=40.0)
    graph = city.graph()
    build_s = time.perf_counter() - t0
    tracks = lane_following_tracks(graph, args.cars, 30, seed=1)
    scene = Scene("bench", "grid", tracks, graph, city.stop_lines, city.traffic_lights)
    controls = SceneControls.build(graph, city.stop_lines, city.traffic_lights)
    targets = np.arange(args.actors)
    frames = range(4, 4 + args.frames)

    # warm-up
    compute_frame_features(scene, 4, targets, controls=controls)
    batched, single = [], []
    paths = 0
    for _ in range(args.repeats):
        t = time.perf_counter()
        for f in frames:
            out = compute_frame_features(scene, f, targets, controls=controls)
            paths += out.goals.num_paths
        batched.append(args.actors * args.frames / (time.perf_counter() - t))
        t = time.perf_counter()
        for f in frames[:2]:
            for a in targets:
                compute_frame_features(scene, f, [a], controls=controls)
        single.append(args.actors * 2 / (time.perf_counter() - t))

    rng = np.random.default_rng(0)
    lo, hi = graph.points.min(0), graph.points.max(0)
    # queries near lanes (actor positions) and anywhere in the city
    queries = np.concatenate([graph.points[rng.integers(len(graph.points), size=500)], rng.uniform(lo, hi, (500, 2))])
    is_start = np.ones(len(graph.points), bool)
    is_start[graph.offsets[1:] - 1] = False
    idx = np.flatnonzero(is_start)
    seg_a, seg_v = graph.points[idx], graph.points[idx + 1] - graph.points[idx]
    seg_lane = np.repeat(np.arange(len(graph)), np.diff(graph.offsets) - 1)
    index_us, brute_us = [], []
    for _ in range(args.repeats):
        t = time.perf_counter()
        for x, y in queries:
            graph.lanes_within(x, y, 2.0)
        index_us.append((time.perf_counter() - t) / len(queries) * 1e6)
        t = time.perf_counter()
        for x, y in queries[:100]:
            brute_force_within(seg_a, seg_v, seg_lane, x, y, 2.0)
        brute_us.append((time.perf_counter() - t) / 100 * 1e6)
    for x, y in queries[:200]:  # the index answers exactly what the scan answers
        assert (
            graph.lanes_within(x, y, 2.0).indices.tolist()
            == brute_force_within(seg_a, seg_v, seg_lane, x, y, 2.0).tolist()
        )

    result = {
        "lanes": len(graph),
        "segments": len(idx),
        "cars": args.cars,
        "targets_per_frame": args.actors,
        "goal_paths_per_actor": paths / (args.repeats * args.frames * args.actors),
        "graph_build_s": build_s,
        "features_actors_per_s_median": statistics.median(batched),
        "features_one_actor_at_a_time_actors_per_s_median": statistics.median(single),
        "features_speedup_vs_one_at_a_time": statistics.median(batched) / statistics.median(single),
        "lanes_within_us_median": statistics.median(index_us),
        "brute_force_scan_us_median": statistics.median(brute_us),
        "index_speedup_vs_scan": statistics.median(brute_us) / statistics.median(index_us),
    }
    for k, v in result.items():
        print(f"{k:52s} {v:12.2f}" if isinstance(v, float) else f"{k:52s} {v:12d}")
    if args.json:
        with open(args.json, "w") as fh:
            json.dump(result, fh, indent=2)


if __name__ == "__main__":
    main()
