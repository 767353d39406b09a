"""``goalnet-data build | inspect | validate | render``."""

from __future__ import annotations

import argparse
import json
import logging
import sys
from typing import Any

from goalnet_data.cli import check_out_dir, check_out_file
from goalnet_data.errors import GoalnetError
from goalnet_data.sources import registry

log = logging.getLogger(__name__)


def register(sub: Any) -> None:
    """Add the subcommands."""
    p = sub.add_parser("build", help="build a sharded dataset from a source")
    registry.add_source_arguments(p)  # --source and each source's options, from the source registry
    p.add_argument("--out", required=True, help="output dataset directory")
    p.add_argument("--workers", type=int, default=None, help="worker processes (default: all cores)")
    p.add_argument(
        "--pipeline", default=None, help="pipeline name in pipelines/ or a TOML file (default: goalnet-paper)"
    )
    p.add_argument("--overwrite", action="store_true", help="replace a dataset built with another config")
    p.add_argument("--strict", action="store_true", help="a broken scene stops the build")
    p.add_argument("--quiet", action="store_true", help="no progress")
    p.add_argument("--no-progress", dest="quiet", action="store_true", help=argparse.SUPPRESS)  # old name of --quiet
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
    p.add_argument("--out", required=True, help="image file: .png or .jpg (format by extension)")
    p.set_defaults(func=_render)


def _fail(message: str) -> int:
    print(f"goalnet-data: error: {message}", file=sys.stderr)
    return 1


def _build(args: argparse.Namespace) -> int:
    from goalnet_data.pipeline.build import build_dataset, default_workers
    from goalnet_data.pipeline.config import load_pipeline

    try:
        check_out_dir(args.out)
        plugin = registry.load_plugin(args.source)
        source = plugin.create(registry.options_from_namespace(plugin, args))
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
            progress=not args.quiet,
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
    if result.resumed_shards:
        print(f"  resumed     {result.resumed_shards} shard(s) kept from an unfinished build")
    if result.skipped:
        print(f"  skipped     {len(result.skipped)} input(s):")
        for s in result.skipped[:10]:
            print(f"    {s['input']}: {s['reason']}")
    _print_warnings(str(result.out_dir))
    return 0


def _print_warnings(dataset: str) -> None:
    """The diagnostics' warnings (goalnet_data.diagnostics), one paragraph each."""
    from goalnet_data.diagnostics import dataset_findings
    from goalnet_data.shards.dataset import open_dataset

    try:
        findings = dataset_findings(open_dataset(dataset))
    except GoalnetError as exc:
        print(f"  warning     diagnostics could not read {dataset}: {exc}")
        return
    for f in findings:
        print(f"  warning     {f.text()}")


_SHOW = ("scene_id", "sample_id", "actor_id", "category_name", "speed_mps", "num_goals", "has_full_future")


def _inspect(args: argparse.Namespace) -> int:
    from goalnet_data.diagnostics import dataset_findings
    from goalnet_data.shards.dataset import open_dataset

    try:
        ds = open_dataset(args.dataset)
        findings = dataset_findings(ds)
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
        "warnings": [f.to_dict() for f in findings],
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
            print("    " + "  ".join(f"{k}={r[k]}" for k in _SHOW))
    for f in findings:
        print(f"  warning: {f.text()}")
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
    import pyarrow as pa
    import pyarrow.compute as pc

    from goalnet_data.render import IMAGE_SUFFIXES, map_contexts, render_rows
    from goalnet_data.shards.dataset import open_dataset

    try:
        check_out_file(args.out, suffixes=IMAGE_SUFFIXES)
        ds = open_dataset(args.dataset)
        parts: list[pa.Table] = []
        for i in range(len(ds.shards)):  # a unique prefix of an id is accepted too
            t = ds.read_shard(i)
            mask = pc.starts_with(t.column("sample_id"), pattern=args.sample)
            if args.actor:
                mask = pc.and_(mask, pc.starts_with(t.column("actor_id"), pattern=args.actor))
            parts.append(t.filter(mask))
        picked = pa.concat_tables(parts) if parts else None
        if picked is None or picked.num_rows == 0:
            return _fail(
                f"{args.dataset}: no row with sample_id {args.sample!r}"
                + (f" and actor {args.actor!r}" if args.actor else "")
            )
        sample = _unique_id(picked.column("sample_id").to_pylist(), args.sample, "--sample")
        picked = picked.filter(pc.equal(picked.column("sample_id"), sample))
        if args.actor:
            actor = _unique_id(picked.column("actor_id").to_pylist(), args.actor, "--actor")
            picked = picked.filter(pc.equal(picked.column("actor_id"), actor))
        rows = picked.to_pylist()
        render_rows(rows, args.out, contexts=map_contexts(picked))
    except (GoalnetError, ValueError) as exc:
        return _fail(str(exc))
    print(f"wrote {args.out} ({len(rows)} actor(s) of sample {sample})")
    return 0


def _unique_id(found: list[str], given: str, option: str) -> str:
    """``given`` itself when it is one of ``found``, else the one id it is a prefix of; ambiguity is an error."""
    ids = sorted(set(found))
    if given in ids:
        return given
    if len(ids) > 1:
        raise ValueError(f"{option} {given!r} is ambiguous: {len(ids)} ids start with it ({', '.join(ids[:3])}, ...)")
    return ids[0]
