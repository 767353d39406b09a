"""Benchmark: build throughput of the engines on one machine: local 1 and 2 workers vs Ray (its overhead).

All builds run in this process on the same generated nuScenes-format input (``goalnet-data synth``), each
variant ``--repeats`` times, interleaved so that load from other users of the machine hits every variant alike.
Reported: median seconds and actor-samples/s per variant, and each median's ratio to ``local_1`` (the reference,
measured in the same run). Variants:

- ``local_1``: in this process; ``local_2``: a 2-process pool;
- ``ray_2_warm``: 2 Ray tasks at a time on a local Ray instance started once before the timings (the cost of
  tasks and of moving results through Ray's object store);
- ``ray_2_cold``: the same with the engine starting and stopping its own Ray instance in each build (what
  ``goalnet-data build --engine ray`` without ``--ray-address`` costs on one machine).

Every variant's shards are checked byte-identical to ``local_1``'s. Usage::

    python benchmarks/bench_engines.py [--scenes 12] [--repeats 3] [--json out.json]
"""

from __future__ import annotations

import argparse
import json
import os
import shutil
import statistics
import subprocess
import sys
import tempfile
import time
from collections.abc import Callable
from pathlib import Path

from goalnet_data.pipeline.build import build_dataset
from goalnet_data.pipeline.config import PipelineConfig
from goalnet_data.pipeline.engine import RayEngine
from goalnet_data.sources.nuscenes.build_source import NuScenesSource

ROOT = Path(__file__).resolve().parents[1]


def synth(out: Path, scenes: int) -> None:
    cmd = [sys.executable, "-m", "goalnet_data.cli", "synth", "--format", "nuscenes", "--out", str(out)]
    cmd += ["--scenes", str(scenes), "--city", "grid", "--seed", "7"]
    subprocess.run(cmd, check=True, stdout=subprocess.DEVNULL, stderr=subprocess.DEVNULL)


def shard_hashes(ds: Path) -> list[str]:
    return [s["sha256"] for s in json.loads((ds / "manifest.json").read_text())["shards"]]


def main() -> None:
    p = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    p.add_argument("--scenes", type=int, default=12)
    p.add_argument("--repeats", type=int, default=3)
    p.add_argument("--version", default="v1.0-trainval")
    p.add_argument("--json", help="write results here")
    a = p.parse_args()
    import ray

    os.environ.setdefault("OMP_NUM_THREADS", "1")
    with tempfile.TemporaryDirectory() as tmp_s:
        tmp = Path(tmp_s)
        data = tmp / "data"
        synth(data, a.scenes)
        source = NuScenesSource(str(data), a.version)
        pipeline = PipelineConfig()
        code_root = {"env_vars": {"PYTHONPATH": str(ROOT)}}

        def local(workers: int) -> Callable[[Path], None]:
            def run(out: Path) -> None:
                build_dataset(source, out, pipeline, workers=workers)

            return run

        def ray_warm(out: Path) -> None:  # the instance is (re)started before, outside the timing
            build_dataset(source, out, pipeline, engine=RayEngine())

        def ray_cold(out: Path) -> None:
            if ray.is_initialized():
                ray.shutdown()
            build_dataset(source, out, pipeline, engine=RayEngine(num_cpus=2))

        variants: dict[str, Callable[[Path], None]] = {
            "local_1": local(1),
            "local_2": local(2),
            "ray_2_cold": ray_cold,
            "ray_2_warm": ray_warm,
        }
        ray.init(num_cpus=2, include_dashboard=False, log_to_driver=False, runtime_env=code_root)
        build_dataset(source, tmp / "warmup", pipeline, engine=RayEngine())  # workers import goalnet once
        reference = shard_hashes(tmp / "warmup")
        rows = json.loads((tmp / "warmup" / "manifest.json").read_text())["rows"]
        seconds: dict[str, list[float]] = {k: [] for k in variants}
        for r in range(a.repeats):
            order = list(variants) if r % 2 == 0 else list(reversed(variants))
            for name in order:
                if name == "ray_2_warm" and not ray.is_initialized():
                    ray.init(num_cpus=2, include_dashboard=False, log_to_driver=False, runtime_env=code_root)
                    build_dataset(source, tmp / "rewarm", pipeline, engine=RayEngine())
                    shutil.rmtree(tmp / "rewarm")
                out = tmp / f"{name}-{r}"
                t0 = time.perf_counter()
                variants[name](out)
                seconds[name].append(time.perf_counter() - t0)
                print(f"repeat {r} {name}: {seconds[name][-1]:.2f} s", file=sys.stderr, flush=True)
                if shard_hashes(out) != reference:
                    raise SystemExit(f"{name}: shards differ from the reference build")
                shutil.rmtree(out)
        if ray.is_initialized():
            ray.shutdown()
        ref = statistics.median(seconds["local_1"])
        result: dict[str, object] = {"scenes": a.scenes, "rows": rows, "repeats": a.repeats, "cpus": os.cpu_count()}
        for name, secs in seconds.items():
            med = statistics.median(secs)
            result[name] = {
                "median_s": round(med, 3),
                "samples_per_s": round(rows / med, 1),
                "speedup_vs_local_1": round(ref / med, 2),
                "all_s": [round(s, 3) for s in secs],
            }
        print(json.dumps(result, indent=2))
        if a.json:
            Path(a.json).write_text(json.dumps(result, indent=2))


if __name__ == "__main__":
    main()
