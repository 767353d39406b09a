"""``goalnet-data compare DATASET... --out DIR``: the realism report of built datasets."""

from __future__ import annotations

import argparse
import sys
from typing import Any

from goalnet_data.errors import GoalnetError


def register(sub: Any) -> None:
    """Add the ``compare`` subcommand."""
    p = sub.add_parser("compare", help="realism report: motion statistics of datasets, compared pairwise")
    p.add_argument("datasets", nargs="+", metavar="[LABEL=]DATASET", help="built datasets (directories or URIs)")
    p.add_argument("--out", required=True, help="report directory (report.md, report.json, cdf_*.png)")
    p.add_argument("--reference", default=None, metavar="LABEL", help="check the calibration bands against it")
    p.add_argument("--goals-range", nargs=2, type=float, default=None, metavar=("LOW", "HIGH"),
                   help="allowed mean goals per actor (default: range of the reference's per-scene means)")
    p.set_defaults(func=_compare)


def _compare(args: argparse.Namespace) -> int:
    from goalnet_data.realism.report import compare_datasets, load, parse_dataset_arg, write_report

    try:
        pairs = [parse_dataset_arg(a) for a in args.datasets]
        data = load(pairs)
        goals = tuple(args.goals_range) if args.goals_range is not None else None
        report = compare_datasets(data, args.reference, goals)
        write_report(report, data, args.out)
    except (GoalnetError, ValueError, OSError) as exc:
        print(f"goalnet-data compare: error: {exc}", file=sys.stderr)
        return 1
    print(f"wrote {args.out}/report.md")
    for label, d in report["datasets"].items():
        f = d["features"]
        print(f"  {label:24s} eval rows {d['eval_rows']:6d}  speed median {f['speed_mps']['median']} "
              f"p90 {f['speed_mps']['p90']}  stopped {f['stopped']['mean']}  disp median "
              f"{f['displacement_6s_m']['median']}  turning {f['turning']['mean']}  goals {f['num_goals']['mean']}")
    for label, results in report.get("calibration", {}).get("bands", {}).items():
        bad = [r["band"] for r in results if not r["ok"]]
        print(f"  bands {label}: {'all inside' if not bad else 'outside: ' + ', '.join(bad)}")
    return 0
