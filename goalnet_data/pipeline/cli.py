"""``goalnet-data build | inspect | validate | render``."""

from __future__ import annotations

import argparse
import importlib
import json
import logging
import sys
from typing import Any

from goalnet_data.errors import GoalnetError

log = logging.getLogger(__name__)

SOURCES: dict[str, str] = {
    "nuscenes": "goalnet_data.sources.nuscenes.build_source",
    "mcap": "goalnet_data.sources.mcap.build_source",
}
"""Source name -> module with ``source_from_args(args) -> SceneSource``."""


def register(sub: Any) -> None:
    """Add the subcommands."""
    p = sub.add_parser("build", help="build a sharded dataset from a source")
    p.add_argument("--source", required=True, choices=sorted(SOURCES), help="input format")
    p.add_argument("--dataroot", help="nuScenes dataroot (default: the embedded sample dataset)")
    p.add_argument("--version", default=None, help="nuScenes version, e.g. v1.0-mini (default: v1.0-mini)")
    p.add_argument("--split", default=None, help="split to build (nuScenes: mini_train, val, train_val, ...)")
    p.add_argument("--input", nargs="+", default=None, metavar="FILE_OR_DIR", help="MCAP files or directories")
    p.add_argument("--map-root", default=None, help="nuScenes maps directory for nuscenes2mcap logs (MCAP)")
    p.add_argument("--objects-topic", default=None, help="tracked-object topic (MCAP; default /markers/annotations)")
    p.add_argument("--out", required=True, help="output dataset directory")
    p.add_argument("--workers", type=int, default=None, help="worker processes (default: all cores)")
    p.add_argument("--pipeline", default=None, help="pipeline name in pipelines/ or a TOML file")
    p.add_argument("--overwrite", action="store_true", help="replace a dataset built with another config")
    p.add_argument("--strict", action="store_true", help="a broken scene stops the build")
    p.add_argument("--no-progress", action="store_true", help="no progress bar")
    p.set_defaults(func=_build)

    p = sub.add_parser("inspect", help="summarize a dataset: manifest, statistics, a few rows")
    p.add_argument("dataset", help="dataset directory or URI")
    p.add_argument("--rows", type=int, default=5, help="rows to show")
    p.add_argument("--json", action="store_true", help="machine-readable output")
    p.set_defaults(func=_inspect)

    p = sub.add_parser("validate", help="recompute hashes, check schema and row counts")
    p.add_argument("dataset", help="dataset directory or URI")
    p.set_defaults(func=_validate)

    p = sub.add_parser("render", help="draw one sample like the paper's figures")
    p.add_argument("dataset", help="dataset directory or URI")
    p.add_argument("--sample", required=True, help="sample id (nuScenes sample token)")
    p.add_argument("--actor", default=None, help="only this actor id")
    p.add_argument("--out", required=True, help="PNG file")
    p.set_defaults(func=_render)


def _fail(message: str) -> int:
    print(f"goalnet-data: error: {message}", file=sys.stderr)
    return 1


def _build(args: argparse.Namespace) -> int:
    from goalnet_data.pipeline.build import build_dataset, default_workers
    from goalnet_data.pipeline.config import load_pipeline

    try:
        module = importlib.import_module(SOURCES[args.source])
    except ModuleNotFoundError as exc:
        if exc.name and SOURCES[args.source].startswith(exc.name):
            return _fail(f"--source {args.source} is not available in this version of goalnet")
        raise
    try:
        source = module.source_from_args(args)
        pipeline = load_pipeline(args.pipeline)
        workers = args.workers if args.workers is not None else default_workers()
        if workers < 1:
            return _fail(f"--workers must be >= 1, got {workers}")
        result = build_dataset(
            source,
            args.out,
            pipeline,
            workers=workers,
            overwrite=args.overwrite,
            strict=args.strict,
            progress=not args.no_progress and sys.stderr.isatty(),
        )
    except (GoalnetError, ValueError) as exc:
        return _fail(str(exc))
    st = result.statistics
    if result.up_to_date:
        print(f"{result.out_dir}: up to date ({result.rows} rows in {result.shards} shards), nothing to do")
        return 0
    print(f"built {result.out_dir}")
    print(f"  source      {json.dumps(source.describe(), sort_keys=True)[:200]}")
    print(f"  pipeline    {pipeline.name} {pipeline.config_hash()[:19]}")
    print(
        f"  rows        {result.rows} in {result.shards} shard(s), {result.seconds:.1f} s "
        f"({result.rows / max(result.seconds, 1e-9):,.0f} samples/s)"
    )
    print(
        f"  goals/actor {st.get('goals_per_actor_mean', 0):.2f} +- {st.get('goals_per_actor_std', 0):.2f}, "
        f"zero goals {100 * st.get('zero_goal_share', 0):.1f}%, "
        f"following a goal {100 * st.get('followed_goal_share', 0):.1f}%"
    )
    print(f"  eligible    train {st.get('train_eligible_samples', 0)}, eval {st.get('eval_eligible_samples', 0)}")
    if any(st.get("agents_dropped", {}).values()):
        print(f"  dropped     non-physical agents by reason: {st['agents_dropped']}")
    if result.resumed_shards:
        print(f"  resumed     {result.resumed_shards} shard(s) kept from an unfinished build")
    if result.skipped:
        print(f"  skipped     {len(result.skipped)} input(s):")
        for s in result.skipped[:10]:
            print(f"    {s['input']}: {s['reason']}")
    return 0


_SHOW = ("scene_id", "sample_id", "actor_id", "category_name", "speed_mps", "num_goals", "has_full_future")


def _inspect(args: argparse.Namespace) -> int:
    from goalnet_data.shards.dataset import open_dataset

    try:
        ds = open_dataset(args.dataset)
        rows: list[dict[str, Any]] = []
        if ds.shards and args.rows > 0:
            table = ds.open_shard(0).get_batch(0).to_pydict()
            n = min(args.rows, len(table["scene_id"]))
            rows = [{k: table[k][i] for k in (*_SHOW, "goal_followed", "target_probs")} for i in range(n)]
    except GoalnetError as exc:
        return _fail(str(exc))
    m = ds.manifest.raw
    summary = {
        "dataset": args.dataset,
        "schema": m["schema"],
        "build_fingerprint": m.get("build_fingerprint"),
        "pipeline": {"name": m["pipeline"]["name"], "hash": m["pipeline"]["hash"]},
        "source": m.get("source"),
        "code_version": m.get("code_version"),
        "created_at": m.get("created_at"),
        "rows": ds.manifest.rows,
        "shards": len(ds.shards),
        "bytes": sum(s.bytes for s in ds.shards),
        "statistics": {k: v for k, v in m.get("statistics", {}).items() if k != "counters"},
        "skipped": m.get("skipped", []),
        "rows_preview": rows,
    }
    if args.json:
        print(json.dumps(summary, indent=2, sort_keys=True, default=str))
        return 0
    print(f"{args.dataset}")
    print(f"  schema      {m['schema']['name']} {m['schema']['version']}")
    print(f"  pipeline    {summary['pipeline']['name']} {summary['pipeline']['hash'][:19]}")
    print(f"  source      {json.dumps(m.get('source'), sort_keys=True)[:200]}")
    print(f"  rows        {summary['rows']} in {summary['shards']} shard(s), {summary['bytes'] / 1e6:.1f} MB")
    for k, v in summary["statistics"].items():
        print(f"  {k:28s} {v}")
    if summary["skipped"]:
        print(f"  skipped inputs: {len(summary['skipped'])}")
    if rows:
        print("  first rows:")
        for r in rows:
            print("    " + "  ".join(f"{k}={str(r[k])[:16]}" for k in _SHOW))
    return 0


def _validate(args: argparse.Namespace) -> int:
    from goalnet_data.shards.validate import validate_dataset

    ds, problems = validate_dataset(args.dataset)
    if problems:
        for p in problems:
            print(f"FAIL {p}")
        print(f"{args.dataset}: {len(problems)} problem(s)")
        return 1
    assert ds is not None
    print(f"{args.dataset}: OK, {len(ds.shards)} shard(s), {ds.manifest.rows} rows, all hashes and schemas match")
    return 0


def _render(args: argparse.Namespace) -> int:
    import pyarrow.compute as pc

    from goalnet_data.render import render_rows
    from goalnet_data.shards.dataset import open_dataset

    try:
        ds = open_dataset(args.dataset)
        rows: list[dict[str, Any]] = []
        for i in range(len(ds.shards)):
            t = ds.read_shard(i)
            mask = pc.equal(t.column("sample_id"), args.sample)
            if args.actor:
                mask = pc.and_(mask, pc.equal(t.column("actor_id"), args.actor))
            rows.extend(t.filter(mask).to_pylist())
        if not rows:
            return _fail(
                f"{args.dataset}: no row with sample_id {args.sample!r}"
                + (f" and actor {args.actor!r}" if args.actor else "")
            )
        render_rows(rows, args.out)
    except GoalnetError as exc:
        return _fail(str(exc))
    print(f"wrote {args.out} ({len(rows)} actor(s) of sample {args.sample})")
    return 0
