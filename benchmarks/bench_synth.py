"""Benchmark: generating and writing synthetic nuScenes worlds (issue target: 100 scenes in < 2 min, one core).

Runs on one core (thread pools pinned to 1). For each city style it times, in one process:

- world: building the city map and simulating the scenes (``generate_world``);
- end to end: generate + write the nuScenes dataset to a temporary directory (``write_nuscenes``), the
  work of ``goalnet-data synth``;

and compares the end-to-end time with the 120 s reference budget for 100 scenes.

Usage::

    python benchmarks/bench_synth.py [--scenes 100] [--city grid organic] [--json out.json]
"""

from __future__ import annotations

import os

for _var in ("OMP_NUM_THREADS", "OPENBLAS_NUM_THREADS", "MKL_NUM_THREADS"):
    os.environ.setdefault(_var, "1")

import argparse  # noqa: E402
import json  # noqa: E402
import tempfile  # noqa: E402
import time  # noqa: E402
from pathlib import Path  # noqa: E402

from goalnet_data.sources.synthetic import CityStyle, WorldConfig, generate_world  # noqa: E402
from goalnet_data.sources.synthetic.nuscenes_writer import write_nuscenes  # noqa: E402

BUDGET_S_PER_100 = 120.0


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--scenes", type=int, default=100)
    parser.add_argument("--city", nargs="+", default=["grid", "organic"], choices=[s.value for s in CityStyle])
    parser.add_argument("--json", help="write the results here")
    args = parser.parse_args()
    result: dict[str, float | int] = {"scenes": args.scenes}
    for city in args.city:
        config = WorldConfig(style=CityStyle(city), num_scenes=args.scenes, seed=0)
        t0 = time.perf_counter()
        world = generate_world(config)
        t_world = time.perf_counter() - t0
        annotations = sum(int(s.scene.tracks.valid.sum()) for s in world.scenes)
        del world
        with tempfile.TemporaryDirectory() as tmp:
            t0 = time.perf_counter()
            stats = write_nuscenes(config, Path(tmp) / "ds")
            t_total = time.perf_counter() - t0
            size = sum(p.stat().st_size for p in Path(tmp).rglob("*") if p.is_file())
        budget = BUDGET_S_PER_100 * args.scenes / 100
        result.update(
            {
                f"{city}.world_s": round(t_world, 2),
                f"{city}.generate_and_write_s": round(t_total, 2),
                f"{city}.scenes_per_s": round(args.scenes / t_total, 2),
                f"{city}.annotations": int(stats["annotations"]),
                f"{city}.tracked_agent_frames": annotations,
                f"{city}.dataset_mb": round(size / 1e6, 1),
                f"{city}.budget_s": budget,
                f"{city}.within_budget": int(t_total < budget),
            }
        )
    for k, v in result.items():
        print(f"{k:36s} {v:12.2f}" if isinstance(v, float) else f"{k:36s} {v:12d}")
    if args.json:
        with open(args.json, "w") as fh:
            json.dump(result, fh, indent=2)


if __name__ == "__main__":
    main()
