"""Benchmark: ingest throughput of --source av2 and --source womd against --source nuscenes.

Ingest = ``source.load(key)`` for every scene: files -> checked :class:`~goalnet_data.scene.Scene` with its
rows selected (no features). Each source is timed in the same process, ``--repeats`` times; the figures are the
medians, and the ratios are against nuScenes measured in the same run (absolute numbers depend on the machine
and its load; the ratios are what to compare). Units:

- ``obs/s``: valid (agent, step) observations read per second, at each dataset's native rate (AV2 / WOMD
  10 Hz tracks; nuScenes 2 Hz annotations, so one nuScenes observation stands for five 10 Hz ones);
- ``MB/s``: input bytes (tables + maps, parquet + map JSON, TFRecords) per second;
- ``scenes/s``.

Inputs: the real scenarios under ``--realdata`` (``../shared/realdata``; AV2 one scenario, WOMD two records,
nuScenes v1.0-mini when present) and synthetic ones written here in each format (AV2: ``--av2-scenarios`` copies
of a 110-step scenario; WOMD: ``--womd-records`` records; nuScenes: the embedded sample dataset).

Usage::

    python benchmarks/bench_sources.py [--repeats 5] [--realdata DIR] [--json FILE]
"""

from __future__ import annotations

import argparse
import json
import shutil
import statistics
import sys
import tempfile
import time
from collections.abc import Callable
from pathlib import Path
from typing import Any

ROOT = Path(__file__).resolve().parents[1]
sys.path[:0] = [str(ROOT), str(ROOT / "tests" / "sources" / "av2"), str(ROOT / "tests" / "sources" / "womd")]

from goalnet_data.pipeline.source import SceneSource  # noqa: E402


def _bytes(files: list[Path]) -> int:
    return sum(f.stat().st_size for f in files)


def measure(name: str, make: Callable[[], SceneSource], files: list[Path], repeats: int) -> dict[str, Any]:
    """Median ingest time of every scene of a fresh source (source construction included)."""
    times, obs, scenes = [], 0, 0
    for _ in range(repeats):
        t = time.perf_counter()
        src = make()
        obs, scenes = 0, 0
        for key in src.scene_keys():
            sc = src.load(key)
            native = (sc.report or {}).get("observations_10hz")
            obs += int(sc.scene.tracks.valid.sum()) if native is None else int(native)
            scenes += 1
        times.append(time.perf_counter() - t)
    med = statistics.median(times)
    return {
        "input": name,
        "scenes": scenes,
        "observations": obs,
        "bytes": _bytes(files),
        "median_s": med,
        "obs_per_s": obs / med,
        "mb_per_s": _bytes(files) / 1e6 / med,
        "scenes_per_s": scenes / med,
        "runs_s": times,
    }


def main(argv: list[str] | None = None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--repeats", type=int, default=5)
    ap.add_argument("--realdata", type=Path, default=ROOT.parent / "shared" / "realdata")
    ap.add_argument("--av2-scenarios", type=int, default=20)
    ap.add_argument("--womd-records", type=int, default=20)
    ap.add_argument("--json", type=Path, default=None)
    args = ap.parse_args(argv)

    from av2_files import write_scenario
    from womd_files import record_bytes, scenario, tfrecord

    from goalnet_data.sources.av2.build_source import Av2Source
    from goalnet_data.sources.nuscenes.build_source import NuScenesSource, embedded_dataroot
    from goalnet_data.sources.womd.build_source import WomdSource
    from goalnet_data.sources.womd.crc32c import implementation

    results: list[dict[str, Any]] = []
    with tempfile.TemporaryDirectory() as tmp:
        tmpd = Path(tmp)
        emb = embedded_dataroot()
        ns_files = [*sorted((emb / "v1.0-mini").glob("*.json")), *sorted((emb / "maps" / "expansion").glob("*.json"))]
        results.append(measure("nuscenes: embedded sample (4 scenes)", lambda: NuScenesSource(emb), ns_files,
                               args.repeats))  # fmt: skip
        mini = args.realdata / "nuscenes-mini"
        if (mini / "v1.0-mini" / "scene.json").is_file():
            files = sorted((mini / "v1.0-mini").glob("*.json")) + sorted((mini / "maps" / "expansion").glob("*.json"))
            results.append(measure("nuscenes: real v1.0-mini (10 scenes)", lambda: NuScenesSource(mini), files,
                                   args.repeats))  # fmt: skip
        for i in range(args.av2_scenarios):
            write_scenario(tmpd / "av2" / "val", f"syn-{i:03d}")
        av2_files = sorted((tmpd / "av2").rglob("*.*"))
        results.append(measure(f"av2: synthetic ({args.av2_scenarios} scenarios, 7 tracks)",
                               lambda: Av2Source(tmpd / "av2"), av2_files, args.repeats))  # fmt: skip
        real_av2 = args.realdata / "av2"
        if real_av2.is_dir():
            results.append(measure("av2: real scenario (58 tracks)", lambda: Av2Source(real_av2),
                                   sorted(real_av2.rglob("*.*[nt]")), args.repeats))  # fmt: skip
        womd = tmpd / "womd.tfrecord"
        womd.write_bytes(tfrecord(*(record_bytes(scenario(f"s{i}")) for i in range(args.womd_records))))
        results.append(measure(f"womd: synthetic ({args.womd_records} records, 6 tracks)", lambda: WomdSource([womd]),
                               [womd], args.repeats))  # fmt: skip
        real_womd = sorted((args.realdata / "womd").glob("*.tfrecord"))
        if real_womd:
            results.append(measure("womd: real records (83 + 257 tracks)", lambda: WomdSource(real_womd), real_womd,
                                   args.repeats))  # fmt: skip
        shutil.rmtree(tmpd, ignore_errors=True)
    ref = next(r for r in results if r["input"].startswith("nuscenes: real")) if any(
        r["input"].startswith("nuscenes: real") for r in results) else results[0]  # fmt: skip
    print(f"ingest, median of {args.repeats} runs (crc32c: {implementation()}); ratios vs {ref['input']}")
    print(f"{'input':48s} {'scenes':>6s} {'obs':>8s} {'obs/s':>10s} {'x ref':>6s} {'MB/s':>7s} {'x ref':>6s}")
    for r in results:
        print(f"{r['input']:48s} {r['scenes']:6d} {r['observations']:8d} {r['obs_per_s']:10,.0f} "
              f"{r['obs_per_s'] / ref['obs_per_s']:6.2f} {r['mb_per_s']:7.2f} {r['mb_per_s'] / ref['mb_per_s']:6.2f}")
    if args.json:
        args.json.write_text(json.dumps({"reference": ref["input"], "results": results}, indent=2))
    return 0


if __name__ == "__main__":
    sys.exit(main())
