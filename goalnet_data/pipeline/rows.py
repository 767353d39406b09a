"""FrameFeatures -> shard rows (one Arrow record batch per frame), in the actor frame."""

from __future__ import annotations

from collections.abc import Sequence

import numpy as np
import pyarrow as pa
from numpy.typing import NDArray

from goalnet_data.config import MapContextConfig
from goalnet_data.features import FrameFeatures
from goalnet_data.geometry.transforms import actor_from_world, wrap_angle
from goalnet_data.goals import GoalPaths
from goalnet_data.map_context import MapContextBuilder, quantize
from goalnet_data.scene.categories import AgentCategory
from goalnet_data.scene.scene import Scene
from goalnet_data.shards import schema as S
from goalnet_data.shards.tensors import (
    bool_array,
    fixed_tensor,
    numeric_array,
    ragged_tensor,
    string_array,
)

_F32 = pa.float32()


def _rotate(vec: NDArray[np.float64], yaw: NDArray[np.float64]) -> NDArray[np.float64]:
    """World vectors (A, 2) into the actor frame of headings (A,)."""
    c, s = np.cos(yaw), np.sin(yaw)
    return np.stack([c * vec[:, 0] + s * vec[:, 1], -s * vec[:, 0] + c * vec[:, 1]], axis=-1)


def _goal_lane_ids(goals: GoalPaths, scene: Scene) -> pa.Array:
    """``list<string>`` of each goal path's lane ids: ``string_lists`` of ``lane_ids_of`` without a list per path.

    The lists' offsets are the paths' lane CSR offsets rebased to 0, so the array is the one ``string_lists``
    makes from the per-path lists (tested).
    """
    offsets = goals.lane_offsets - goals.lane_offsets[0]
    ids = scene.lanes.lane_ids
    flat = [ids[i] for i in goals.lane_index[goals.lane_offsets[0] : goals.lane_offsets[-1]].tolist()]
    return pa.ListArray.from_arrays(numeric_array(offsets, pa.int32()), string_array(flat))


_MAP_FIELDS = ("lanes", "stop_lines", "traffic_lights", "crosswalks", "drivable_areas")
"""The Scene fields a :class:`MapContextBuilder` is made from (its constructor reads nothing else)."""

_BUILDERS: list[tuple[tuple[object, ...], MapContextConfig, MapContextBuilder]] = []
"""Recent prepared maps, newest last: a build calls :func:`feature_rows` many times per scene, and the scenes of
one map share its objects (the sources cache a map), so its lanes are resampled once per process, not per scene."""

_MAX_BUILDERS = 4


def map_context_builder(scene: Scene, config: MapContextConfig) -> MapContextBuilder:
    """The :class:`MapContextBuilder` of ``scene``'s map, reused while the same map objects come back.

    Reuse is by identity of every map field (``_MAP_FIELDS``) and an equal config, so a reused builder is the
    one the constructor would make for this scene; the cache holds those objects, so their ids stay unique.
    """
    key = tuple(getattr(scene, name) for name in _MAP_FIELDS)
    for i, (k, cfg, builder) in enumerate(_BUILDERS):
        if cfg == config and all(a is b for a, b in zip(k, key, strict=True)):
            _BUILDERS.append(_BUILDERS.pop(i))
            return builder
    builder = MapContextBuilder(scene, config)
    _BUILDERS.append((key, config, builder))
    del _BUILDERS[:-_MAX_BUILDERS]
    return builder


def feature_rows(
    scene: Scene,
    features: FrameFeatures,
    sample_ids: Sequence[str],
    split: str,
    parked: NDArray[np.bool_],
) -> pa.RecordBatch:
    """Shard rows for every (frame, agent) row of ``features``.

    Args:
        scene: the scene the features come from.
        features: :func:`goalnet_data.features.compute_features` output.
        sample_ids: (A,) sample id of each row.
        split: split name written into each row.
        parked: (A,) parked flag of each row.

    Returns:
        A record batch with :data:`goalnet_data.shards.schema.COLUMNS`.
    """
    f = features
    tracks = scene.tracks
    n = len(f.agents)
    st = f.states
    pose = np.stack([st.xy[:, 0], st.xy[:, 1], st.yaw], axis=-1)  # (A, 3)
    g = f.goals
    path_pose = pose[g.actor]
    nb = f.neighbors
    nb_xy = np.where(nb.valid[..., None], actor_from_world(nb.xy, pose), 0.0)
    nb_yaw = np.where(nb.valid, wrap_angle(nb.yaw - st.yaw[:, None]), 0.0)
    fut_ok = f.future_valid
    last = f.future_xy[:, -1] - st.xy
    displacement = np.where(fut_ok[:, -1], np.hypot(last[:, 0], last[:, 1]), 0.0)
    lane_ids = _goal_lane_ids(g, scene)
    names = [AgentCategory(int(c)).name for c in tracks.category[f.agents]]
    po = g.path_offsets
    nb_hist = actor_from_world(f.neighbors_history_xy.reshape(n, -1, 2), pose).reshape(f.neighbors_history_xy.shape)
    nb_past_ok = f.neighbors_history_valid[:, :, :-1]
    nb_past = np.where(nb_past_ok[..., None], nb_hist[:, :, :-1] - nb_xy[:, :, None], 0.0)
    columns: dict[str, pa.Array] = {
        "scene_id": string_array([scene.scene_id] * n),
        "sample_id": string_array(list(sample_ids)),
        "actor_id": string_array([str(i) for i in tracks.ids[f.agents].tolist()]),
        "timestamp_us": numeric_array(np.asarray(f.timestamps_us, dtype=np.int64), pa.int64()),
        "map_name": string_array([scene.map_name] * n),
        "split": string_array([split] * n),
        "frame_index": numeric_array(np.asarray(f.frames, dtype=np.int32), pa.int32()),
        "world_from_actor": fixed_tensor(pose, pa.float64()),
        "category": numeric_array(tracks.category[f.agents].astype(np.int8), pa.int8()),
        "category_name": string_array(names),
        "length_m": numeric_array(st.length.astype(np.float32), _F32),
        "width_m": numeric_array(st.width.astype(np.float32), _F32),
        "speed_mps": numeric_array(st.speed.astype(np.float32), _F32),
        "velocity_xy": fixed_tensor(_rotate(st.velocity, st.yaw).astype(np.float32), _F32),
        "acceleration_xy": fixed_tensor(_rotate(st.acceleration, st.yaw).astype(np.float32), _F32),
        "yaw_rate_rps": numeric_array(st.yaw_rate.astype(np.float32), _F32),
        "velocity_valid": bool_array(st.velocity_valid),
        "acceleration_valid": bool_array(st.acceleration_valid),
        "history_xy": fixed_tensor(
            np.where(f.history_valid[..., None], actor_from_world(f.history_xy, pose), 0.0).astype(np.float32), _F32
        ),
        "history_valid": fixed_tensor(f.history_valid, pa.bool_()),
        "future_xy": fixed_tensor(
            np.where(fut_ok[..., None], actor_from_world(f.future_xy, pose), 0.0).astype(np.float32), _F32
        ),
        "future_valid": fixed_tensor(fut_ok, pa.bool_()),
        "rollout_xy": fixed_tensor(actor_from_world(f.rollout_xy, pose).astype(np.float32), _F32),
        "neighbors_xy": fixed_tensor(nb_xy.astype(np.float32), _F32),
        "neighbors_yaw": fixed_tensor(nb_yaw.astype(np.float32), _F32),
        "neighbors_size": fixed_tensor(np.stack([nb.length, nb.width], axis=-1).astype(np.float32), _F32),
        "neighbors_speed": fixed_tensor(nb.speed.astype(np.float32), _F32),
        "neighbors_valid": fixed_tensor(nb.valid, pa.bool_()),
        "neighbors_past_xy": fixed_tensor(quantize(nb_past, f.map_context), _F32),
        "neighbors_past_valid": fixed_tensor(nb_past_ok, pa.bool_()),
        "num_goals": numeric_array(np.diff(po).astype(np.int32), pa.int32()),
        "goals_capped": bool_array(np.asarray(g.capped, dtype=bool)),
        "goal_paths_xy": ragged_tensor(actor_from_world(g.points, path_pose).astype(np.float32), po, _F32),
        "goal_paths_valid": ragged_tensor(g.valid, po, pa.bool_()),
        "goal_path_length_m": ragged_tensor(g.length_m.astype(np.float32), po, _F32),
        "goal_lane_ids": pa.ListArray.from_arrays(numeric_array(po.astype(np.int32), pa.int32()), lane_ids),
        "goal_rasters": ragged_tensor(f.rasters, po, _F32),
        "goal_rollouts_ac": ragged_tensor(f.rollout_ac.astype(np.float32), po, _F32),
        "future_ac": ragged_tensor(f.future_ac.astype(np.float32), po, _F32),
        "goal_max_cross_track_m": ragged_tensor(f.labels.max_cross_track_m.astype(np.float32), po, _F32),
        "goal_followed": ragged_tensor(f.labels.followed, po, pa.bool_()),
        "target_probs": ragged_tensor(f.labels.target_probs.astype(np.float32), f.labels.target_offsets, _F32),
        "is_parked": bool_array(np.asarray(parked, dtype=bool)),
        "has_full_future": bool_array(np.asarray(fut_ok.all(axis=1), dtype=bool)),
        "future_displacement_m": numeric_array(displacement.astype(np.float32), _F32),
        "label_valid": bool_array(f.labels.label_valid),
    }
    columns.update(map_context_builder(scene, f.map_context).columns(pose, f.timestamps_us))
    schema = S.arrow_schema()
    return pa.RecordBatch.from_arrays([columns[c.name] for c in S.COLUMNS], schema=schema)


def empty_batch() -> pa.RecordBatch:
    """A batch with no rows and the shard schema."""
    schema = S.arrow_schema()
    return pa.RecordBatch.from_arrays([pa.array([], type=c.type) for c in S.COLUMNS], schema=schema)


def concat(batches: Sequence[pa.RecordBatch]) -> pa.Table:
    """Batches -> one table with the shard schema."""
    if not batches:
        return pa.Table.from_batches([empty_batch()])
    return pa.Table.from_batches(list(batches))
