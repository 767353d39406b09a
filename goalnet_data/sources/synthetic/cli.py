"""``goalnet-data synth``: generate a synthetic world and write it in a real on-disk format.

    goalnet-data synth --format nuscenes --out DIR [--scenes N] [--city grid|organic] [--seed S]
                       [--version v1.0-trainval] [--overwrite] [--stats-json FILE] [--quiet]
    goalnet-data synth --format mcap --out DIR [--mcap-variant goalnet|nuscenes2mcap] ...

``--format mcap`` hands the same world to the MCAP writer (:func:`.mcap_writer.write_world_mcap`).

Bad input gives a one-line error and exit code 2: an existing non-empty ``--out`` (unless ``--overwrite``),
a count that is not a positive integer, an unknown city style or format.
"""

from __future__ import annotations

import argparse
import json
import logging
import sys
import time
from pathlib import Path
from typing import TYPE_CHECKING, Any

from goalnet_data.errors import GoalnetError
from goalnet_data.pipeline.progress import progress_bar
from goalnet_data.sources.synthetic.network import MAP_NAME_OF_STYLE, CityStyle

if TYPE_CHECKING:  # the world generator is imported when synth runs, not by every command's start-up
    from goalnet_data.sources.synthetic.world import WorldConfig

logger = logging.getLogger(__name__)

FORMATS = ("nuscenes", "mcap")
MCAP_VARIANTS = ("goalnet", "nuscenes2mcap")


def register(subparsers: Any) -> None:
    """Add the ``synth`` subcommand."""
    p = subparsers.add_parser(
        "synth",
        help="generate a synthetic driving world and write it as a real dataset (nuScenes v1.0)",
        description="Generate a synthetic city (grid: 4-way/T intersections, multi-lane roads, turn pockets; "
        "organic: 5/6-way intersections, roundabouts, curvy roads, merges) with simulated traffic and write it "
        "in a real on-disk format. Deterministic for a seed. Map names: grid -> boston-seaport, "
        "organic -> singapore-onenorth (nuscenes-devkit accepts only its four location names).",
    )
    p.add_argument("--format", default="nuscenes", help="output format: nuscenes (default) or mcap")
    p.add_argument("--mcap-variant", default="goalnet",
                   help="with --format mcap: goalnet (lane map in the logs, default) or nuscenes2mcap")
    p.add_argument("--out", required=True, help="output directory (must be absent or empty unless --overwrite)")
    p.add_argument("--scenes", default="10", help="number of 20 s scenes (default 10)")
    p.add_argument("--city", default="grid", help="city style: grid (default) or organic")
    p.add_argument("--seed", default="0", help="seed, an integer >= 0 (default 0)")
    p.add_argument(
        "--version",
        dest="version_name",
        default="trainval",
        type=_version_name,
        help="nuScenes version folder the tables go to, v1.0-<name> (as build --version; default v1.0-trainval)",
    )
    p.add_argument("--version-name", dest="version_name", type=_version_name, help=argparse.SUPPRESS)  # old name
    p.add_argument("--overwrite", action="store_true", help="replace a non-empty output directory")
    p.add_argument("--stats-json", default=None, help="also write the statistics to this file")
    p.add_argument("--quiet", action="store_true", help="no progress")
    p.set_defaults(func=run)


def _version_name(text: str) -> str:
    """``v1.0-trainval`` or ``trainval`` -> ``trainval`` (the writer adds the ``v1.0-`` prefix)."""
    return text[len("v1.0-"):] if text.startswith("v1.0-") else text


def _fail(message: str) -> int:
    print(f"goalnet-data synth: error: {message}", file=sys.stderr)
    return 2


def _count(text: str, name: str, minimum: int) -> int | str:
    try:
        value = int(text)
    except ValueError:
        return f"{name} must be an integer, got {text!r}"
    if value < minimum:
        return f"{name} must be >= {minimum}, got {value}"
    return value


def run(args: argparse.Namespace) -> int:
    """Run ``synth``; returns the exit code."""
    if args.format not in FORMATS:
        return _fail(f"unknown format {args.format!r} (choose {', '.join(FORMATS)})")
    styles = {s.value: s for s in CityStyle}
    if args.city not in styles:
        return _fail(f"unknown city style {args.city!r} (choose {' or '.join(styles)})")
    scenes = _count(args.scenes, "--scenes", 1)
    if isinstance(scenes, str):
        return _fail(scenes)
    seed = _count(args.seed, "--seed", 0)
    if isinstance(seed, str):
        return _fail(seed)
    if args.format == "mcap" and args.mcap_variant not in MCAP_VARIANTS:
        return _fail(f"unknown MCAP variant {args.mcap_variant!r} (choose {' or '.join(MCAP_VARIANTS)})")
    from goalnet_data.sources.synthetic.nuscenes_writer import write_nuscenes
    from goalnet_data.sources.synthetic.world import WorldConfig

    config = WorldConfig(style=styles[args.city], num_scenes=scenes, seed=seed)
    started = time.perf_counter()
    bar = progress_bar(scenes, "synth", "scenes", enabled=not args.quiet)

    def progress(done: int, total: int) -> None:
        bar.update(done - bar.n)

    if args.format == "mcap":
        try:
            return _run_mcap(args, config, progress, started)
        finally:
            bar.close()
    try:
        stats = write_nuscenes(config, args.out, version=args.version_name, overwrite=args.overwrite,
                               progress=progress)
    except (GoalnetError, ValueError, OSError) as exc:
        return _fail(str(exc))
    finally:
        bar.close()
    seconds = time.perf_counter() - started
    if args.stats_json:
        Path(args.stats_json).write_text(json.dumps(stats, indent=1) + "\n")
    kinds = ", ".join(f"{k} {v}" for k, v in stats["intersection_kinds"].items())
    print(f"wrote {args.out} ({args.format}, v1.0-{args.version_name}, map {MAP_NAME_OF_STYLE[config.style]})")
    print(f"  scenes      {stats['scenes']} (train {stats['scenes_per_split']['train']}, "
          f"train_val {stats['scenes_per_split']['train_val']}, val {stats['scenes_per_split']['val']}) "
          f"in {seconds:.1f} s ({stats['scenes'] / max(seconds, 1e-9):.2f} scenes/s)")
    print(f"  samples     {stats['samples']}, annotations {stats['annotations']}, "
          f"prediction entries {stats['prediction_entries']}")
    print(f"  agents      vehicles {stats['vehicles']} (parked {stats['parked_vehicles']}), "
          f"pedestrians {stats['pedestrians']}, cyclists {stats['cyclists']}")
    print(f"  map         lanes {stats['lanes']}, connectors {stats['lane_connectors']}; junctions: {kinds}")
    print(f"  off-map     {stats['non_map_compliant_tracks']} non-map-compliant vehicle tracks "
          f"({100 * stats['non_map_compliant_share']:.1f} % of moving vehicles)")
    print(f"  stats       {Path(args.out) / 'synth_stats.json'}")
    return 0


def _run_mcap(args: argparse.Namespace, config: WorldConfig, progress: Any, started: float) -> int:
    try:
        from goalnet_data.sources.synthetic.mcap_writer import write_world_mcap
    except ImportError as exc:
        return _fail(f"format mcap is not available in this installation ({exc})")
    try:
        stats = write_world_mcap(config, args.out, variant=args.mcap_variant, overwrite=args.overwrite,
                                 progress=progress)
    except (GoalnetError, ValueError, OSError) as exc:
        return _fail(str(exc))
    seconds = time.perf_counter() - started
    if args.stats_json:
        Path(args.stats_json).write_text(json.dumps(stats, indent=1) + "\n")
    print(f"wrote {args.out} (mcap, variant {args.mcap_variant}, map {MAP_NAME_OF_STYLE[config.style]})")
    print(f"  scenes      {stats.get('scenes')} in {seconds:.1f} s, {len(stats.get('files', []))} MCAP files, "
          f"{stats.get('entities')} tracked entities")
    return 0
