"""Seeded mutation fuzzing of the nuScenes and MCAP sources, in a long-lived worker under a memory cap.

Each case mutates one input that sits beside a good one (nuScenes: one table or the map expansion of a two-scene
dataroot; MCAP: a victim log next to a good log), runs the source and the per-scene build step exactly as
``build_dataset`` does (``goalnet_data.pipeline.build.process_scene``, or ``_process`` before the build engines:
load, features, row check, typed errors skipped and recorded), and compares every scene with the clean run. Outcomes:

- allowed: ``identical`` (every scene equals the clean run), ``skipped`` (a scene skipped with a one-line reason,
  the others equal), ``changed`` (the mutated input built other rows, all of which passed the row check: e.g. a
  flipped digit in a position), ``error`` (the source refused the input with a one-line typed error);
- failures: ``traceback`` (an untyped exception), ``multiline`` (a message over several lines), ``neighbour_lost``
  (the good MCAP log, or the nuScenes scene on the other map when a map is mutated, did not build as before),
  ``memory`` (MemoryError under the cap, or the worker died), ``hang`` (no answer within the per-case timeout).

The worker runs under ``resource.setrlimit(RLIMIT_AS)`` (its size after start-up plus :data:`MEMORY_CAP`) and is
restarted after a hang or a death. A longer run than CI's, with counts per outcome::

    python tests/fuzz/source_harness.py --fuzzer nuscenes --cases 5000 --seed 1
    python tests/fuzz/source_harness.py --fuzzer mcap --cases 5000 --seed 1
"""

from __future__ import annotations

import argparse
import copy
import functools
import hashlib
import json
import os
import random
import select
import subprocess
import sys
import time
import traceback
from collections import Counter
from collections.abc import Callable
from pathlib import Path
from typing import Any

HERE = Path(__file__).resolve().parent
REPO = HERE.parents[1]
ALLOWED = ("identical", "skipped", "changed", "error")
FAILURES = ("traceback", "multiline", "neighbour_lost", "memory", "hang")
MEMORY_CAP = 1536 * 2**20
"""Address space a case may add to the worker's start-up size (the clean cases need a few MiB)."""


# --- parent side ------------------------------------------------------------------------------------------


class Worker:
    """The worker subprocess: one JSON line per case in, one out; restarted after a hang or a death."""

    def __init__(self, fuzzer: str) -> None:
        self.fuzzer = fuzzer
        self.proc: subprocess.Popen[bytes] | None = None
        self.buf = b""

    def start(self) -> None:
        env = dict(os.environ)
        sources = REPO / "tests" / "sources"
        paths = [str(REPO), str(HERE), str(sources / "mcap"), str(sources / "nuscenes")]
        env["PYTHONPATH"] = os.pathsep.join([*paths, env.get("PYTHONPATH", "")])
        self.proc = subprocess.Popen(
            [sys.executable, str(Path(__file__)), "--worker", self.fuzzer],
            stdin=subprocess.PIPE,
            stdout=subprocess.PIPE,
            stderr=subprocess.DEVNULL,
            cwd=REPO,
            env=env,
        )
        self.buf = b""
        ready = self._line(120.0)
        if ready is None or json.loads(ready).get("ready") is not True:
            raise RuntimeError(f"fuzz worker for {self.fuzzer} did not start: {ready!r}")

    def stop(self) -> None:
        if self.proc is not None:
            self.proc.kill()
            self.proc.wait()
            self.proc = None

    def _line(self, timeout: float) -> str | None:
        assert self.proc is not None and self.proc.stdout is not None
        deadline = time.monotonic() + timeout
        fd = self.proc.stdout.fileno()
        while b"\n" not in self.buf:
            left = deadline - time.monotonic()
            if left <= 0 or not select.select([fd], [], [], left)[0]:
                return None
            chunk = os.read(fd, 65536)
            if not chunk:
                return None
            self.buf += chunk
        line, self.buf = self.buf.split(b"\n", 1)
        return line.decode()

    def run(self, seed: int, case: int, timeout: float) -> dict[str, Any]:
        if self.proc is None:
            self.start()
        assert self.proc is not None and self.proc.stdin is not None
        try:
            self.proc.stdin.write((json.dumps({"seed": seed, "case": case}) + "\n").encode())
            self.proc.stdin.flush()
        except BrokenPipeError:
            self.stop()
            return {"case": case, "outcome": "memory", "detail": "worker died"}
        line = self._line(timeout)
        if line is None:
            died = self.proc.poll() is not None
            self.stop()
            return {"case": case, "outcome": "memory" if died else "hang", "detail": "worker died" if died else ""}
        out: dict[str, Any] = json.loads(line)
        return out


def run_fuzz(fuzzer: str, cases: int, seed: int = 0, timeout: float = 30.0) -> list[dict[str, Any]]:
    """Run ``cases`` seeded cases of ``fuzzer`` (``nuscenes`` or ``mcap``); one result dict per case."""
    worker = Worker(fuzzer)
    try:
        return [worker.run(seed, i, timeout) for i in range(cases)]
    finally:
        worker.stop()


def summarize(results: list[dict[str, Any]]) -> dict[str, int]:
    """Counts per outcome."""
    return dict(sorted(Counter(r["outcome"] for r in results).items()))


# --- worker side ------------------------------------------------------------------------------------------


def _one_line(exc: BaseException) -> tuple[str, str]:
    msg = f"{type(exc).__name__}: {exc}"
    return ("multiline" if "\n" in msg.strip() else "error"), msg[:300]


def _untyped(exc: BaseException) -> dict[str, Any]:
    frames = [f for f in traceback.extract_tb(exc.__traceback__) if "goalnet_data" in f.filename]
    where = f"{frames[-1].filename.split('goalnet_data')[-1]}:{frames[-1].lineno}" if frames else "?"
    kind = "memory" if isinstance(exc, MemoryError) else "traceback"
    return {"outcome": kind, "detail": f"{type(exc).__name__}: {str(exc)[:200]} at {where}"}


class _Scenes:
    """Runs a source's scenes through the build step and fingerprints the results."""

    def __init__(self) -> None:
        from goalnet_data.pipeline.config import PipelineConfig

        self.pipeline = PipelineConfig()

    def results(self, source: Any) -> dict[str, tuple[str, str]]:
        """key -> ("rows", sha256 of the Arrow stream) or ("skipped", reason)."""
        from goalnet_data.pipeline import build

        source.describe()
        if hasattr(build, "process_scene"):  # the engine-based build: process_scene(source, pipeline, key)
            step = functools.partial(build.process_scene, source, self.pipeline)
        else:  # the pool-based build: a per-process source, then _process(key)
            build._init_worker(source, self.pipeline)
            step = build._process
        out: dict[str, tuple[str, str]] = {}
        for key in source.scene_keys():
            _, data, _, error, _ = step(key)
            out[key] = ("skipped", error) if data is None else ("rows", hashlib.sha256(data).hexdigest())
        return out


def _classify(got: dict[str, tuple[str, str]], ref: dict[str, tuple[str, str]], must_equal: set[str]) -> dict[str, Any]:
    for key, (kind, detail) in got.items():
        if kind == "skipped" and "\n" in detail:
            return {"outcome": "multiline", "detail": f"{key}: {detail[:300]}"}
    for key in must_equal:
        if got.get(key) != ref.get(key):
            return {"outcome": "neighbour_lost", "detail": f"{key}: {got.get(key)} != {ref.get(key)}"}
    if got == ref:
        return {"outcome": "identical", "detail": ""}
    newly = [k for k, (kind, _) in got.items() if kind == "skipped" and ref.get(k, ("",))[0] != "skipped"]
    skipped = [f"{k}: {got[k][1][:200]}" for k in newly]
    if skipped:
        return {"outcome": "skipped", "detail": skipped[0]}
    return {"outcome": "changed", "detail": ""}


class NuScenesCases:
    """Two-scene hand-made dataroot; each case mutates one table or the map expansion."""

    TABLES = ("scene", "sample", "sample_annotation", "instance", "category", "attribute", "log", "map",
              "ego_pose", "sample_data", "calibrated_sensor", "sensor")  # fmt: skip

    def __init__(self, work: Path) -> None:
        import shutil

        from nuscenes_handmade import make_dataroot

        self.shutil = shutil
        self.clean = work / "clean"
        self.hm = make_dataroot(self.clean)
        self._second_map(self.hm)
        self.case_root = work / "case"
        self.scenes = _Scenes()
        self.ref = self.scenes.results(self._source(self.clean))
        assert len(self.ref) == 2 and all(kind == "rows" for kind, _ in self.ref.values()), self.ref

    MAP = "singapore-onenorth"
    NEIGHBOUR_MAP = "singapore-queenstown"

    def _second_map(self, hm: Any) -> None:
        """Put the second scene on its own map (a copy), so that a map mutation has a neighbour to spare."""
        from nuscenes_handmade import tok

        logs = hm.read("log")
        logs.append({**logs[0], "token": tok("log2"), "logfile": "n015-test2", "location": self.NEIGHBOUR_MAP})
        hm.write("log", logs)
        maps = hm.read("map")
        maps[0]["log_tokens"].append(tok("log2"))
        hm.write("map", maps)
        scenes = hm.read("scene")
        scenes[1]["log_token"] = tok("log2")
        self.neighbour = scenes[1]["token"]
        hm.write("scene", scenes)
        expansion = hm.root / "maps" / "expansion"
        (expansion / f"{self.NEIGHBOUR_MAP}.json").write_bytes((expansion / f"{self.MAP}.json").read_bytes())

    def _source(self, root: Path) -> Any:
        from goalnet_data.sources.nuscenes.build_source import NuScenesSource
        from goalnet_data.sources.nuscenes.map_expansion import _cached

        _cached.cache_clear()
        return NuScenesSource(root, "v1.0-mini")

    def run(self, rng: random.Random) -> dict[str, Any]:
        from source_mutations import dumps, mutate_json, mutate_text

        from goalnet_data.errors import GoalnetError

        if self.case_root.exists():
            self.shutil.rmtree(self.case_root)
        self.shutil.copytree(self.clean, self.case_root)
        on_map = rng.random() < 0.4
        if on_map:
            target = self.case_root / "maps" / "expansion" / f"{self.MAP}.json"
        else:
            target = self.case_root / "v1.0-mini" / f"{rng.choice(self.TABLES)}.json"
        if rng.random() < 0.8:
            doc: Any = json.loads(target.read_text())
            labels = []
            for _ in range(rng.randint(1, 3)):
                doc, label = mutate_json(rng, doc)
                labels.append(label)
            target.write_text(dumps(doc))
            what = f"{target.name}: {'; '.join(labels)}"
        else:
            data, what = mutate_text(rng, target.read_bytes())
            target.write_bytes(data)
            what = f"{target.name}: {what}"
        try:
            got = self.scenes.results(self._source(self.case_root))
        except (GoalnetError, ValueError) as exc:
            outcome, detail = _one_line(exc)
            return {"outcome": outcome, "detail": detail, "mutation": what}
        return {**_classify(got, self.ref, {self.neighbour} if on_map else set()), "mutation": what}


class McapCases:
    """A good log beside a victim log; each case mutates the victim's bytes, its lane map or its boxes."""

    VARIANTS: tuple[dict[str, Any], ...] = (
        {}, {"compression": "none"}, {"compression": "lz4"}, {"summary": False},
        {"chunked": False, "summary": False}, {"compression": "none", "summary": False},
    )  # fmt: skip

    def __init__(self, work: Path) -> None:
        from mcap_logs import Log, moving_cars, straight_lanes, write_log

        self.work = work
        self.write_log, self.Log, self.moving_cars, self.lanes = write_log, Log, moving_cars, straight_lanes
        self.good = write_log(work / "good.mcap", Log(snapshots=moving_cars(12), lane_map=straight_lanes()))
        self.victim = work / "case" / "victim.mcap"
        self.victim.parent.mkdir()
        self.scenes = _Scenes()
        self.clean: list[bytes] = []
        self.refs: list[dict[str, tuple[str, str]]] = []
        for i, kw in enumerate(self.VARIANTS):
            path = write_log(work / f"v{i}.mcap", self._victim_log(), **kw)
            self.clean.append(path.read_bytes())
            self.victim.write_bytes(self.clean[-1])
            self.refs.append(self.scenes.results(self._source()))

    def _victim_log(self, snapshots: Any = None, extra: Any = None) -> Any:
        lanes = None if extra else self.lanes()
        snaps = snapshots if snapshots is not None else self.moving_cars(10, speed=8.0)
        return self.Log(snapshots=snaps, lane_map=lanes, extra=extra or [])

    def _source(self) -> Any:
        from goalnet_data.sources.mcap.build_source import McapSource

        return McapSource.from_inputs([self.good, self.victim])

    def run(self, rng: random.Random) -> dict[str, Any]:
        from source_mutations import HOSTILE, dumps, mutate_json, mutate_mcap

        from goalnet_data.errors import GoalnetError
        from goalnet_data.sources.mcap import contract as C

        v = rng.randrange(len(self.VARIANTS))
        r = rng.random()
        if r < 0.7:
            data, what = mutate_mcap(rng, self.clean[v])
            self.victim.write_bytes(data)
        elif r < 0.85:
            doc, what = mutate_json(rng, self.lanes())
            raw = (C.LANE_MAP_TOPIC, C.LANE_MAP_SCHEMA, "jsonschema", "json", dumps(doc).encode())
            self.write_log(self.victim, self._victim_log(extra=[raw]), **self.VARIANTS[v])
            what = f"lane map: {what}"
        else:
            snaps = self.moving_cars(10, speed=8.0)
            _, boxes = rng.choice(snaps)
            box = rng.choice(boxes)
            field = rng.choice(("x", "y", "yaw", "length", "width", "timestamp_ns", "category", "id"))
            value = copy.deepcopy(rng.choice(HOSTILE))
            typed = {"timestamp_ns": int, "category": str, "id": str}.get(field, float)
            try:
                setattr(box, field, typed(value) if not isinstance(value, (list, dict, type(None))) else typed())
                self.write_log(self.victim, self._victim_log(snapshots=snaps), **self.VARIANTS[v])
            except (ValueError, TypeError, OverflowError):  # the protobuf writer refuses it: nothing to read
                self.victim.write_bytes(self.clean[v])
            what = f"box {box.id}.{field} = {str(value)[:40]}"
        what = f"variant {v}: {what}"
        try:
            got = self.scenes.results(self._source())
        except (GoalnetError, ValueError) as exc:
            outcome, detail = _one_line(exc)
            return {"outcome": outcome, "detail": detail, "mutation": what}
        return {**_classify(got, self.refs[v], {"good"}), "mutation": what}


def _worker(fuzzer: str) -> None:
    import logging
    import resource
    import tempfile

    logging.disable(logging.WARNING)
    work = Path(tempfile.mkdtemp(prefix=f"goalnet-fuzz-{fuzzer}-"))
    factory: Callable[[Path], Any] = {"nuscenes": NuScenesCases, "mcap": McapCases}[fuzzer]
    cases = factory(work)
    status = Path("/proc/self/status").read_text().splitlines()
    vm = int(next(ln for ln in status if ln.startswith("VmSize")).split()[1])
    cap = vm * 1024 + MEMORY_CAP
    resource.setrlimit(resource.RLIMIT_AS, (cap, cap))
    print(json.dumps({"ready": True, "cap_bytes": cap}), flush=True)
    for line in sys.stdin:
        req = json.loads(line)
        rng = random.Random(f"{fuzzer}:{req['seed']}:{req['case']}")
        t0 = time.perf_counter()
        try:
            res = cases.run(rng)
        except Exception as exc:  # the fuzzer's point: anything untyped is a finding
            res = _untyped(exc)
        res.update(case=req["case"], seconds=round(time.perf_counter() - t0, 3))
        print(json.dumps(res), flush=True)


def main(argv: list[str] | None = None) -> int:
    p = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    p.add_argument("--fuzzer", choices=("nuscenes", "mcap"), default="nuscenes")
    p.add_argument("--cases", type=int, default=300)
    p.add_argument("--seed", type=int, default=0)
    p.add_argument("--timeout", type=float, default=30.0)
    p.add_argument("--worker", choices=("nuscenes", "mcap"))
    p.add_argument("--show-failures", action="store_true")
    args = p.parse_args(argv)
    if args.worker:
        _worker(args.worker)
        return 0
    t0 = time.perf_counter()
    results = run_fuzz(args.fuzzer, args.cases, args.seed, args.timeout)
    counts = summarize(results)
    print(json.dumps({"fuzzer": args.fuzzer, "cases": args.cases, "seed": args.seed, "outcomes": counts,
                      "seconds": round(time.perf_counter() - t0, 1)}))  # fmt: skip
    for r in results:
        if r["outcome"] in FAILURES and args.show_failures:
            print(json.dumps(r))
    return 1 if any(r["outcome"] in FAILURES for r in results) else 0


if __name__ == "__main__":
    sys.exit(main())
