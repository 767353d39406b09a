"""``goalnet-data export`` (Foxglove MCAP) and ``goalnet-data report`` (one self-contained HTML file)."""

from __future__ import annotations

import argparse
import sys
from typing import Any

from goalnet_data.cli import check_out_file
from goalnet_data.errors import GoalnetError

EXPORT_FORMATS = ("mcap",)


def register(sub: Any) -> None:
    """Add the subcommands."""
    p = sub.add_parser(
        "export",
        help="export a dataset for viewers: Foxglove MCAP with boxes, goal paths, history, future, lanes",
        description="Write a dataset as one MCAP file that Foxglove opens: per sample a foxglove.SceneUpdate of "
        "the actors' boxes, goal paths, history and future (and local lanes with map context), plus /tf. With map "
        "context the file also follows the MCAP input contract and builds again with --source mcap.",
    )
    p.add_argument("dataset", help="dataset directory or URI")
    p.add_argument("--format", default="mcap", choices=EXPORT_FORMATS, help="output format")
    p.add_argument("--out", required=True, help="output file (.mcap)")
    p.add_argument(
        "--scene",
        action="append",
        default=None,
        metavar="SCENE_ID",
        help="only this scene (repeat for more; default: every scene)",
    )
    p.add_argument("--quiet", action="store_true", help="no progress")
    p.set_defaults(func=_export)

    p = sub.add_parser(
        "report",
        help="write a visual dataset report: one self-contained HTML file",
        description="Write one self-contained HTML file (images embedded): goals per actor (Table 1), speeds, "
        "categories, per-split counts, zero-goal share by cause, warnings with their likely cause, and a few "
        "rendered samples.",
    )
    p.add_argument("dataset", help="dataset directory or URI")
    p.add_argument("--out", required=True, help="output file (.html)")
    p.add_argument("--samples", type=int, default=4, help="rendered samples in the report")
    p.add_argument("--quiet", action="store_true", help="no progress")
    p.set_defaults(func=_report)


def _fail(message: str) -> int:
    print(f"goalnet-data: error: {message}", file=sys.stderr)
    return 1


def _export(args: argparse.Namespace) -> int:
    from goalnet_data.export.mcap import export_dataset_mcap
    from goalnet_data.pipeline.progress import progress_bar
    from goalnet_data.shards.dataset import open_dataset

    try:
        out = check_out_file(args.out, suffixes=(".mcap",))
        ds = open_dataset(args.dataset)
        bar = progress_bar(None, "export", "samples", enabled=not args.quiet)
        try:
            summary = export_dataset_mcap(ds, out, scenes=args.scene, on_sample=lambda: bar.update(1))
        finally:
            bar.close()
    except (GoalnetError, ValueError, OSError) as exc:
        return _fail(str(exc))
    topics = ", ".join(f"{t} {n}" for t, n in summary.messages.items())
    print(f"wrote {summary.path}: {summary.samples} samples, {summary.actors} actors")
    print(f"  messages    {topics}")
    print(
        "  lane map    "
        + (
            "/map/lanes written: builds again with --source mcap"
            if summary.lane_map
            else "none (no map context); scene-info names the map: --source mcap --map-root <maps> builds again"
        )
    )
    return 0


def _report(args: argparse.Namespace) -> int:
    from goalnet_data.report import write_report
    from goalnet_data.shards.dataset import open_dataset

    try:
        out = check_out_file(args.out, suffixes=(".html", ".htm"))
        if args.samples < 0:
            raise ValueError(f"--samples must be >= 0, got {args.samples}")
        ds = open_dataset(args.dataset)
        report = write_report(ds, out, title=args.dataset, samples=args.samples)
    except (GoalnetError, ValueError, OSError) as exc:
        return _fail(str(exc))
    print(f"wrote {out}: {report.rows} rows, {report.images} images, {len(report.warnings)} warning(s)")
    return 0
