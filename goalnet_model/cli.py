"""Entry points ``goalnet-train`` and ``goalnet-eval``.

Thin argparse layers over :mod:`goalnet_model.train` and :mod:`goalnet_model.evaluate`.

Exit status: 0 on success, 1 when the data or a checkpoint cannot be used (the message names the file and the
problem), 2 on a usage error (argparse).
"""

from __future__ import annotations

import argparse
import dataclasses
import json
import logging
import os
import sys
from collections.abc import Sequence
from pathlib import Path
from typing import Any

import torch

from goalnet_data.cli import Parser, check_out_dir, check_out_file
from goalnet_data.errors import GoalnetError
from goalnet_data.shards.dataset import open_dataset
from goalnet_model import __version__
from goalnet_model.checkpoint import CheckpointError, load_checkpoint
from goalnet_model.config import ModelConfig, ModelKind, TrainConfig
from goalnet_model.evaluate import (
    evaluate,
    predict_stream,
    render_predictions,
    top_modes,
    write_nuscenes_submission,
)
from goalnet_model.loader import Selection, ShardStream, resolve_device
from goalnet_model.metrics import EXTRA_COLUMNS, TABLE_COLUMNS, markdown_table
from goalnet_model.models import build_model
from goalnet_model.progress import ProgressStream
from goalnet_model.train import RunExistsError, train

log = logging.getLogger(__name__)


def _run(parser: argparse.ArgumentParser, argv: Sequence[str] | None, body: Any) -> int:
    try:
        args = parser.parse_args(list(sys.argv[1:] if argv is None else argv))
    except SystemExit as exc:  # argparse exits 2 on usage errors and 0 on --help / --version
        return int(exc.code) if isinstance(exc.code, int) else 2
    level = logging.WARNING if args.quiet else logging.INFO
    if not _main_rank():
        level = logging.ERROR  # under torchrun only rank 0 logs (errors from any rank still show)
    logging.basicConfig(level=level, format="%(levelname)s %(name)s: %(message)s")
    if args.threads:
        torch.set_num_threads(args.threads)
    try:
        code: int = body(args)
        return code
    except (GoalnetError, ValueError) as exc:
        print(f"{parser.prog}: error: {_one_line(exc)}", file=sys.stderr)
        return 1
    except OSError as exc:  # a file we were pointed at cannot be read or written
        print(f"{parser.prog}: error: {exc.filename or ''}: {exc.strerror or exc}", file=sys.stderr)
        return 1


def _one_line(exc: BaseException) -> str:
    return " ".join(str(exc).split())


def _main_rank() -> bool:
    """Not a torchrun rank other than 0 (only rank 0 prints and logs)."""
    return int(os.environ.get("RANK", "0")) == 0


def _common(parser: argparse.ArgumentParser) -> None:
    parser.add_argument("--version", action="version", version=f"%(prog)s {__version__}")
    parser.add_argument("--device", default="auto", help="auto | cpu | cuda (default: auto)")
    parser.add_argument("--threads", type=int, default=0, help="torch CPU threads (default: torch's choice)")
    parser.add_argument("--quiet", action="store_true", help="warnings only, no progress bar")
    parser.add_argument(
        "--no-verify",
        action="store_true",
        help="skip checking the shards' sizes, hashes, rows and scenes against the manifest (not recommended)",
    )


def train_parser() -> argparse.ArgumentParser:
    """The ``goalnet-train`` argument parser."""
    p = Parser(prog="goalnet-train", description="Train GoalNet or a baseline from dataset shards.")
    p.add_argument("--shards", required=True, help="training dataset directory or URI")
    p.add_argument("--out", required=True, type=Path, help="run directory (checkpoints, log.jsonl)")
    p.add_argument("--model", default="goalnet", choices=[k.value for k in ModelKind], help="model family")
    p.add_argument("--temporal-modes", type=int, default=1, choices=[1, 2], help="GoalNet M (1T or 2T)")
    p.add_argument("--epochs", type=int, default=10, help="passes over the training rows")
    p.add_argument("--batch-size", type=int, default=64, help="rows per step")
    p.add_argument("--lr", type=float, default=2e-3, help="AdamW learning rate (cosine decay unless --constant-lr)")
    p.add_argument("--constant-lr", action="store_true", help="no cosine decay of the learning rate")
    p.add_argument("--hidden", type=int, default=64, help="MLP / RNN width")
    p.add_argument("--max-steps", type=int, default=0, help="stop after this many steps (0: no limit)")
    p.add_argument("--val-shards", default=None, help="validation dataset (default: hold out scenes of --shards)")
    p.add_argument("--val-fraction", type=float, default=0.1, help="share of scenes held out without --val-shards")
    p.add_argument("--val-every", type=int, default=0, help="also validate every N steps (0: each epoch)")
    p.add_argument("--workers", type=int, default=0, help="DataLoader worker processes")
    p.add_argument("--seed", type=int, default=0, help="seed of initialisation and shuffling")
    p.add_argument(
        "--observation-noise",
        type=float,
        default=None,
        help="training augmentation: box noise (m, per axis) on past history points, states recomputed "
        "(default: TrainConfig's)",
    )
    p.add_argument(
        "--acceleration-noise",
        type=float,
        default=None,
        help="training augmentation: noise (m/s^2, per axis) on the row acceleration, rollouts recomputed "
        "(default: TrainConfig's)",
    )
    p.add_argument(
        "--bev-group-dropout",
        type=float,
        default=None,
        help="BEV baselines' training augmentation: probability of zeroing each lane / area / control / neighbour "
        "channel group of a row (default: TrainConfig's)",
    )
    p.add_argument(
        "--bev-lane-dilation",
        type=float,
        default=None,
        help="BEV augmentation: probability of drawing a row's lanes 2 px thick (default: TrainConfig's)",
    )
    p.add_argument(
        "--bev-neighbor-drop",
        type=float,
        default=None,
        help="BEV augmentation: probability of removing each neighbour from a row's raster (default: TrainConfig's)",
    )
    p.add_argument(
        "--bev-dropout", type=float, default=0.0, help="BEV baselines: dropout on the encoder's features (default 0)"
    )
    p.add_argument(
        "--bev-cache-mb",
        type=int,
        default=None,
        help="BEV baselines: MiB of rendered BEV rasters kept per loader worker across epochs, lossless (0: redraw "
        "every epoch; default: TrainConfig's)",
    )
    p.add_argument("--weight-decay", type=float, default=None, help="AdamW weight decay (default: TrainConfig's)")
    p.add_argument("--covernet-epsilon", type=float, default=2.0, help="CoverNet coverage tolerance, m")
    group = p.add_mutually_exclusive_group()
    group.add_argument("--resume", action="store_true", help="continue the run in --out")
    group.add_argument("--overwrite", action="store_true", help="start over, replacing the run in --out")
    _common(p)
    return p


def _train(args: argparse.Namespace) -> int:
    check_out_dir(args.out)
    model = ModelConfig(
        kind=ModelKind(args.model),
        temporal_modes=args.temporal_modes,
        hidden=args.hidden,
        covernet_epsilon_m=args.covernet_epsilon,
        bev_dropout=args.bev_dropout,
    )
    cfg = TrainConfig(
        model=model,
        epochs=args.epochs,
        batch_size=args.batch_size,
        lr=args.lr,
        cosine_decay=not args.constant_lr,
        seed=args.seed,
        max_steps=args.max_steps,
        val_every=args.val_every,
        val_fraction=args.val_fraction,
        num_workers=args.workers,
    )
    if args.observation_noise is not None:
        cfg = dataclasses.replace(cfg, observation_noise_m=args.observation_noise)
    if args.acceleration_noise is not None:
        cfg = dataclasses.replace(cfg, acceleration_noise_mps2=args.acceleration_noise)
    for flag, field in (
        ("bev_group_dropout", "bev_group_dropout"),
        ("bev_lane_dilation", "bev_lane_dilation"),
        ("bev_neighbor_drop", "bev_neighbor_drop"),
        ("weight_decay", "weight_decay"),
        ("bev_cache_mb", "bev_cache_mb"),
    ):
        if getattr(args, flag) is not None:
            cfg = dataclasses.replace(cfg, **{field: getattr(args, flag)})
    try:
        metrics = train(
            args.shards,
            args.out,
            cfg,
            device_name=args.device,
            val_shards=args.val_shards,
            resume=args.resume,
            overwrite=args.overwrite,
            progress=not args.quiet,
            verify=not args.no_verify,
        )
    except RunExistsError as exc:
        print(f"goalnet-train: error: {exc}", file=sys.stderr)
        return 1
    if not _main_rank():
        return 0
    val = metrics.get("val", {})
    print(f"{model.display_name}: run {args.out}")
    if val:
        print(markdown_table([(model.display_name, val)], TABLE_COLUMNS))
    if "train_samples_per_s" in metrics:
        print(f"training: {metrics['train_samples_per_s']:,.0f} samples/s, final loss {metrics['train_loss']:.3f}")
    return 0


def train_main(argv: Sequence[str] | None = None) -> int:
    """``goalnet-train``."""
    return _run(train_parser(), argv, _train)


def eval_parser() -> argparse.ArgumentParser:
    """The ``goalnet-eval`` argument parser."""
    p = Parser(prog="goalnet-eval", description="Evaluate a checkpoint on dataset shards.")
    p.add_argument("--checkpoint", required=True, type=Path, help="run directory (or its checkpoint.json)")
    p.add_argument("--shards", required=True, help="evaluation dataset directory or URI")
    p.add_argument("--out", type=Path, default=None, help="write the metrics JSON here")
    p.add_argument("--batch-size", type=int, default=128, help="rows per forward pass")
    p.add_argument("--nuscenes-submission", type=Path, default=None, help="write nuScenes challenge predictions")
    p.add_argument("--render", type=Path, default=None, help="draw predictions for the first rows into this folder")
    p.add_argument("--render-count", type=int, default=8, help="samples drawn with --render")
    p.add_argument(
        "--export-mcap",
        type=Path,
        default=None,
        metavar="FILE",
        help="write the evaluated rows and their predicted modes (with probabilities) as Foxglove MCAP",
    )
    p.add_argument("--export-modes", type=int, default=6, help="predicted modes per actor in --export-mcap")
    _common(p)
    return p


def _eval(args: argparse.Namespace) -> int:
    for option, value in (("--out", args.out), ("--nuscenes-submission", args.nuscenes_submission)):
        if value is not None:
            check_out_file(value, option)
    if args.export_mcap is not None:
        check_out_file(args.export_mcap, "--export-mcap", suffixes=(".mcap",))
        if args.export_modes < 1:
            raise ValueError(f"--export-modes must be >= 1, got {args.export_modes}")
    if args.render is not None:
        check_out_dir(args.render, "--render")
    device = resolve_device(args.device)
    meta, state = load_checkpoint(args.checkpoint, map_location="cpu")
    model = build_model(meta.config.model)
    if state.get("model"):
        try:
            model.load_state_dict(state["model"])
        except (RuntimeError, KeyError, TypeError) as exc:
            raise CheckpointError(f"{args.checkpoint}: weights do not fit the model: {_one_line(exc)[:200]}") from None
    model.to(device)
    verify = not args.no_verify
    dataset = open_dataset(args.shards, verify=verify)
    dataset.verify_all()
    pipeline_hash = dataset.manifest.pipeline.hash
    if pipeline_hash != meta.pipeline_hash:
        log.warning(
            "%s: pipeline hash %s differs from the training data's %s", args.shards, pipeline_hash, meta.pipeline_hash
        )
    bev = meta.config.model.bev if meta.config.model.kind.uses_bev else None
    stream = ProgressStream(
        args.shards, args.batch_size, Selection.EVAL, bev=bev, progress=not args.quiet, verify=verify
    )
    summary = evaluate(model, stream, device)
    stream.progress = False  # later passes (render, export) are short
    name = meta.config.model.display_name
    result = {
        "model": name,
        "checkpoint": str(args.checkpoint),
        "dataset": args.shards,
        "schema": {"name": dataset.manifest.schema.name, "version": dataset.manifest.schema.version},
        "dataset_id": dataset.manifest.dataset_id,
        "pipeline_hash": pipeline_hash,
        "trained": {"step": meta.step, "epoch": meta.epoch, "config": meta.config.to_dict()},
        "metrics": summary,
    }
    if args.out is not None:
        args.out.parent.mkdir(parents=True, exist_ok=True)
        args.out.write_text(json.dumps(result, indent=2, sort_keys=True))
    if args.nuscenes_submission is not None:
        all_rows = ShardStream(
            args.shards, args.batch_size, Selection.ALL, bev=bev, verify=verify
        )  # every row, as the devkit wants
        n = write_nuscenes_submission(model, all_rows, device, args.nuscenes_submission)
        print(f"nuScenes submission: {n} predictions -> {args.nuscenes_submission}")
    if args.render is not None:
        paths = render_predictions(model, stream, device, args.render, args.render_count)
        print(f"rendered {len(paths)} samples -> {args.render}")
    if args.export_mcap is not None:
        from goalnet_data.export.mcap import export_dataset_mcap

        predictions = predicted_modes(model, stream, device, args.export_modes)
        exported = export_dataset_mcap(dataset, args.export_mcap, predictions=predictions)
        print(f"Foxglove MCAP: {exported.samples} samples, {len(predictions)} predictions -> {args.export_mcap}")
    for subset in ("all", "turning"):
        s = summary[subset]
        modes = f"{s['modes']:.2f} +- {s['modes_std']:.2f}" if "modes" in s else "---"
        print(f"\n{subset} ({s['count']} actors; modes per actor {modes})")
        print(markdown_table([(name, s)], TABLE_COLUMNS))
        print(markdown_table([(name, s)], EXTRA_COLUMNS))
    return 0


def predicted_modes(
    model: Any, stream: ShardStream, device: torch.device, max_modes: int
) -> dict[tuple[str, str], tuple[Any, Any]]:
    """``(sample_id, actor_id) -> (trajectories (M, T, 2), probabilities (M,))``: the most probable valid modes."""
    out: dict[tuple[str, str], tuple[Any, Any]] = {}
    for batch, pred in predict_stream(model, stream, device):
        traj, probs, valid = top_modes(pred, max_modes)
        for i, key in enumerate(zip(batch.sample_id, batch.actor_id, strict=True)):
            out[key] = (traj[i, valid[i]], probs[i, valid[i]])
    return out


def eval_main(argv: Sequence[str] | None = None) -> int:
    """``goalnet-eval``."""
    return _run(eval_parser(), argv, _eval)


if __name__ == "__main__":  # ``python -m goalnet_model.cli`` is goalnet-train (so ``torchrun -m goalnet_model.cli``)
    sys.exit(train_main())
