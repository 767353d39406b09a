"""Training, top to bottom: seed -> data -> model -> optimizer -> (resume) -> loop -> validate -> checkpoint.

A run directory holds ``checkpoint.pt`` / ``checkpoint.json`` (see :mod:`goalnet_model.checkpoint`) and
``log.jsonl`` (one JSON line per logged step and per validation). Validation uses ``val_shards`` when given,
else a deterministic hold-out of ``val_fraction`` of the training dataset's scenes, with the evaluation row
selection (App. B.1). Checkpoints are written after every epoch and when ``max_steps`` stops the run; resuming
restores model, optimizer, step and epoch and continues with the next epoch. Under ``torchrun`` (``RANK`` in
the environment) every rank reads its own rows and trains on ``batch_size / world size`` of them per step with
the gradient of the global batch's mean loss (:mod:`goalnet_model.distributed`); rank 0 logs, validates and
writes checkpoints.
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
from torch import Tensor, nn

from goalnet_data.config import KinematicsConfig
from goalnet_data.errors import GoalnetError
from goalnet_data.pipeline.config import kinematics_of
from goalnet_data.shards import schema as S
from goalnet_data.shards.dataset import open_dataset
from goalnet_data.shards.tensors import to_numpy
from goalnet_model.augment import acceleration_noise, bev_augment, observation_noise
from goalnet_model.batch import Batch
from goalnet_model.checkpoint import CheckpointMeta, load_checkpoint, save_checkpoint
from goalnet_model.config import ModelKind, TrainConfig
from goalnet_model.distributed import DEBUG_DIR_ENV, RankContext, trainable_parameters, write_debug_dump
from goalnet_model.evaluate import evaluate
from goalnet_model.loader import (
    SceneFilter,
    Selection,
    ShardStream,
    count_rows,
    holdout_scenes,
    make_loader,
    resolve_device,
)
from goalnet_model.models import build_model
from goalnet_model.predictor import Predictor
from goalnet_model.progress import ProgressBar
from goalnet_model.trajectory_sets import build_trajectory_set

log = logging.getLogger(__name__)


class RunExistsError(GoalnetError):
    """The run directory already holds a checkpoint and neither resume nor overwrite was asked for."""


class EmptyTrainingSetError(GoalnetError):
    """The training selection (App. B.1) keeps no row of the dataset."""


class NonFiniteLossError(GoalnetError):
    """The training loss became NaN or infinite; training stops at that step."""


class _LossStep(nn.Module):
    """Wraps a predictor so that the loss computation is one module call (``forward``)."""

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
    verify: bool = True,
) -> dict[str, Any]:
    """Train one model; returns the final checkpoint's metrics.

    The datasets are verified against their manifests and the training rows counted before anything in
    ``run_dir`` is created or removed.

    Raises:
        RunExistsError: ``run_dir`` has a checkpoint and neither ``resume`` nor ``overwrite``, or is a file.
        SchemaVersionError: the dataset or the resumed checkpoint has an unsupported schema major version.
        DatasetIntegrityError: with ``verify``, a shard or manifest does not match.
        EmptyTrainingSetError: no row passes the training selection.
        NonFiniteLossError: the loss became NaN or infinite (the message names the step).
    """
    # --- distributed (torchrun) and device
    ranks = RankContext.from_env()
    try:
        return _train(shards, run_dir, cfg, device_name, val_shards, resume, overwrite, progress, verify, ranks)
    finally:
        ranks.close()


def _train(
    shards: str,
    run_dir: Path,
    cfg: TrainConfig,
    device_name: str,
    val_shards: str | None,
    resume: bool,
    overwrite: bool,
    progress: bool,
    verify: bool,
    ranks: RankContext,
) -> dict[str, Any]:
    distributed, rank = ranks.distributed, ranks.rank
    device = resolve_device(device_name)
    if distributed and device.type == "cuda":
        device = torch.device("cuda", ranks.local_rank)
        torch.cuda.set_device(device)

    # --- data, verified and counted before anything is created or removed
    run_dir = Path(run_dir)
    if run_dir.exists() and not run_dir.is_dir():
        raise RunExistsError(f"{run_dir}: exists and is not a directory; --out must be a run directory")
    dataset = open_dataset(shards, verify=verify)
    dataset.verify_all()
    if val_shards:
        open_dataset(val_shards, verify=verify).verify_all()
    held = frozenset() if val_shards else holdout_scenes(dataset, cfg.val_fraction)
    train_rows = count_rows(dataset, Selection.TRAIN, SceneFilter(held, keep_listed=False))
    if train_rows == 0:
        raise EmptyTrainingSetError(
            f"{shards}: no training rows ({dataset.manifest.rows} rows, none both unparked with a full 6 s future "
            f"and valid labels outside the validation scenes); nothing was trained or written"
        )

    # --- resume or start fresh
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
    pipeline_hash = dataset.manifest.pipeline.hash
    if state is not None and pipeline_hash != meta.pipeline_hash:
        raise GoalnetError(
            f"{shards}: pipeline hash {pipeline_hash} differs from the checkpoint's {meta.pipeline_hash}; "
            "resume on the data it was trained on"
        )
    bev = cfg.model.bev if cfg.model.kind.uses_bev else None
    # the observation noise follows the estimator the shards' acceleration was made with (read only when used)
    kinematics = KinematicsConfig()
    if cfg.observation_noise_m > 0:
        kinematics = kinematics_of(f"{shards}: manifest pipeline", dict(dataset.manifest.pipeline.config))
    local_batch = ranks.local_batch(cfg.batch_size)  # after a resume: the checkpoint's global batch
    train_stream = ShardStream(
        shards,
        local_batch,
        Selection.TRAIN,
        shuffle=True,
        seed=cfg.seed,
        bev=bev,
        scene_filter=SceneFilter(held, keep_listed=False),
        shuffle_buffer=cfg.shuffle_buffer,
        drop_last=False,  # every rank's short last batch is trained on: the ranks together cover the selection
        cache_bytes=cfg.cache_mb << 20,
        verify=verify,
        bev_cache_bytes=cfg.bev_cache_mb << 20,  # lossless; bev_augment works on the rendered batch after it
    )
    val_stream: ShardStream | None = None
    if val_shards or held:
        val_stream = ShardStream(
            val_shards or shards,
            max(cfg.batch_size, 128),
            Selection.EVAL,
            bev=bev,
            scene_filter=SceneFilter(held, keep_listed=True),
            verify=verify,
            across_ranks=False,  # rank 0 validates on every held-out row
        )

    # --- model (anchors / trajectory sets come from the training futures)
    trajectory_set: Tensor | None = None
    if state is None and cfg.model.kind in (ModelKind.MULTIPATH, ModelKind.COVERNET):
        futures, speeds = training_futures(
            ShardStream(
                shards,
                4096,
                Selection.TRAIN,
                scene_filter=train_stream.scene_filter,
                verify=verify,
                across_ranks=False,
            ),
            cfg.anchor_samples,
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
    ranks.broadcast_module(model)  # identical starting point on every rank
    loss_step = _LossStep(model)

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
            schema_name=dataset.manifest.schema.name,
            schema_version=dataset.manifest.schema.version,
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
    steps_per_epoch = max(1, math.ceil(train_rows / cfg.batch_size))  # the App. B.1 count, hold-out excluded
    total_steps = cfg.max_steps or cfg.epochs * steps_per_epoch

    def learning_rate(at_step: int) -> float:
        if not cfg.cosine_decay:
            return cfg.lr
        progress = min(at_step / max(total_steps, 1), 1.0)
        return cfg.lr * (cfg.min_lr_ratio + (1.0 - cfg.min_lr_ratio) * 0.5 * (1.0 + math.cos(math.pi * progress)))

    loader = make_loader(train_stream, cfg.num_workers)
    params = trainable_parameters(model)
    trained_rows: list[tuple[str, str]] | None = [] if os.environ.get(DEBUG_DIR_ENV) else None
    local_batches = 0
    stop = False
    recent: list[float] = []
    noise_rng = torch.Generator().manual_seed(cfg.seed * 1_000_003 + step)  # augmentation draws, resumable by step
    while epoch < cfg.epochs and not stop:
        train_stream.set_epoch(epoch)
        bar = ProgressBar(steps_per_epoch, enabled=progress and rank == 0, label=f"epoch {epoch + 1}/{cfg.epochs} ")
        model.train()
        batches = iter(loader)
        while True:
            batch = next(batches, None)
            if batch is None and not distributed:
                break
            for group in optimizer.param_groups:  # a function of the step, so resuming needs no scheduler state
                group["lr"] = learning_rate(step)
            optimizer.zero_grad(set_to_none=True)
            rows, loss_value = 0, 0.0
            if batch is not None:  # a rank out of data still joins the step's reduction, with 0 rows
                batch = observation_noise(
                    batch, cfg.observation_noise_m, noise_rng, kinematics.acceleration_fit_s, kinematics.window_s
                )
                batch = acceleration_noise(batch, cfg.acceleration_noise_mps2, noise_rng)
                if bev is not None:  # the BEV baselines' raster (no draws when the three probabilities are 0)
                    batch = bev_augment(
                        batch, cfg.bev_group_dropout, cfg.bev_lane_dilation, cfg.bev_neighbor_drop, noise_rng
                    )
                loss = loss_step(batch.to(device))
                loss.backward()
                rows, loss_value = len(batch), float(loss.detach())
            rows, loss_value = ranks.reduce_step(params, rows, loss_value)
            if rows and not math.isfinite(loss_value):  # the reduced loss: every rank stops at the same step
                raise NonFiniteLossError(
                    f"{shards}: step {step + 1} (epoch {epoch + 1}): the loss is not finite ({loss_value} on rank "
                    f"{rank}); training stopped (the last checkpoint, if any, is kept)"
                )
            if rows == 0:  # every rank is out of data: the epoch ends on all of them at the same step
                break
            if trained_rows is not None and batch is not None:
                trained_rows.extend(zip(batch.sample_id, batch.actor_id, strict=True))
                local_batches += 1
            if cfg.grad_clip > 0:
                torch.nn.utils.clip_grad_norm_(model.parameters(), cfg.grad_clip)
            optimizer.step()
            step += 1
            recent.append(loss_value)
            bar.update(rows, f"loss {np.mean(recent[-20:]):.3f}")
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
    ranks.barrier()
    if trained_rows is not None:
        write_debug_dump(ranks, model, trained_rows, step, local_batches)
    return metrics
