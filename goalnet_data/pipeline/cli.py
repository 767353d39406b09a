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
    p.add_argument("--out", required=True, help="output dataset directory or pyarrow filesystem URI (s3://bucket/prefix)")
    p.add_argument("--stage", default=None, help="local staging directory for a URI --out (default: system temp)")
    p.add_argument("--workers", type=int, default=None, help="worker processes (default: all cores)")
    p.add_argument(
        "--engine",
        default="local",
        choices=["local", "ray"],
        help="local: a process pool (default); ray: one Ray task per scene (pip install 'goalnet[ray]')",
    )
    p.add_argument(
        "--ray-address",
        default=None,
        metavar="ADDR",
        help="Ray cluster to join (auto, host:6379, ray://host:10001; default: a private local Ray, --workers CPUs)",
    )
    p.add_argument(
        "--pipeline", default=None, help="pipeline name in pipelines/ or a TOML file (default: goalnet-paper)"
    )
    p.add_argument("--overwrite", action="store_true", help="replace a dataset built with another config")
    p.add_argument("--strict", action="store_true", help="a broken scene stops the build")
    p.add_argument("--allow-empty", action="store_true", help="write a dataset even when no row was built")
    p.add_argument("--quiet", action="store_true", help="no progress")
    p.add_argument("--no-progress", dest="quiet", action="store_true", help=argparse.SUPPRESS)  # old name of --quiet
    p.set_defaults(func=_build)

    p = sub.add_parser("inspect", help="summarize a dataset: manifest, statistics, a few rows")
    p.add_argument("dataset", help="dataset directory or URI")
    p.add_argument("--rows", type=int, default=5, help="rows to show")
    p.add_argument("--json", action="store_true", help="machine-readable output")
    _no_verify(p)
    p.set_defaults(func=_inspect)

    p = sub.add_parser("validate", help="check every manifest field against the shards (hashes, rows, scenes, ...)")
    p.add_argument("dataset", help="dataset directory or URI")
    p.add_argument("--expect-id", default=None, metavar="ID", help="fail unless the dataset id is ID")
    p.set_defaults(func=_validate)

    p = sub.add_parser("render", help="draw one sample like the paper's figures")
    p.add_argument("dataset", help="dataset directory or URI")
    p.add_argument("--sample", required=True, help="sample id (nuScenes sample token)")
    p.add_argument("--actor", default=None, help="only this actor id")
    p.add_argument("--out", required=True, help="image file: .png or .jpg (format by extension)")
    _no_verify(p)
    p.set_defaults(func=_render)


def _no_verify(p: argparse.ArgumentParser) -> None:
    p.add_argument(
        "--no-verify",
        action="store_true",
        help="skip checking the shards' sizes, hashes, rows and scenes against the manifest (not recommended)",
    )


def _fail(message: str) -> int:
    print(f"goalnet-data: error: {' '.join(message.split())}", file=sys.stderr)
    return 1


def _build(args: argparse.Namespace) -> int:
    from goalnet_data.pipeline.build import build_dataset, default_workers
    from goalnet_data.pipeline.config import load_pipeline
    from goalnet_data.pipeline.engine import make_engine

    try:
        check_out_dir(args.out)
        plugin = registry.load_plugin(args.source)
        source = plugin.create(registry.options_from_namespace(plugin, args))
        pipeline = load_pipeline(args.pipeline)
        workers = args.workers if args.workers is not None else default_workers()
        if workers < 1:
            return _fail(f"--workers must be >= 1, got {workers}")
        engine = make_engine(args.engine, workers, args.ray_address)
        result = build_dataset(
            source,
            args.out,
            pipeline,
            workers=workers,
            overwrite=args.overwrite,
            strict=args.strict,
            progress=not args.quiet,
            allow_empty=args.allow_empty,
            stage_dir=args.stage,
            engine=engine,
        )
    except (GoalnetError, ValueError) as exc:
        return _fail(str(exc))
    except OSError as exc:
        return _fail(f"{exc.filename or args.out}: {exc.strerror or exc}")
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
        ds = open_dataset(args.dataset, verify=not args.no_verify)
        ds.verify_all()
        findings = dataset_findings(ds)
        rows: list[dict[str, Any]] = []
        if ds.shards and args.rows > 0:
            reader = ds.open_shard(0)
            table = ds.get_batch(reader, 0, 0).to_pydict() if reader.num_record_batches else {"scene_id": []}
            n = min(args.rows, len(table["scene_id"]))
            rows = [{k: table[k][i] for k in (*_SHOW, "goal_followed", "target_probs")} for i in range(n)]
    except GoalnetError as exc:
        return _fail(str(exc))
    except OSError as exc:
        return _fail(f"{exc.filename or args.dataset}: {exc.strerror or exc}")
    m = ds.manifest
    summary = {
        "dataset": args.dataset,
        "dataset_id": m.dataset_id,
        "verified": ds.verify,
        "schema": {"name": m.schema.name, "version": m.schema.version, "fingerprint": m.schema.fingerprint},
        "build_fingerprint": m.build_fingerprint,
        "pipeline": {"name": m.pipeline.name, "hash": m.pipeline.hash},
        "source": dict(m.source),
        "code_version": m.code_version,
        "created_at": m.created_at,
        "rows": m.rows,
        "shards": len(m.shards),
        "bytes": m.total_bytes,
        "statistics": {k: v for k, v in m.statistics.items() if k != "counters"},
        "skipped": [s.to_dict() for s in m.skipped],
        "rows_preview": rows,
        "warnings": [f.to_dict() for f in findings],
    }
    if args.json:
        print(json.dumps(summary, indent=2, sort_keys=True, default=str))
        return 0
    print(f"{args.dataset}")
    print(f"  dataset id  {m.dataset_id}" + ("" if ds.verify else " (not verified: --no-verify)"))
    print(f"  schema      {m.schema.name} {m.schema.version}")
    print(f"  pipeline    {m.pipeline.name} {m.pipeline.hash[:19]}")
    print(f"  source      {json.dumps(summary['source'], sort_keys=True)[:200]}")
    print(f"  rows        {m.rows} in {len(m.shards)} shard(s), {m.total_bytes / 1e6:.1f} MB")
    for k, v in summary["statistics"].items():
        print(f"  {k:28s} {v}")
    if m.skipped:
        print(f"  skipped inputs: {len(m.skipped)}")
    if rows:
        print("  first rows:")
        for r in rows:
            print("    " + "  ".join(f"{k}={r[k]}" for k in _SHOW))
    for f in findings:
        print(f"  warning: {f.text()}")
    return 0


def _validate(args: argparse.Namespace) -> int:
    from goalnet_data.shards.validate import validate_dataset

    ds, problems = validate_dataset(args.dataset, expect_id=args.expect_id)
    if problems or ds is None:
        for p in problems:
            print(f"FAIL {' '.join(p.split())}")
        print(f"{args.dataset}: {len(problems)} problem(s)")
        return 1
    print(
        f"{args.dataset}: OK, dataset {ds.manifest.dataset_id}, {len(ds.shards)} shard(s), {ds.manifest.rows} rows; "
        "every manifest field matches the shards"
    )
    return 0


def _render(args: argparse.Namespace) -> int:
    import pyarrow as pa
    import pyarrow.compute as pc

    from goalnet_data.render import IMAGE_SUFFIXES, map_contexts, render_rows
    from goalnet_data.shards.dataset import open_dataset

    try:
        check_out_file(args.out, suffixes=IMAGE_SUFFIXES)
        ds = open_dataset(args.dataset, verify=not args.no_verify)
        ds.verify_all()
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
    except OSError as exc:
        return _fail(f"{exc.filename or args.out}: {exc.strerror or exc}")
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
