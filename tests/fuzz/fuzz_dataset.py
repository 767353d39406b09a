"""Seeded mutation fuzzer for datasets (manifest + shards): ``python tests/fuzz/fuzz_dataset.py --cases 5000``.

Builds a small clean dataset, then per case copies it, applies one seeded mutation (manifest JSON edits and
byte damage, shard bit flips, truncation, appended or zeroed bytes, shard swaps, and shard damage with the
manifest's size and sha256 updated to match so the deeper checks and the Arrow reader are exercised) and reads
it back the way every reader does (``open_dataset(...).verify_all()`` then every row) and through ``validate``.

Allowed outcomes:
- ``identical``: no error, and the rows, row counts, eligible counts and scenes equal the clean dataset's;
- ``typed_error``: a :class:`goalnet_data.errors.GoalnetError` with a one-line message (and ``validate``
  reports a problem too).

Anything else is a failure: ``different`` (other data, no error), ``untyped`` (another exception),
``multiline``, ``validate_missed``, ``hang`` (a case over ``--case-timeout`` seconds) or ``memory`` (a
MemoryError under the ``--memory-mb`` address-space cap set with ``resource.setrlimit``). With ``--no-verify``
(the opt-out) ``different_unverified`` (other data, no error) is allowed too; a traceback, hang or memory
blow-up is still a failure. Prints one JSON line of counts per outcome
(and the first failures) and exits 1 when any case failed.
"""

from __future__ import annotations

import argparse
import json
import random
import resource
import shutil
import signal
import sys
import tempfile
import time
import traceback
from collections import Counter
from collections.abc import Callable
from pathlib import Path
from typing import Any

ROOT = Path(__file__).resolve().parents[2]
sys.path.insert(0, str(ROOT))

from goalnet_data.errors import GoalnetError  # noqa: E402
from goalnet_data.pipeline.build import build_dataset  # noqa: E402
from goalnet_data.pipeline.config import BuildOptions, PipelineConfig  # noqa: E402
from goalnet_data.shards.dataset import open_dataset  # noqa: E402
from goalnet_data.shards.io import sha256_file  # noqa: E402
from goalnet_data.shards.manifest import parse_manifest  # noqa: E402
from goalnet_data.shards.validate import validate_dataset  # noqa: E402
from goalnet_data.testing import ToySource  # noqa: E402

ALLOWED = ("identical", "typed_error")


class CaseTimeout(Exception):
    """A case ran past its time limit."""


def _values(rng: random.Random) -> Any:
    return rng.choice(
        [
            None,
            True,
            0,
            -1,
            1,
            2**31,
            2**63,
            2**70,
            1.5,
            1e308,
            "",
            "x",
            "../" * 3 + "etc/passwd",
            "/etc/passwd",
            "shards/shard-00000.arrow",
            "sha256:" + "0" * 64,
            [],
            [1],
            ["toy-0"],
            {},
            {"a": 1},
        ]
    )


def _paths(obj: Any, prefix: tuple[Any, ...] = ()) -> list[tuple[Any, ...]]:
    out = [prefix]
    if isinstance(obj, dict):
        for k, v in obj.items():
            out += _paths(v, (*prefix, k))
    elif isinstance(obj, list):
        for i, v in enumerate(obj[:4]):
            out += _paths(v, (*prefix, i))
    return out


def _get(obj: Any, path: tuple[Any, ...]) -> Any:
    for p in path:
        obj = obj[p]
    return obj


def mutate_manifest_json(m: dict[str, Any], rng: random.Random) -> str:
    paths = [p for p in _paths(m) if p]
    path = rng.choice(paths)
    parent, key = _get(m, path[:-1]), path[-1]
    op = rng.choice(["replace", "delete", "duplicate", "nudge", "swap"])
    if op == "delete":
        del parent[key]
    elif op == "duplicate" and isinstance(parent[key], list) and parent[key]:
        parent[key].append(parent[key][0])
    elif op == "nudge" and isinstance(parent[key], int) and not isinstance(parent[key], bool):
        parent[key] += rng.choice([-1, 1, 7, -(2**40)])
    elif op == "swap" and isinstance(parent, list) and len(parent) > 1:
        j = (key + 1) % len(parent)
        parent[key], parent[j] = parent[j], parent[key]
    else:
        parent[key] = _values(rng)
    return f"manifest {op} {'/'.join(map(str, path))}"


def mutate(ds: Path, rng: random.Random) -> str:
    """Apply one mutation to the dataset copy in ``ds``; returns its description."""
    mpath = ds / "manifest.json"
    m = json.loads(mpath.read_text())
    shards = [ds / s["path"] for s in m["shards"]]
    kind = rng.choice(
        ["json", "json", "manifest_bytes", "shard", "shard", "shard_rehashed", "shard_reidentified", "swap"]
    )
    if kind == "json":
        what = mutate_manifest_json(m, rng)
        mpath.write_text(json.dumps(m))
        return what
    if kind == "manifest_bytes":
        data = bytearray(mpath.read_bytes())
        if rng.random() < 0.5:
            cut = rng.randrange(len(data))
            mpath.write_bytes(bytes(data[:cut]))
            return f"manifest truncated at {cut}"
        i = rng.randrange(len(data))
        data[i] ^= 1 << rng.randrange(8)
        mpath.write_bytes(bytes(data))
        return f"manifest byte {i} flipped"
    if kind == "swap" and len(shards) > 1:
        a, b = rng.sample(range(len(shards)), 2)
        tmp = shards[a].read_bytes()
        shards[a].write_bytes(shards[b].read_bytes())
        shards[b].write_bytes(tmp)
        return f"shards {a} and {b} swapped"
    idx = rng.randrange(len(shards))
    shard = shards[idx]
    data = bytearray(shard.read_bytes())
    op = rng.choice(["flip", "flip", "flip_footer", "truncate", "append", "zero"])
    if op == "flip":
        i = rng.randrange(len(data))
        data[i] ^= 1 << rng.randrange(8)
    elif op == "flip_footer":
        i = len(data) - 1 - rng.randrange(min(len(data), 600))
        data[i] ^= 1 << rng.randrange(8)
    elif op == "truncate":
        i = rng.randrange(len(data))
        data = data[:i]
    elif op == "append":
        data += bytes(rng.randrange(256) for _ in range(rng.randrange(1, 64)))
    else:
        i = rng.randrange(len(data))
        data[i : i + rng.randrange(1, 256)] = bytes(min(255, len(data) - i))
    shard.write_bytes(bytes(data))
    what = f"shard {idx} {op}"
    if kind in ("shard_rehashed", "shard_reidentified"):
        m["shards"][idx]["bytes"] = shard.stat().st_size
        m["shards"][idx]["sha256"] = sha256_file(shard)
        what += " (manifest size and sha256 updated"
        if kind == "shard_reidentified":  # a consistent forgery: only a pinned id (--expect-id) tells it apart
            m["dataset_id"] = parse_manifest(json.dumps(m), "m").compute_id()
            what += ", dataset id recomputed"
        mpath.write_text(json.dumps(m))
        what += ")"
    return what


def read_back(ds: Path, pinned_id: str | None) -> tuple[Any, ...]:
    """Read as a consumer that pins the dataset id would: verify, read every row, then compare the id."""
    d = open_dataset(str(ds))
    d.verify_all()
    m = d.manifest
    out = (d.read_all(), m.rows, m.train_eligible_rows, m.eval_eligible_rows, m.scene_ids)
    if pinned_id is not None and m.dataset_id != pinned_id:
        raise GoalnetError(f"{ds}: field dataset_id: {m.dataset_id}, expected {pinned_id}")
    return out


def read_unverified(ds: Path) -> tuple[Any, ...]:
    """Read with ``verify=False`` (the opt-out): every row, no checks but the path rules."""
    d = open_dataset(str(ds), verify=False)
    m = d.manifest
    return d.read_all(), m.rows, m.train_eligible_rows, m.eval_eligible_rows, m.scene_ids


def run_case(
    clean: Path, reference: tuple[Any, ...], pinned_id: str, work: Path, seed: int, index: int, verify: bool = True
) -> tuple[str, str]:
    rng = random.Random(f"{seed}:{index}")
    ds = work / f"case-{index}"
    shutil.copytree(clean, ds)
    what = mutate(ds, rng)
    try:
        try:
            got = read_back(ds, pinned_id) if verify else read_unverified(ds)
        except GoalnetError as exc:
            if "\n" in str(exc):
                return "multiline", f"{what}: {exc!r}"
            if verify and not validate_dataset(str(ds), expect_id=pinned_id)[1]:
                return "validate_missed", f"{what}: {exc}"
            return "typed_error", type(exc).__name__
        except CaseTimeout:
            return "hang", what
        except MemoryError:
            return "memory", what
        except Exception as exc:  # any other exception is exactly what the fuzzer hunts
            return "untyped", f"{what}: {type(exc).__name__}: {exc} | {traceback.format_exc(limit=3)[-600:]}"
        same = got[0].equals(reference[0]) and got[1:] == reference[1:]
        if same:
            return "identical", what
        return ("different", what) if verify else ("different_unverified", what)
    finally:
        shutil.rmtree(ds, ignore_errors=True)


def _on_alarm(signum: int, frame: Any) -> None:
    raise CaseTimeout()


def main(argv: list[str] | None = None) -> int:
    p = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    p.add_argument("--cases", type=int, default=300)
    p.add_argument("--seed", type=int, default=0)
    p.add_argument("--case-timeout", type=float, default=20.0, help="seconds per case")
    p.add_argument("--memory-mb", type=int, default=4096, help="address-space cap (resource.setrlimit)")
    p.add_argument(
        "--no-verify",
        action="store_true",
        help="read with verify=False: other data without an error is then allowed (different_unverified)",
    )
    args = p.parse_args(argv)
    with tempfile.TemporaryDirectory(prefix="goalnet-fuzz-") as tmp:
        work = Path(tmp)
        clean = work / "clean"
        build_dataset(ToySource(2), clean, PipelineConfig(build=BuildOptions(shard_max_rows=120, record_batch_rows=32)))
        reference = read_back(clean, None)
        pinned_id = open_dataset(str(clean)).manifest.dataset_id
        cap = args.memory_mb << 20
        resource.setrlimit(resource.RLIMIT_AS, (cap, cap))
        signal.signal(signal.SIGALRM, _on_alarm)
        counts: Counter[str] = Counter()
        failures: list[str] = []
        errors: Counter[str] = Counter()
        slowest = 0.0
        t0 = time.perf_counter()
        for i in range(args.cases):
            start = time.perf_counter()
            signal.setitimer(signal.ITIMER_REAL, args.case_timeout)
            try:
                outcome, what = run_case(clean, reference, pinned_id, work, args.seed, i, not args.no_verify)
            except CaseTimeout:
                outcome, what = "hang", f"case {i}"
            finally:
                signal.setitimer(signal.ITIMER_REAL, 0)
            slowest = max(slowest, time.perf_counter() - start)
            counts[outcome] += 1
            if outcome == "typed_error":
                errors[what] += 1
            if outcome not in ALLOWED and not (args.no_verify and outcome == "different_unverified"):
                failures.append(f"case {i}: {outcome}: {what}")
        report = {
            "cases": args.cases,
            "verify": not args.no_verify,
            "seed": args.seed,
            "outcomes": dict(sorted(counts.items())),
            "typed_errors": dict(sorted(errors.items())),
            "seconds": round(time.perf_counter() - t0, 1),
            "slowest_case_s": round(slowest, 2),
            "failures": failures[:20],
        }
        print(json.dumps(report, sort_keys=True))
        return 1 if failures else 0


if __name__ == "__main__":
    _: Callable[..., int] = main
    sys.exit(main())
