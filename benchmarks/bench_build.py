"""Benchmark: end-to-end ``goalnet-data build --source nuscenes`` on generated data.

Reports, each build in a fresh process:

- actor-samples/s with 1 and 2 workers (the target is >= 1,000 per core);
- peak memory (max RSS of the build process) for N/2 and N scenes with 1 worker: it must not grow with the
  number of scenes;
- the same goal paths and past/future extracted with nuscenes-devkit (``devkit_goal_extraction.py``, run in the
  devkit's own virtualenv, default ``.venv-devkit``), as samples/s, and the ratio (target >= 20x).

Usage::

    python benchmarks/bench_build.py [--scenes 40] [--dataroot DIR] [--devkit-python .venv-devkit/bin/python]
"""

from __future__ import annotations

import argparse
import json
import os
import subprocess
import sys
import tempfile
import time
from pathlib import Path

ROOT = Path(__file__).resolve().parents[1]


def run_measured(cmd: list[str], env: dict[str, str] | None = None) -> tuple[float, int, str]:
    """Run a command; return (wall seconds, max RSS in MB of it and its waited-for children, stdout)."""
    start = time.perf_counter()
    proc = subprocess.Popen(cmd, stdout=subprocess.PIPE, stderr=subprocess.DEVNULL, env=env, text=True)
    assert proc.stdout is not None
    out = proc.stdout.read()
    _, status, usage = os.wait4(proc.pid, 0)
    proc.returncode = os.waitstatus_to_exitcode(status)
    if proc.returncode != 0:
        raise SystemExit(f"command failed ({proc.returncode}): {' '.join(cmd)}")
    return time.perf_counter() - start, usage.ru_maxrss // 1024, out


def build(dataroot: Path, out: Path, workers: int, version: str) -> tuple[float, int, int]:
    code = (
        "import sys, time; from goalnet_data.pipeline.build import build_dataset;"
        "from goalnet_data.pipeline.config import PipelineConfig;"
        "from goalnet_data.sources.nuscenes.build_source import NuScenesSource;"
        f"src = NuScenesSource({str(dataroot)!r}, {version!r});"
        f"t = time.perf_counter(); r = build_dataset(src, {str(out)!r}, PipelineConfig(), workers={workers});"
        "print(r.rows, time.perf_counter() - t)"
    )
    env = dict(os.environ, OMP_NUM_THREADS="1", OPENBLAS_NUM_THREADS="1", MKL_NUM_THREADS="1")
    _, rss, out_text = run_measured([sys.executable, "-c", code], env)
    rows, seconds = out_text.split()
    return float(seconds), rss, int(rows)


def synth(out: Path, scenes: int) -> None:
    cmd = [
        sys.executable,
        "-m",
        "goalnet_data.cli",
        "synth",
        "--format",
        "nuscenes",
        "--out",
        str(out),
        "--scenes",
        str(scenes),
        "--city",
        "grid",
        "--seed",
        "7",
    ]
    subprocess.run(cmd, check=True, stdout=subprocess.DEVNULL, stderr=subprocess.DEVNULL)


def main() -> None:
    p = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    p.add_argument("--scenes", type=int, default=40)
    p.add_argument("--dataroot", type=Path, default=None, help="use this dataset instead of generating one")
    p.add_argument("--version", default="v1.0-trainval")
    p.add_argument("--devkit-python", default=str(ROOT / ".venv-devkit" / "bin" / "python"))
    p.add_argument("--devkit-limit", type=int, default=300, help="samples for the devkit reference")
    p.add_argument("--json", help="write results here")
    a = p.parse_args()
    with tempfile.TemporaryDirectory() as tmp_s:
        tmp = Path(tmp_s)
        result: dict[str, object] = {}
        if a.dataroot is None:
            full, half = tmp / "full", tmp / "half"
            synth(full, a.scenes)
            synth(half, a.scenes // 2)
        else:
            full, half = a.dataroot, None
        for w in (1, 2):
            sec, rss, rows = build(full, tmp / f"out{w}", w, a.version)
            result[f"workers_{w}"] = {
                "rows": rows,
                "seconds": round(sec, 2),
                "samples_per_s": round(rows / sec, 1),
                "max_rss_mb": rss,
            }
        if half is not None:
            sec, rss, rows = build(half, tmp / "half_out", 1, a.version)
            result["half_scenes_workers_1"] = {"rows": rows, "max_rss_mb": rss}
        ours = result["workers_1"]["samples_per_s"]  # type: ignore[index]
        if Path(a.devkit_python).exists():
            cmd = [
                a.devkit_python,
                str(ROOT / "benchmarks" / "devkit_goal_extraction.py"),
                "--dataroot",
                str(full),
                "--version",
                a.version,
                "--limit",
                str(a.devkit_limit),
            ]
            _, _, out = run_measured(cmd)
            dk = json.loads(out.strip().splitlines()[-1])
            result["devkit"] = dk
            result["speedup_vs_devkit_1_worker"] = round(ours / dk["samples_per_s"], 1)  # type: ignore[operator]
        else:
            result["devkit"] = f"skipped: {a.devkit_python} not found (bash scripts/ci-devkit-venv.sh creates it)"
        print(json.dumps(result, indent=2))
        if a.json:
            Path(a.json).write_text(json.dumps(result, indent=2))


if __name__ == "__main__":
    main()
