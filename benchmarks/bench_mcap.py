"""Benchmark: MCAP ingest and ``goalnet-data build --source mcap`` end to end.

Reports, each measurement in a fresh single-threaded process:

- **ingest**: tracked-object entities decoded per second on one core (protobuf decode through the file's own
  schemas + collection into arrays), and with the snapshot -> track conversion; target >= 100,000/s;
- **end to end**: actor-samples/s of ``build_dataset`` with 1 worker on MCAP logs, next to the same scenes
  built directly (no file format) and, when ``goalnet_data.sources.nuscenes`` and the synthetic writers are
  importable, next to the nuScenes build of a synthetic world and the MCAP build of the same world;
- **memory**: max RSS of loading one window (``McapConfig.max_scene_s``) of a log of ``--hour-s`` seconds at
  10 Hz, of reading the whole log's snapshots at once, and (``--hour-build``) of building the whole log.

Usage::

    python benchmarks/bench_mcap.py [--agents 100] [--hour-s 3600] [--json FILE]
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
ENV = dict(os.environ, OMP_NUM_THREADS="1", OPENBLAS_NUM_THREADS="1", MKL_NUM_THREADS="1")


def run_measured(code: str) -> tuple[dict[str, object], int]:
    """Run python code in a fresh process; return (its JSON output, max RSS in MB)."""
    proc = subprocess.Popen([sys.executable, "-c", code], stdout=subprocess.PIPE, env=ENV, text=True, cwd=ROOT)
    assert proc.stdout is not None
    out = proc.stdout.read()
    _, status, usage = os.wait4(proc.pid, 0)
    if os.waitstatus_to_exitcode(status) != 0:
        raise SystemExit(f"benchmark step failed:\n{code}")
    return json.loads(out.strip().splitlines()[-1]), usage.ru_maxrss // 1024


WRITE = """
import json, sys, time
import numpy as np
from goalnet_data.testing import grid_city, lane_following_tracks
from goalnet_data.scene.scene import Scene
from goalnet_data.sources.mcap.writer import write_scene_mcap
path, agents, seconds, rate, name = sys.argv[1], int(sys.argv[2]), float(sys.argv[3]), float(sys.argv[4]), sys.argv[5]
city = grid_city(4, 4, duration_s=seconds)
g = city.graph()
n = int(seconds * rate)
tr = lane_following_tracks(g, agents, n, step_s=1 / rate, seed=1, speed_range_mps=(2.0, 9.0))
scene = Scene(name, "bench-grid", tr, g, city.stop_lines, city.traffic_lights)
t = time.perf_counter()
write_scene_mcap(path, scene)
print(json.dumps({"entities": int(tr.valid.sum()), "write_s": time.perf_counter() - t}))
"""


def write_log(path: Path, agents: int, seconds: float, rate_hz: float) -> dict[str, object]:
    code = WRITE.replace("sys.argv[1]", repr(str(path))).replace("int(sys.argv[2])", str(agents))
    code = code.replace("float(sys.argv[3])", str(seconds)).replace("float(sys.argv[4])", str(rate_hz))
    code = code.replace("sys.argv[5]", repr(path.stem))
    out, _ = run_measured(code)
    return out


def ingest(path: Path) -> tuple[dict[str, object], int]:
    code = f"""
import json, time
from goalnet_data.sources.mcap.reader import read_log
from goalnet_data.sources.mcap.tracks import TrackConfig, build_tracks
t = time.perf_counter(); c = read_log({str(path)!r}); t_read = time.perf_counter() - t
t = time.perf_counter(); res, _ = build_tracks(c.snapshots, c.transforms, TrackConfig())
t_tracks = time.perf_counter() - t
e = c.snapshots.num_entities
print(json.dumps({{"entities": e, "decode_s": round(t_read, 3), "decoded_entities_per_s": round(e / t_read),
                  "with_tracks_entities_per_s": round(e / (t_read + t_tracks)), "tracks": res.tracks.num_agents,
                  "frames": res.tracks.num_frames}}))
"""
    return run_measured(code)


def build(inputs: list[Path], out: Path, direct: bool) -> tuple[dict[str, object], int]:
    code = f"""
import json, time
from goalnet_data.pipeline.build import build_dataset
from goalnet_data.pipeline.config import PipelineConfig
from goalnet_data.sources.mcap.build_source import McapSource
src = McapSource.from_inputs({[str(p) for p in inputs]!r})
if {direct!r}:
    import dataclasses
    from goalnet_data.pipeline.source import SourceScene
    loaded = {{k: src.load(k) for k in src.scene_keys()}}
    class Direct:
        name = "direct"
        def describe(self): return {{"kind": "direct"}}
        def scene_keys(self): return list(loaded)
        def load(self, key): return loaded[key]
    src = Direct()
t = time.perf_counter(); r = build_dataset(src, {str(out)!r}, PipelineConfig(), workers=1); s = time.perf_counter() - t
print(json.dumps({{"rows": r.rows, "seconds": round(s, 2), "samples_per_s": round(r.rows / s, 1)}}))
"""
    return run_measured(code)


def window_memory(path: Path) -> tuple[dict[str, object], int, dict[str, object], int]:
    one = f"""
import json, time
from goalnet_data.sources.mcap.build_source import McapSource
src = McapSource.from_inputs([{str(path)!r}])
keys = src.scene_keys()
t = time.perf_counter(); sc = src.load(keys[len(keys) // 2]); s = time.perf_counter() - t
print(json.dumps({{"windows": len(keys), "load_s": round(s, 2), "frames": sc.scene.tracks.num_frames,
                  "agents": sc.scene.tracks.num_agents}}))
"""
    whole = f"""
import json
from goalnet_data.sources.mcap.reader import read_log
c = read_log({str(path)!r})
print(json.dumps({{"entities": c.snapshots.num_entities}}))
"""
    a, rss_a = run_measured(one)
    b, rss_b = run_measured(whole)
    return a, rss_a, b, rss_b


def hour_build(path: Path, out: Path) -> tuple[dict[str, object], int]:
    code = f"""
import json, time
from goalnet_data.pipeline.build import build_dataset
from goalnet_data.pipeline.config import PipelineConfig
from goalnet_data.sources.mcap.build_source import McapSource
src = McapSource.from_inputs([{str(path)!r}])
t = time.perf_counter(); r = build_dataset(src, {str(out)!r}, PipelineConfig(), workers=1); s = time.perf_counter() - t
print(json.dumps({{"windows": len(src.scene_keys()), "rows": r.rows, "seconds": round(s, 1),
                  "samples_per_s": round(r.rows / s, 1)}}))
"""
    return run_measured(code)


def baseline_rss() -> int:
    _, rss = run_measured(
        "import json, goalnet_data.sources.mcap.build_source, goalnet_data.pipeline.build; print('{}')"
    )
    return rss


def world_comparison(tmp: Path, scenes: int) -> dict[str, object]:
    """nuScenes build of a synthetic world vs the MCAP build of the same world (when the writers exist)."""
    try:
        from goalnet_data.sources.nuscenes.build_source import NuScenesSource  # noqa: F401
        from goalnet_data.sources.synthetic.mcap_writer import write_world_mcap  # noqa: F401
        from goalnet_data.sources.synthetic.nuscenes_writer import write_nuscenes  # noqa: F401
    except ImportError as exc:
        return {"skipped": str(exc)}
    code = f"""
import json, time
from goalnet_data.pipeline.build import build_dataset
from goalnet_data.pipeline.config import PipelineConfig
from goalnet_data.sources.mcap.build_source import McapSource
from goalnet_data.sources.synthetic.mcap_writer import write_world_mcap
from goalnet_data.sources.nuscenes.build_source import NuScenesSource
from goalnet_data.sources.synthetic.nuscenes_writer import write_nuscenes
from goalnet_data.sources.synthetic.world import WorldConfig
cfg = WorldConfig(num_scenes={scenes}, seed=3)
write_nuscenes(cfg, {str(tmp / "nusc")!r})
write_world_mcap(cfg, {str(tmp / "mcapw")!r})
out = {{}}
for name, src in (("nuscenes", NuScenesSource({str(tmp / "nusc")!r}, "v1.0-trainval")),
                  ("mcap", McapSource.from_inputs([{str(tmp / "mcapw")!r}]))):
    t = time.perf_counter(); r = build_dataset(src, {str(tmp)!r} + "/out-world-" + name, PipelineConfig(), workers=1)
    s = time.perf_counter() - t
    out[name] = {{"rows": r.rows, "seconds": round(s, 2), "samples_per_s": round(r.rows / s, 1)}}
print(json.dumps(out))
"""
    out, _ = run_measured(code)
    return out


def main() -> None:
    p = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    p.add_argument("--agents", type=int, default=100, help="objects per snapshot in the ingest log")
    p.add_argument("--ingest-s", type=float, default=120.0, help="length of the 10 Hz ingest log")
    p.add_argument("--hour-s", type=float, default=3600.0, help="length of the long log for the memory figure")
    p.add_argument("--hour-agents", type=int, default=50)
    p.add_argument("--world-scenes", type=int, default=8)
    p.add_argument("--hour-build", action="store_true", help="also build the whole long log (minutes)")
    p.add_argument("--skip-world", action="store_true", help="skip the synthetic-world comparison")
    p.add_argument("--json", help="write results here")
    a = p.parse_args()
    result: dict[str, object] = {}
    with tempfile.TemporaryDirectory() as tmp_s:
        tmp = Path(tmp_s)
        log = tmp / "ingest.mcap"
        result["ingest_log"] = {**write_log(log, a.agents, a.ingest_s, 10.0), "bytes": log.stat().st_size}
        result["ingest"], _ = ingest(log)
        logs = []
        for k in range(4):  # four 20 s logs at 2 Hz, 40 agents
            p2 = tmp / f"scene-{k}.mcap"
            write_log(p2, 40, 20.0, 2.0)
            logs.append(p2)
        result["end_to_end_mcap_1_worker"], rss = build(logs, tmp / "out-mcap", direct=False)
        result["end_to_end_mcap_1_worker"]["max_rss_mb"] = rss  # type: ignore[index]
        result["same_scenes_direct_1_worker"], _ = build(logs, tmp / "out-direct", direct=True)
        if not a.skip_world:
            result["world_nuscenes_vs_mcap_1_worker"] = world_comparison(tmp, a.world_scenes)
        hour = tmp / "hour.mcap"
        t = time.perf_counter()
        info = write_log(hour, a.hour_agents, a.hour_s, 10.0)
        result["long_log"] = {**info, "seconds": a.hour_s, "bytes": hour.stat().st_size,
                              "generate_s": round(time.perf_counter() - t, 1)}  # fmt: skip
        one, rss_one, whole, rss_whole = window_memory(hour)
        result["long_log_one_window"] = {**one, "max_rss_mb": rss_one}
        result["long_log_all_snapshots_at_once"] = {**whole, "max_rss_mb": rss_whole}
        if a.hour_build:
            result["long_log_full_build_1_worker"], rss = hour_build(hour, tmp / "out-hour")
            result["long_log_full_build_1_worker"]["max_rss_mb"] = rss  # type: ignore[index]
        result["python_baseline_rss_mb"] = baseline_rss()
    print(json.dumps(result, indent=2))
    if a.json:
        Path(a.json).write_text(json.dumps(result, indent=2) + "\n")


if __name__ == "__main__":
    main()
