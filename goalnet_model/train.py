"""Training, top to bottom: seed -> data -> model -> optimizer -> (resume) -> loop -> validate -> checkpoint.

A run directory holds ``checkpoint.pt`` / ``checkpoint.json`` (see :mod:`goalnet_model.checkpoint`) and
``log.jsonl`` (one JSON line per logged step and per validation). Validation uses ``val_shards`` when given,
else a deterministic hold-out of ``val_fraction`` of the training dataset's scenes, with the evaluation row
selection (App. B.1). Checkpoints are written after every epoch and when ``max_steps`` stops the run; resuming
restores model, optimizer, step and epoch and continues with the next epoch. Under ``torchrun`` (``RANK`` in
the environment) the model is wrapped in DistributedDataParallel and every rank reads its own shards; rank 0
validates and writes checkpoints.
"""

from __future__ import annotations

import dataclasses
import json
import logging
import math
import os
import time
from pathlib import Path
from typing import Any

import numpy as np
import torch
import torch.distributed as dist
from torch import Tensor, nn

from goalnet_data.errors import GoalnetError
from goalnet_data.shards import schema as S
from goalnet_data.shards.dataset import open_dataset
from goalnet_data.shards.tensors import to_numpy
from goalnet_model.batch import Batch
from goalnet_model.checkpoint import CheckpointMeta, load_checkpoint, save_checkpoint
from goalnet_model.config import ModelKind, TrainConfig
from goalnet_model.evaluate import evaluate
from goalnet_model.loader import SceneFilter, Selection, ShardStream, holdout_scenes, make_loader, resolve_device
from goalnet_model.models import build_model
from goalnet_model.predictor import Predictor
from goalnet_model.progress import ProgressBar
from goalnet_model.trajectory_sets import build_trajectory_set

log = logging.getLogger(__name__)


class RunExistsError(GoalnetError):
    """The run directory already holds a checkpoint and neither resume nor overwrite was asked for."""


class _LossStep(nn.Module):
    """Wraps a predictor so that DDP sees the loss computation as ``forward``."""

    parts: dict[str, float]

    def __init__(self, model: Predictor) -> None:
        super().__init__()
        self.model = model
        self.parts = {}

    def forward(self, batch: Batch) -> Tensor:
        """Run the module (shapes in the class docstring and the shape comments)."""
        out = self.model.loss(batch)
        self.parts = out.parts
        return out.loss


def training_futures(
    stream: ShardStream, limit: int
) -> tuple[np.ndarray[Any, np.dtype[np.float32]], np.ndarray[Any, np.dtype[np.float32]]]:
    """Up to ``limit`` (S, T, 2) training futures in the actor frame and (S,) speeds, for anchors and sets."""
    parts: list[np.ndarray[Any, np.dtype[np.float32]]] = []
    speeds: list[np.ndarray[Any, np.dtype[np.float32]]] = []
    count = 0
    for table in stream.iter_tables():
        parts.append(to_numpy(table.column("future_xy"), (S.FUTURE_STEPS, 2)).astype(np.float32))
        speeds.append(np.nan_to_num(table.column("speed_mps").to_numpy(zero_copy_only=False)).astype(np.float32))
        count += table.num_rows
        if count >= limit:
            break
    if not parts:
        raise GoalnetError(f"{stream.uri}: no training rows to build trajectory anchors from")
    return np.concatenate(parts)[:limit], np.concatenate(speeds)[:limit]


def _append_log(run_dir: Path, record: dict[str, Any]) -> None:
    with (run_dir / "log.jsonl").open("a") as fh:
        fh.write(json.dumps(record, sort_keys=True) + "\n")


def train(
    shards: str,
    run_dir: Path,
    cfg: TrainConfig,
    device_name: str = "auto",
    val_shards: str | None = None,
    resume: bool = False,
    overwrite: bool = False,
    progress: bool = True,
) -> dict[str, Any]:
    """Train one model; returns the final checkpoint's metrics.

    Raises:
        RunExistsError: ``run_dir`` has a checkpoint and neither ``resume`` nor ``overwrite``.
        SchemaVersionError: the dataset or the resumed checkpoint has an unsupported schema major version.
    """
    # --- distributed (torchrun) and device
    distributed = "RANK" in os.environ and int(os.environ.get("WORLD_SIZE", "1")) > 1
    if distributed and not dist.is_initialized():
        dist.init_process_group("nccl" if torch.cuda.is_available() else "gloo")
    rank = dist.get_rank() if distributed else 0
    device = resolve_device(device_name)
    if distributed and device.type == "cuda":
        device = torch.device("cuda", int(os.environ.get("LOCAL_RANK", "0")))
        torch.cuda.set_device(device)

    # --- resume or start fresh
    run_dir = Path(run_dir)
    state: dict[str, Any] | None = None
    step, epoch = 0, 0
    if (run_dir / "checkpoint.json").exists():
        if resume:
            meta, state = load_checkpoint(run_dir, map_location="cpu")
            cfg = dataclasses.replace(meta.config, epochs=cfg.epochs, max_steps=cfg.max_steps, val_every=cfg.val_every)
            step, epoch = meta.step, meta.epoch
            log.info("resuming %s at step %d, epoch %d", run_dir, step, epoch)
        elif not overwrite:
            raise RunExistsError(f"{run_dir}: already holds a checkpoint; pass --resume or --overwrite")
        elif rank == 0:
            for name in ("checkpoint.json", "checkpoint.pt", "log.jsonl"):
                (run_dir / name).unlink(missing_ok=True)
    run_dir.mkdir(parents=True, exist_ok=True)

    # --- seed
    torch.manual_seed(cfg.seed + step)

    # --- data
    dataset = open_dataset(shards)
    pipeline_hash = str(dataset.manifest.raw.get("pipeline", {}).get("hash", ""))
    if state is not None and pipeline_hash != meta.pipeline_hash:
        raise GoalnetError(
            f"{shards}: pipeline hash {pipeline_hash} differs from the checkpoint's {meta.pipeline_hash}; "
            "resume on the data it was trained on"
        )
    held = frozenset() if val_shards else holdout_scenes(dataset, cfg.val_fraction)
    bev = cfg.model.bev if cfg.model.kind.uses_bev else None
    train_stream = ShardStream(
        shards,
        cfg.batch_size,
        Selection.TRAIN,
        shuffle=True,
        seed=cfg.seed,
        bev=bev,
        scene_filter=SceneFilter(held, keep_listed=False),
        shuffle_buffer=cfg.shuffle_buffer,
        drop_last=distributed,
        cache_bytes=cfg.cache_mb << 20,
    )
    val_stream: ShardStream | None = None
    if val_shards or held:
        val_stream = ShardStream(
            val_shards or shards,
            max(cfg.batch_size, 128),
            Selection.EVAL,
            bev=bev,
            scene_filter=SceneFilter(held, keep_listed=True),
        )

    # --- model (anchors / trajectory sets come from the training futures)
    trajectory_set: Tensor | None = None
    if state is None and cfg.model.kind in (ModelKind.MULTIPATH, ModelKind.COVERNET):
        futures, speeds = training_futures(
            ShardStream(shards, 4096, Selection.TRAIN, scene_filter=train_stream.scene_filter), cfg.anchor_samples
        )
        sets = build_trajectory_set(cfg.model, futures, speeds, seed=cfg.seed)
        if cfg.model.kind is ModelKind.COVERNET:
            cfg = dataclasses.replace(cfg, model=dataclasses.replace(cfg.model, num_anchors=len(sets)))
        trajectory_set = torch.from_numpy(sets)
        log.info("%s: %d trajectories from %d training futures", cfg.model.display_name, len(sets), len(futures))
    model = build_model(cfg.model, trajectory_set)
    if state is not None:
        model.load_state_dict(state["model"])
    model.to(device)
    loss_step = _LossStep(model)
    step_module: nn.Module = loss_step
    if distributed and model.trainable:
        step_module = nn.parallel.DistributedDataParallel(step_module)

    # --- optimizer
    optimizer: torch.optim.Optimizer | None = None
    if model.trainable:
        optimizer = torch.optim.AdamW(model.parameters(), lr=cfg.lr, weight_decay=cfg.weight_decay)
        if state is not None and state.get("optimizer"):
            optimizer.load_state_dict(state["optimizer"])

    def checkpoint(metrics: dict[str, Any]) -> None:
        if rank != 0:
            return
        meta_out = CheckpointMeta(
            config=cfg,
            schema_name=str(dataset.manifest.schema.get("name")),
            schema_version=str(dataset.manifest.schema.get("version")),
            pipeline_hash=pipeline_hash,
            dataset=shards,
            step=step,
            epoch=epoch,
            metrics=metrics,
        )
        weights = {"model": model.state_dict(), "optimizer": optimizer.state_dict() if optimizer else {}}
        save_checkpoint(run_dir, meta_out, weights)

    def validate() -> dict[str, Any]:
        if val_stream is None or rank != 0:
            return {}
        t0 = time.perf_counter()
        summary = evaluate(model, val_stream, device)
        record = {"step": step, "epoch": epoch, "val": summary["all"], "val_s": round(time.perf_counter() - t0, 2)}
        _append_log(run_dir, record)
        log.info("step %d: val min_1 ADE %s", step, summary["all"].get("min1_ade"))
        return summary

    # --- loop
    metrics: dict[str, Any] = {}
    if not model.trainable:  # physics baselines: nothing to fit, validate once
        metrics = {"val": validate().get("all", {})}
        epoch = cfg.epochs
        checkpoint(metrics)
        return metrics
    assert optimizer is not None  # trainable models always have one (type narrowing, not input checking)
    stats = dataset.manifest.raw.get("statistics", {})
    rows_per_epoch = int(stats.get("train_eligible_samples", dataset.manifest.rows))
    steps_per_epoch = max(
        1, math.ceil(rows_per_epoch * (1.0 - len(held) / max(1, _scene_count(dataset))) / cfg.batch_size)
    )
    total_steps = cfg.max_steps or cfg.epochs * steps_per_epoch

    def learning_rate(at_step: int) -> float:
        if not cfg.cosine_decay:
            return cfg.lr
        progress = min(at_step / max(total_steps, 1), 1.0)
        return cfg.lr * (cfg.min_lr_ratio + (1.0 - cfg.min_lr_ratio) * 0.5 * (1.0 + math.cos(math.pi * progress)))

    loader = make_loader(train_stream, cfg.num_workers)
    stop = False
    recent: list[float] = []
    while epoch < cfg.epochs and not stop:
        train_stream.set_epoch(epoch)
        bar = ProgressBar(steps_per_epoch, enabled=progress and rank == 0, label=f"epoch {epoch + 1}/{cfg.epochs} ")
        model.train()
        for batch in loader:
            for group in optimizer.param_groups:  # a function of the step, so resuming needs no scheduler state
                group["lr"] = learning_rate(step)
            loss = step_module(batch.to(device))
            optimizer.zero_grad(set_to_none=True)
            loss.backward()
            if cfg.grad_clip > 0:
                torch.nn.utils.clip_grad_norm_(model.parameters(), cfg.grad_clip)
            optimizer.step()
            step += 1
            recent.append(float(loss.detach()))
            bar.update(len(batch), f"loss {np.mean(recent[-20:]):.3f}")
            if (step % 20 == 0 or step == 1) and rank == 0:
                parts = loss_step.parts
                record = {"step": step, "epoch": epoch, "loss": float(np.mean(recent[-20:])), "lr": learning_rate(step)}
                _append_log(run_dir, {**record, **parts})
            if cfg.val_every and step % cfg.val_every == 0:
                metrics = {"val": validate().get("all", {}), "train_loss": float(np.mean(recent[-20:]))}
            if cfg.max_steps and step >= cfg.max_steps:
                stop = True
                break
        bar.close()
        if not stop:
            epoch += 1
        train_sps = bar.samples_per_s
        metrics = {
            "val": validate().get("all", {}),
            "train_loss": float(np.mean(recent[-20:])) if recent else math.nan,
            "train_samples_per_s": round(train_sps, 1),
        }
        checkpoint(metrics)
    if distributed:
        dist.barrier()
    return metrics


def _scene_count(dataset: Any) -> int:
    return len({s for shard in dataset.shards for s in shard.scenes})
