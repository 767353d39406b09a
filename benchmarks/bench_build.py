"""Benchmark: end-to-end ``goalnet-data build --source nuscenes`` on generated data, with references.

Every build runs in a fresh process with thread pools pinned to 1. Reported (medians over ``--repeats``):

- actor-samples/s with 1 and 2 workers on ``--scenes`` synthetic scenes (targets: >= 3,500/s with 1 worker);
- peak memory (max RSS) for N/2 and N scenes with 1 worker: it must not grow with the number of scenes;
- the ladder map (``ladder_dataroot.py``: a ladder of crossovers, 2^3 to 2^4 goal paths per starting lane, and
  a 62.8 m roundabout), 1 worker (target >= 1,500/s);
- process start plus map load for the embedded dataset (target <= 1 s), and the whole CLI build of it;
- the whole CLI build of the ``--scenes`` dataset with 1 worker (``cli_workers_1``: process start, table
  reading, build and the post-build diagnostics, which the in-process figures above leave out);
- whether the shards are byte-identical (sha256) between our 1- and 2-worker builds and, with a reference,
  to the reference's shards for every dataset (``shards_identical``);
- nuscenes-devkit extracting the same goal paths and past/future (``devkit_goal_extraction.py``, in the
  devkit's own virtualenv) the tuned way and the tutorial way, and our ratios to them (targets >= 3x, >= 80x);
- which build kernels ours uses (``ours_kernels``: ``c``, the compiled extension, or ``numpy``; set
  ``GOALNET_NO_EXT=1`` to measure the fallback);
- with ``--reference-repo DIR`` (e.g. a checkout of main), every goalnet measurement again with that code,
  interleaved with ours in the same run, and the ratios: on a shared machine absolute figures are noisy, the
  ratios much less so.

Usage::

    python benchmarks/bench_build.py [--scenes 40] [--repeats 3] [--reference-repo /path/to/main]
        [--dataroot DIR] [--devkit-python .venv-devkit/bin/python] [--json out.json]
"""

from __future__ import annotations

import argparse
import hashlib
import json
import os
import statistics
import subprocess
import sys
import tempfile
import time
from pathlib import Path
from typing import Any

ROOT = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(ROOT / "benchmarks"))

from ladder_dataroot import write_ladder_dataroot  # noqa: E402

ENV = dict(os.environ, OMP_NUM_THREADS="1", OPENBLAS_NUM_THREADS="1", MKL_NUM_THREADS="1", PYTHONPATH="")

TARGETS = {"samples_per_s_1_worker": 3500, "vs_devkit_tuned": 3.0, "vs_devkit_tutorial": 80.0,
           "ladder_samples_per_s": 1500, "start_and_map_load_s": 1.0}  # fmt: skip


def run_measured(cmd: list[str], cwd: Path = ROOT, env: dict[str, str] | None = None) -> tuple[float, int, str]:
    """Run a command; return (wall seconds, max RSS in MB of it and its waited-for children, stdout)."""
    start = time.perf_counter()
    proc = subprocess.Popen(cmd, stdout=subprocess.PIPE, stderr=subprocess.DEVNULL, env=env or ENV, text=True,
                            cwd=cwd)  # fmt: skip
    assert proc.stdout is not None
    out = proc.stdout.read()
    _, status, usage = os.wait4(proc.pid, 0)
    proc.returncode = os.waitstatus_to_exitcode(status)
    if proc.returncode != 0:
        raise SystemExit(f"command failed ({proc.returncode}) in {cwd}: {' '.join(cmd)}")
    return time.perf_counter() - start, usage.ru_maxrss // 1024, out


def build(repo: Path, dataroot: Path, out: Path, workers: int, version: str) -> tuple[float, int, int]:
    """One build with the code of ``repo`` (its root is the working directory, so it is imported first)."""
    code = (
        "import sys, time; from goalnet_data.pipeline.build import build_dataset;"
        "from goalnet_data.pipeline.config import PipelineConfig;"
        "from goalnet_data.sources.nuscenes.build_source import NuScenesSource;"
        f"src = NuScenesSource({str(dataroot)!r}, {version!r});"
        f"t = time.perf_counter(); r = build_dataset(src, {str(out)!r}, PipelineConfig(), workers={workers});"
        "print(r.rows, time.perf_counter() - t)"
    )
    _, rss, out_text = run_measured([sys.executable, "-c", code], cwd=repo)
    rows, seconds = out_text.split()
    return float(seconds), rss, int(rows)


def start_and_map_load(repo: Path) -> float:
    """Wall seconds of a fresh process that imports the CLI, opens the embedded dataset and loads its maps."""
    code = (
        "import goalnet_data.cli; from goalnet_data.sources.nuscenes.build_source import NuScenesSource, "
        "embedded_dataroot; from goalnet_data.sources.nuscenes.reader import NuScenesReader;"
        "src = NuScenesSource(embedded_dataroot(), 'v1.0-mini', embedded=True);"
        "names = sorted({i.map_name for i in src.reader.scenes(None)});"
        "[src.reader.map(n) for n in names]"
    )
    wall, _, _ = run_measured([sys.executable, "-c", code], cwd=repo)
    return wall


def cli_build(repo: Path, dataroot: Path, out: Path, version: str) -> tuple[float, int, int]:
    """A whole ``goalnet-data build`` process, 1 worker: (wall seconds, max RSS MB, rows)."""
    cmd = [sys.executable, "-m", "goalnet_data.cli", "build", "--source", "nuscenes", "--dataroot", str(dataroot),
           "--version", version, "--out", str(out), "--workers", "1", "--no-progress"]  # fmt: skip
    wall, rss, _ = run_measured(cmd, cwd=repo)
    rows = json.loads((out / "manifest.json").read_text())["rows"]
    return wall, rss, int(rows)


def shard_hashes(out: Path) -> list[str]:
    """sha256 of each shard file of a built dataset, in shard order."""
    return [hashlib.sha256(f.read_bytes()).hexdigest() for f in sorted((out / "shards").glob("*.arrow"))]


def cli_build_embedded(repo: Path, out: Path) -> float:
    cmd = [sys.executable, "-m", "goalnet_data.cli", "build", "--source", "nuscenes", "--out", str(out),
           "--workers", "1", "--no-progress"]  # fmt: skip
    wall, _, _ = run_measured(cmd, cwd=repo)
    return wall


def synth(out: Path, scenes: int) -> None:
    cmd = [sys.executable, "-m", "goalnet_data.cli", "synth", "--format", "nuscenes", "--out", str(out),
           "--scenes", str(scenes), "--city", "grid", "--seed", "7"]  # fmt: skip
    subprocess.run(cmd, check=True, stdout=subprocess.DEVNULL, stderr=subprocess.DEVNULL, cwd=ROOT, env=ENV)


def devkit(python: str, dataroot: Path, version: str, limit: int, mode: str) -> dict[str, Any]:
    cmd = [python, str(ROOT / "benchmarks" / "devkit_goal_extraction.py"), "--dataroot", str(dataroot),
           "--version", version, "--limit", str(limit), "--mode", mode]  # fmt: skip
    _, _, out = run_measured(cmd, env=dict(os.environ))
    result: dict[str, Any] = json.loads(out.strip().splitlines()[-1])
    return result


def median(xs: list[float]) -> float:
    return round(statistics.median(xs), 3)


def main() -> None:
    p = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    p.add_argument("--scenes", type=int, default=40)
    p.add_argument("--repeats", type=int, default=1, help="builds per measurement (medians are reported)")
    p.add_argument("--dataroot", type=Path, default=None, help="use this dataset instead of generating one")
    p.add_argument("--version", default="v1.0-trainval")
    p.add_argument("--reference-repo", type=Path, default=None, help="also measure this checkout's code (e.g. main)")
    p.add_argument("--devkit-python", default=str(ROOT / ".venv-devkit" / "bin" / "python"))
    p.add_argument("--devkit-limit", type=int, default=300, help="samples for the tuned devkit reference")
    p.add_argument("--tutorial-limit", type=int, default=40, help="samples for the tutorial devkit reference")
    p.add_argument("--skip", nargs="*", default=[],
                   choices=["workers2", "memory", "ladder", "startup", "devkit", "cli"])  # fmt: skip
    p.add_argument("--json", help="write results here")
    a = p.parse_args()
    repos = {"ours": ROOT}
    if a.reference_repo is not None:
        repos["reference"] = a.reference_repo.resolve()
    result: dict[str, Any] = {"repos": {k: str(v) for k, v in repos.items()}, "repeats": a.repeats}
    # which projection code ours runs: the compiled kernels or the numpy fallback (GOALNET_NO_EXT=1 forces it)
    kernels = subprocess.run([sys.executable, "-c", "from goalnet_data import _ext; print(_ext.backend())"], cwd=ROOT,
                             env=ENV, capture_output=True, text=True, check=True).stdout.strip()  # fmt: skip
    with tempfile.TemporaryDirectory() as tmp_s:
        tmp = Path(tmp_s)
        if a.dataroot is None:
            full, half = tmp / "full", tmp / "half"
            synth(full, a.scenes)
            synth(half, a.scenes // 2)
        else:
            full, half = a.dataroot, None
        ladder = tmp / "ladder"
        write_ladder_dataroot(ladder, a.version)

        def measure(key: str, fn: Any) -> None:
            """Interleave the repos, ``repeats`` rounds; store per-repo lists, then medians."""
            runs: dict[str, list[Any]] = {r: [] for r in repos}
            for i in range(a.repeats):
                for name, repo in repos.items():
                    runs[name].append(fn(repo, tmp / f"{key}-{name}-{i}"))
            for name in repos:
                result.setdefault(name, {})[key] = runs[name]

        plan = [("workers_1", lambda r, o: build(r, full, o, 1, a.version))]
        if "workers2" not in a.skip:
            plan.append(("workers_2", lambda r, o: build(r, full, o, 2, a.version)))
        if "memory" not in a.skip and half is not None:
            plan.append(("half_scenes_workers_1", lambda r, o: build(r, half, o, 1, a.version)))
        if "ladder" not in a.skip:
            plan.append(("ladder_workers_1", lambda r, o: build(r, ladder, o, 1, a.version)))
        if "cli" not in a.skip:
            plan.append(("cli_workers_1", lambda r, o: cli_build(r, full, o, a.version)))
        if "startup" not in a.skip:
            plan.append(("start_and_map_load_s", lambda r, o: start_and_map_load(r)))
            plan.append(("cli_build_embedded_s", lambda r, o: cli_build_embedded(r, o)))
        for key, fn in plan:
            measure(key, fn)
        summary: dict[str, Any] = {"ours_kernels": kernels}
        for name in repos:
            res = result[name]
            s: dict[str, Any] = {}
            for key in ("workers_1", "workers_2", "ladder_workers_1", "half_scenes_workers_1", "cli_workers_1"):
                if key in res:
                    runs = res[key]
                    s[key] = {
                        "rows": runs[0][2],
                        "samples_per_s": median([r[2] / r[0] for r in runs]),
                        "seconds": median([r[0] for r in runs]),
                        "max_rss_mb": max(r[1] for r in runs),
                    }
            for key in ("start_and_map_load_s", "cli_build_embedded_s"):
                if key in res:
                    s[key] = median(res[key])
            summary[name] = s
        if "reference" in repos:
            ratios = {}
            for key in ("workers_1", "workers_2", "ladder_workers_1", "cli_workers_1"):
                if key in result["ours"]:
                    per_round = [
                        (o[2] / o[0]) / (r[2] / r[0])
                        for o, r in zip(result["ours"][key], result["reference"][key], strict=True)
                    ]
                    ratios[f"{key}_speedup"] = median(per_round)
            summary["ours_vs_reference"] = ratios
        identical: dict[str, bool] = {}
        if "workers_2" in result["ours"]:
            identical["ours_1_vs_2_workers"] = shard_hashes(tmp / "workers_1-ours-0") == shard_hashes(
                tmp / "workers_2-ours-0"
            )
        if "reference" in repos:
            for key in ("workers_1", "workers_2", "half_scenes_workers_1", "ladder_workers_1", "cli_workers_1"):
                if key in result["ours"]:
                    ours_h = shard_hashes(tmp / f"{key}-ours-0")
                    identical[f"{key}_ours_vs_reference"] = bool(ours_h) and ours_h == shard_hashes(
                        tmp / f"{key}-reference-0"
                    )
        summary["shards_identical"] = identical
        ours = summary["ours"]["workers_1"]["samples_per_s"]
        if "devkit" not in a.skip and Path(a.devkit_python).exists():
            tuned = devkit(a.devkit_python, full, a.version, a.devkit_limit, "tuned")
            tutorial = devkit(a.devkit_python, full, a.version, a.tutorial_limit, "tutorial")
            summary["devkit"] = {"tuned": tuned, "tutorial": tutorial}
            summary["speedup_vs_devkit_tuned_1_worker"] = round(ours / tuned["samples_per_s"], 2)
            summary["speedup_vs_devkit_tutorial_1_worker"] = round(ours / tutorial["samples_per_s"], 1)
        elif "devkit" not in a.skip:
            summary["devkit"] = f"skipped: {a.devkit_python} not found (bash scripts/ci-devkit-venv.sh creates it)"
        checks = {"samples_per_s_1_worker": ours >= TARGETS["samples_per_s_1_worker"]}
        if "speedup_vs_devkit_tuned_1_worker" in summary:
            checks["vs_devkit_tuned"] = summary["speedup_vs_devkit_tuned_1_worker"] >= TARGETS["vs_devkit_tuned"]
            checks["vs_devkit_tutorial"] = (
                summary["speedup_vs_devkit_tutorial_1_worker"] >= TARGETS["vs_devkit_tutorial"]
            )
        if "ladder_workers_1" in summary["ours"]:
            checks["ladder_samples_per_s"] = (
                summary["ours"]["ladder_workers_1"]["samples_per_s"] >= TARGETS["ladder_samples_per_s"]
            )
        if "start_and_map_load_s" in summary["ours"]:
            checks["start_and_map_load_s"] = summary["ours"]["start_and_map_load_s"] <= TARGETS["start_and_map_load_s"]
        summary["targets"] = TARGETS
        summary["targets_met"] = checks
        summary["raw"] = result
        print(json.dumps(summary, indent=2))
        if a.json:
            Path(a.json).write_text(json.dumps(summary, indent=2))


if __name__ == "__main__":
    main()
