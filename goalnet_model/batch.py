"""Shard rows -> padded torch tensors, a whole record batch at a time (no Python loop over rows).

Per-goal columns are ragged (N goals per row). :func:`batch_from_arrow` pads them to the batch's largest N
with index arithmetic on the Arrow offsets and marks real goals in ``goal_mask``. Everything is in the actor
frame (+x along the heading, +y left) unless a field says path frame ``[along, cross]``.
"""

from __future__ import annotations

import dataclasses
from typing import Any

import numpy as np
import pyarrow as pa
import torch
from numpy.typing import NDArray
from torch import Tensor

from goalnet_data.shards import schema as S
from goalnet_data.shards.tensors import ragged_to_numpy, to_numpy
from goalnet_model.bev import MAP_BEV_COLUMNS, bev_rasters, map_bev_rasters
from goalnet_model.config import BevConfig

STATE_FEATURES = 10
"""Width of :attr:`Batch.state`: velocity (2), acceleration (2), speed, yaw rate, length, width, two valid flags."""


@dataclasses.dataclass
class Batch:
    """B actors with up to N goals each (struct of arrays; N >= 1, padded goals have ``goal_mask`` False).

    Attributes:
        history_xy: (B, H, 2) past positions at 2 Hz, oldest first, current last; 0 where invalid.
        history_valid: (B, H) bool.
        state: (B, STATE_FEATURES) float32, see :data:`STATE_FEATURES` (raw units: m/s, m/s^2, rad/s, m).
        category: (B,) int64 ``AgentCategory`` value.
        speed_mps: (B,) speed.
        yaw_rate_rps: (B,) yaw rate.
        rollout_xy: (B, T, 2) kinematic rollout.
        future_xy: (B, T, 2) ground truth.
        future_valid: (B, T) bool.
        goal_paths_xy: (B, N, L, 2) goal paths.
        goal_paths_valid: (B, N, L) bool, a prefix per path.
        goal_rasters: (B, N, C, L, W) path rasters.
        goal_rollouts_ac: (B, N, T, 2) rollout in each path frame.
        future_ac: (B, N, T, 2) ground truth in each path frame.
        goal_mask: (B, N) bool, a real goal.
        target_goal: (B, N) target spatial probability of each goal (0 for padding).
        target_free: (B,) target probability of the goal-free mode.
        world_from_actor: (B, 3) float64 actor pose ``[x, y, yaw]`` in the world.
        bev: (B, C, P, P) actor-centric raster for the baselines (C = ``BevConfig.channels``), or None when not
            asked for.
        scene_id: B scene ids.
        sample_id: B sample ids (nuScenes sample token).
        actor_id: B actor ids (nuScenes instance token).
    """

    history_xy: Tensor
    history_valid: Tensor
    state: Tensor
    category: Tensor
    speed_mps: Tensor
    yaw_rate_rps: Tensor
    rollout_xy: Tensor
    future_xy: Tensor
    future_valid: Tensor
    goal_paths_xy: Tensor
    goal_paths_valid: Tensor
    goal_rasters: Tensor
    goal_rollouts_ac: Tensor
    future_ac: Tensor
    goal_mask: Tensor
    target_goal: Tensor
    target_free: Tensor
    world_from_actor: Tensor
    bev: Tensor | None
    scene_id: list[str]
    sample_id: list[str]
    actor_id: list[str]

    def __len__(self) -> int:
        return int(self.history_xy.shape[0])

    def to(self, device: torch.device | str) -> Batch:
        """A copy with every tensor on ``device``."""
        out: dict[str, Any] = {}
        for f in dataclasses.fields(self):
            v = getattr(self, f.name)
            out[f.name] = v.to(device, non_blocking=True) if isinstance(v, Tensor) else v
        return Batch(**out)


BATCH_COLUMNS: tuple[str, ...] = (
    "num_goals",
    "history_xy",
    "history_valid",
    "velocity_xy",
    "acceleration_xy",
    "speed_mps",
    "yaw_rate_rps",
    "length_m",
    "width_m",
    "velocity_valid",
    "acceleration_valid",
    "future_valid",
    "future_xy",
    "goal_paths_xy",
    "goal_paths_valid",
    "target_probs",
    "category",
    "rollout_xy",
    "goal_rasters",
    "goal_rollouts_ac",
    "future_ac",
    "world_from_actor",
    "scene_id",
    "sample_id",
    "actor_id",
)
"""Every column :func:`batch_from_arrow` reads without a BEV raster."""

_GOAL_PATH_BEV_COLUMNS = ("neighbors_xy", "neighbors_yaw", "neighbors_size", "neighbors_speed", "neighbors_valid")


def batch_columns(bev: BevConfig | None = None) -> tuple[str, ...]:
    """The columns :func:`batch_from_arrow` reads with this BEV setting, in a fixed order (no duplicates)."""
    extra = () if bev is None else MAP_BEV_COLUMNS if bev.map_context else _GOAL_PATH_BEV_COLUMNS
    return tuple(dict.fromkeys((*BATCH_COLUMNS, *extra)))


def _pad_ragged(values: NDArray[Any], offsets: NDArray[np.int64], n_max: int) -> NDArray[Any]:
    """(P, *shape) values split by (R + 1,) offsets -> (R, n_max, *shape), zero padded."""
    rows = len(offsets) - 1
    counts = np.diff(offsets)
    out = np.zeros((rows, n_max, *values.shape[1:]), dtype=values.dtype)
    row = np.repeat(np.arange(rows), counts)  # (P,)
    pos = np.arange(len(values)) - offsets[row]  # (P,)
    out[row, pos] = values
    return out


def _col(table: pa.Table | pa.RecordBatch, name: str) -> Any:
    return table.column(name)


def render_bev(bev: BevConfig, table: pa.Table) -> NDArray[np.float32]:
    """The (B, C, P, P) BEV raster :func:`batch_from_arrow` draws for these rows (either kind of raster)."""
    if bev.map_context:
        return map_bev_rasters(bev, table)
    batch = batch_from_arrow(table, bev)
    assert batch.bev is not None
    out: NDArray[np.float32] = batch.bev.numpy()
    return out


def batch_from_arrow(
    table: pa.Table | pa.RecordBatch, bev: BevConfig | None = None, bev_image: NDArray[np.float32] | None = None
) -> Batch:
    """Convert shard rows to a :class:`Batch`.

    Args:
        table: rows with the shard schema's columns (any subset of rows).
        bev: when given, also rasterize the baselines' BEV image.
        bev_image: with ``bev``, the (B, C, P, P) float32 raster of these rows already drawn (e.g. decoded from
            :class:`~goalnet_model.bev_cache.BevCache`), used instead of drawing it.

    Returns:
        The batch (CPU tensors).
    """
    if isinstance(table, pa.RecordBatch):
        table = pa.Table.from_batches([table])
    table = table.combine_chunks()
    rows = table.num_rows

    def fixed(name: str, shape: tuple[int, ...]) -> NDArray[Any]:
        return to_numpy(_col(table, name), shape)

    def scalar(name: str) -> NDArray[Any]:
        return np.asarray(_col(table, name).to_numpy(zero_copy_only=False))

    counts = scalar("num_goals").astype(np.int64)
    n_max = max(1, int(counts.max())) if rows else 1
    T, L, H = S.FUTURE_STEPS, S.GOAL_POINTS, S.HISTORY_POINTS

    def ragged(name: str, shape: tuple[int, ...]) -> NDArray[Any]:
        values, offsets = ragged_to_numpy(_col(table, name), shape)
        if not np.array_equal(np.diff(offsets), counts):
            raise ValueError(f"column {name}: goal counts do not match num_goals")
        return _pad_ragged(np.asarray(values), offsets, n_max)

    history_xy = fixed("history_xy", (H, 2)).astype(np.float32)
    history_valid = fixed("history_valid", (H,)).astype(bool)
    history_xy = np.where(history_valid[..., None], history_xy, 0.0).astype(np.float32)
    velocity = fixed("velocity_xy", (2,)).astype(np.float32)
    accel = fixed("acceleration_xy", (2,)).astype(np.float32)
    state = np.concatenate(
        [
            velocity,
            accel,
            np.stack(
                [
                    scalar("speed_mps"),
                    scalar("yaw_rate_rps"),
                    scalar("length_m"),
                    scalar("width_m"),
                    scalar("velocity_valid"),
                    scalar("acceleration_valid"),
                ],
                axis=-1,
            ).astype(np.float32),
        ],
        axis=-1,
    )  # (B, STATE_FEATURES)
    state = np.nan_to_num(state, nan=0.0, posinf=0.0, neginf=0.0)
    future_valid = fixed("future_valid", (T,)).astype(bool)
    future_xy = np.where(future_valid[..., None], fixed("future_xy", (T, 2)), 0.0).astype(np.float32)
    # ragged() returns a fresh padded array: converting it in place (copy=False) saves a copy of the largest columns
    paths_xy = ragged("goal_paths_xy", (L, 2)).astype(np.float32, copy=False)  # (B, N, L, 2)
    paths_valid = ragged("goal_paths_valid", (L,)).astype(bool, copy=False)  # (B, N, L)
    probs_values, probs_offsets = ragged_to_numpy(_col(table, "target_probs"), ())
    if not np.array_equal(np.diff(probs_offsets), counts + 1):
        raise ValueError("column target_probs: expected num_goals + 1 entries per row")
    probs = _pad_ragged(np.asarray(probs_values, dtype=np.float32), probs_offsets, n_max + 1)  # (B, N + 1)
    target_free = np.asarray(probs_values, dtype=np.float32)[probs_offsets[1:] - 1]  # (B,) the last entry
    goal_mask = np.arange(n_max)[None, :] < counts[:, None]  # (B, N)
    target_goal = np.where(goal_mask, probs[:, :n_max], 0.0).astype(np.float32)  # (B, N)

    rollouts_ac = ragged("goal_rollouts_ac", (T, 2)).astype(np.float32, copy=False)

    image: Tensor | None = None
    if bev is not None and bev_image is not None:
        expected = (rows, bev.channels, bev.size_px, bev.size_px)
        if bev_image.shape != expected or bev_image.dtype != np.float32:
            raise ValueError(f"bev_image: expected {expected} float32, got {bev_image.shape} {bev_image.dtype}")
        image = torch.from_numpy(bev_image)
    elif bev is not None and bev.map_context:
        image = torch.from_numpy(map_bev_rasters(bev, table))
    elif bev is not None:
        image = torch.from_numpy(
            bev_rasters(
                bev,
                paths_xy,
                paths_valid & goal_mask[..., None],
                history_xy,
                history_valid,
                scalar("length_m").astype(np.float32),
                scalar("width_m").astype(np.float32),
                fixed("neighbors_xy", (S.NEIGHBORS, 2)),
                fixed("neighbors_yaw", (S.NEIGHBORS,)),
                fixed("neighbors_size", (S.NEIGHBORS, 2)),
                fixed("neighbors_speed", (S.NEIGHBORS,)),
                fixed("neighbors_valid", (S.NEIGHBORS,)).astype(bool),
            )
        )

    def t(a: NDArray[Any]) -> Tensor:
        return torch.from_numpy(np.ascontiguousarray(a))

    return Batch(
        history_xy=t(history_xy),
        history_valid=t(history_valid),
        state=t(state.astype(np.float32)),
        category=t(scalar("category").astype(np.int64)),
        speed_mps=t(np.nan_to_num(scalar("speed_mps").astype(np.float32))),
        yaw_rate_rps=t(np.nan_to_num(scalar("yaw_rate_rps").astype(np.float32))),
        rollout_xy=t(np.nan_to_num(fixed("rollout_xy", (T, 2)).astype(np.float32))),
        future_xy=t(future_xy),
        future_valid=t(future_valid),
        goal_paths_xy=t(paths_xy),
        goal_paths_valid=t(paths_valid),
        goal_rasters=t(ragged("goal_rasters", S.RASTER_SHAPE).astype(np.float32, copy=False)),
        goal_rollouts_ac=t(np.nan_to_num(rollouts_ac, copy=False)),
        future_ac=t(ragged("future_ac", (T, 2)).astype(np.float32, copy=False)),
        goal_mask=t(goal_mask),
        target_goal=t(target_goal),
        target_free=t(target_free),
        world_from_actor=t(fixed("world_from_actor", (3,)).astype(np.float64)),
        bev=image,
        scene_id=[str(s) for s in _col(table, "scene_id").to_pylist()],
        sample_id=[str(s) for s in _col(table, "sample_id").to_pylist()],
        actor_id=[str(s) for s in _col(table, "actor_id").to_pylist()],
    )
