"""Evaluation: predictions over a stream, the App. C metrics, nuScenes submissions and rendered examples."""

from __future__ import annotations

import json
import logging
import os
from collections.abc import Iterator
from pathlib import Path
from typing import Any

import numpy as np
import torch

from goalnet_data.geometry.transforms import world_from_actor
from goalnet_data.render import map_contexts, render_rows
from goalnet_model.batch import Batch, batch_from_arrow
from goalnet_model.loader import ShardStream
from goalnet_model.metrics import MetricAccumulator, actor_metrics, rank_modes
from goalnet_model.predictor import Prediction, Predictor

log = logging.getLogger(__name__)

MAX_SUBMISSION_MODES = 25
"""nuscenes-devkit ``MAX_NUMBER_OF_MODES``."""


@torch.no_grad()
def predict_stream(model: Predictor, stream: ShardStream, device: torch.device) -> Iterator[tuple[Batch, Prediction]]:
    """(batch, CPU prediction) pairs over a stream, in eval mode (restores the previous mode)."""
    was_training = model.training
    model.eval()
    try:
        for batch in stream:
            yield batch, model.predict(batch.to(device)).detach_cpu()
    finally:
        model.train(was_training)


def evaluate(model: Predictor, stream: ShardStream, device: torch.device) -> dict[str, Any]:
    """Metric summary (``{"all": ..., "turning": ...}``, see :mod:`goalnet_model.metrics`) over a stream."""
    return accumulate_metrics(model, stream, device).summary()


def accumulate_metrics(model: Predictor, stream: ShardStream, device: torch.device) -> MetricAccumulator:
    """Every actor's metrics over a stream (:class:`~goalnet_model.metrics.MetricAccumulator`)."""
    acc = MetricAccumulator()
    for batch, pred in predict_stream(model, stream, device):
        acc.add(
            actor_metrics(
                pred.trajectories.double().numpy(),
                pred.probabilities.double().numpy(),
                pred.mode_valid.numpy(),
                batch.future_xy.double().numpy(),
            )
        )
    return acc


def top_modes(
    pred: Prediction, max_modes: int
) -> tuple[np.ndarray[Any, Any], np.ndarray[Any, Any], np.ndarray[Any, Any]]:
    """The ``max_modes`` most probable valid modes: (B, M, T, 2) trajectories, (B, M) probabilities, (B, M) valid."""
    probs = pred.probabilities.double().numpy()
    valid = pred.mode_valid.numpy()
    order = rank_modes(probs, valid)[:, :max_modes]  # (B, M)
    traj = np.take_along_axis(pred.trajectories.double().numpy(), order[..., None, None], axis=1)
    return traj, np.take_along_axis(probs, order, axis=1), np.take_along_axis(valid, order, axis=1)


def write_nuscenes_submission(
    model: Predictor, stream: ShardStream, device: torch.device, path: Path, max_modes: int = MAX_SUBMISSION_MODES
) -> int:
    """Write nuScenes prediction-challenge JSON (notes §4.3): one entry per row, global frame, <= 25 modes.

    Each entry is ``{"instance", "sample", "prediction": (M, 12, 2), "probabilities": (M,)}`` with the modes in
    descending probability. Probabilities are the model's, restricted to the kept modes (not renormalised:
    the devkit only ranks them).

    Returns:
        Number of entries written.
    """
    if not 1 <= max_modes <= MAX_SUBMISSION_MODES:
        raise ValueError(f"max_modes must be in 1..{MAX_SUBMISSION_MODES}, got {max_modes}")
    entries: list[dict[str, Any]] = []
    for batch, pred in predict_stream(model, stream, device):
        traj, probs, valid = top_modes(pred, max_modes)
        pose = batch.world_from_actor.numpy()  # (B, 3)
        b, m, t = traj.shape[:3]
        world = world_from_actor(traj.reshape(b, m * t, 2), pose).reshape(b, m, t, 2)
        for i in range(b):  # JSON output is per entry by nature
            keep = valid[i]
            entries.append(
                {
                    "instance": batch.actor_id[i],
                    "sample": batch.sample_id[i],
                    "prediction": world[i, keep].tolist(),
                    "probabilities": probs[i, keep].tolist(),
                }
            )
    path.parent.mkdir(parents=True, exist_ok=True)
    tmp = path.with_name(path.name + ".tmp")
    tmp.write_text(json.dumps(entries))
    os.replace(tmp, path)
    log.info("wrote %d predictions to %s", len(entries), path)
    return len(entries)


def render_predictions(
    model: Predictor, stream: ShardStream, device: torch.device, out_dir: Path, count: int, max_modes: int = 6
) -> list[Path]:
    """Draw the first ``count`` rows of a stream with their top predictions over the goal paths (Fig. 6 style)."""
    written: list[Path] = []
    was_training = model.training
    model.eval()
    try:
        for table in stream.iter_tables():
            batch = batch_from_arrow(table, stream.bev)
            with torch.no_grad():
                pred = model.predict(batch.to(device)).detach_cpu()
            traj, probs, valid = top_modes(pred, max_modes)
            rows = table.to_pylist()
            contexts = map_contexts(table)  # the lanes and drivable area under each row (None: the shard has none)
            for i, row in enumerate(rows):
                if len(written) >= count:
                    return written
                name = f"{row['scene_id']}_{row['sample_id']}_{row['actor_id']}.png".replace("/", "-")
                path = out_dir / name
                render_rows(
                    [row],
                    path,
                    predictions=[(traj[i, valid[i]], probs[i, valid[i]])],
                    contexts=None if contexts is None else [contexts[i]],
                )
                written.append(path)
    finally:
        model.train(was_training)
    return written
