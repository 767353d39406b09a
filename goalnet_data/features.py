"""Per-actor features of one frame: goals, rollout, path-frame future, auto-labels and rasters.

:func:`compute_frame_features` is the single entry point every source and the shard writer use. It works on
all target actors of a frame at once, so that the projections of every goal path run as one batched numpy
call.
"""

from __future__ import annotations

import dataclasses

import numpy as np
from numpy.typing import ArrayLike, NDArray

from goalnet_data.config import FeatureConfig, MapContextConfig
from goalnet_data.geometry.frenet import path_from_world, path_from_world_masked, prepare_paths
from goalnet_data.goals import GoalPaths, GoalStats, propose_goals
from goalnet_data.kinematics import AgentStates, estimate_states
from goalnet_data.labels import PathLabels, auto_label
from goalnet_data.raster import Neighbors, SceneControls, path_rasters
from goalnet_data.rollout import kinematic_rollout
from goalnet_data.samples import future_window, history_window
from goalnet_data.scene.scene import Scene

Array = NDArray[np.float64]
IntArray = NDArray[np.int64]


@dataclasses.dataclass(frozen=True)
class FrameFeatures:
    """Features of A (frame, agent) rows, sorted by frame; P goal paths in total (see :class:`GoalPaths`).

    Attributes:
        frames: (A,) frame index of each row.
        timestamps_us: (A,) frame time of each row.
        agents: (A,) indices of the target actors in the scene's tracks.
        states: (A,) :class:`AgentStates` of the targets.
        history_xy: (A, H + 1, 2) world positions, oldest first, the current one last.
        history_valid: (A, H + 1).
        future_xy: (A, F, 2) world ground-truth future.
        future_valid: (A, F).
        rollout_xy: (A, R, 2) world kinematic rollout.
        goals: :class:`GoalPaths` (world frame).
        rollout_ac: (P, R, 2) rollout in each path's frame [along, cross] (the edge feature), end segments extended.
        future_ac: (P, F, 2) ground-truth future in each path's frame (zeros where invalid), end segments
            extended: equal to the paper's operator inside the path, invertible past its ends.
        labels: :class:`PathLabels`.
        rasters: (P, 8, 80, 4) float32.
        neighbors: :class:`Neighbors`, the closest other actors drawn in the rasters.
        goal_stats: goal-proposal counters of this frame.
        neighbors_history_xy: (A, K, H + 1, 2) the neighbours' world positions over the history window.
        neighbors_history_valid: (A, K, H + 1), False in unfilled neighbour slots.
        map_context: the window of the rows' map context (:mod:`goalnet_data.map_context`, filled by the
            row builder from the scene).
    """

    frames: IntArray
    timestamps_us: NDArray[np.int64]
    agents: IntArray
    states: AgentStates
    history_xy: Array
    history_valid: NDArray[np.bool_]
    future_xy: Array
    future_valid: NDArray[np.bool_]
    rollout_xy: Array
    goals: GoalPaths
    rollout_ac: Array
    future_ac: Array
    labels: PathLabels
    rasters: NDArray[np.float32]
    neighbors: Neighbors
    goal_stats: GoalStats
    neighbors_history_xy: Array
    neighbors_history_valid: NDArray[np.bool_]
    map_context: MapContextConfig


def _subset(states: AgentStates, idx: IntArray) -> AgentStates:
    return AgentStates(**{f.name: getattr(states, f.name)[idx] for f in dataclasses.fields(AgentStates)})


def closest_neighbor_indices(states: AgentStates, targets: IntArray, k: int) -> tuple[IntArray, NDArray[np.bool_]]:
    """Agent indices (A', k) of the k actors closest to each target (box centres), and which slots are filled."""
    n_t = len(targets)
    cand = np.flatnonzero(states.valid)
    out_idx = np.zeros((n_t, k), dtype=np.int64)
    ok = np.zeros((n_t, k), dtype=bool)
    if k > 0 and len(cand) > 1 and n_t:
        d = np.hypot(*(states.xy[targets][:, None, :] - states.xy[cand][None, :, :]).transpose(2, 0, 1))
        d = np.where(cand[None, :] == targets[:, None], np.inf, d)
        kk = min(k, len(cand))
        part = np.argpartition(d, kk - 1, axis=1)[:, :kk] if kk < len(cand) else np.tile(np.arange(len(cand)), (n_t, 1))
        part_d = np.take_along_axis(d, part, axis=1)
        order = np.argsort(part_d, axis=1, kind="stable")
        part, part_d = np.take_along_axis(part, order, axis=1), np.take_along_axis(part_d, order, axis=1)
        out_idx[:, :kk] = cand[part]
        ok[:, :kk] = np.isfinite(part_d)
    return out_idx, ok


def _neighbors_at(states: AgentStates, out_idx: IntArray, ok: NDArray[np.bool_]) -> Neighbors:
    return Neighbors(
        xy=np.where(ok[..., None], states.xy[out_idx], 0.0),
        yaw=np.where(ok, states.yaw[out_idx], 0.0),
        speed=np.where(ok, states.speed[out_idx], 0.0),
        length=np.where(ok, states.length[out_idx], 0.0),
        width=np.where(ok, states.width[out_idx], 0.0),
        valid=ok,
    )


def closest_neighbors(states: AgentStates, targets: IntArray, k: int) -> Neighbors:
    """The k actors closest to each target (box centres, current frame), excluding the target itself.

    Args:
        states: states of all A agents of the scene at the frame.
        targets: (A',) target agent indices.
        k: slots per target.

    Returns:
        :class:`Neighbors` with (A', k) arrays; unfilled slots invalid.
    """
    return _neighbors_at(states, *closest_neighbor_indices(states, targets, k))


def _concat_states(parts: list[AgentStates]) -> AgentStates:
    return AgentStates(
        **{f.name: np.concatenate([getattr(p, f.name) for p in parts]) for f in dataclasses.fields(AgentStates)}
    )


def _concat_neighbors(parts: list[Neighbors]) -> Neighbors:
    return Neighbors(
        **{f.name: np.concatenate([getattr(p, f.name) for p in parts]) for f in dataclasses.fields(Neighbors)}
    )


def compute_features(
    scene: Scene,
    frames: ArrayLike,
    agents: ArrayLike,
    config: FeatureConfig | None = None,
    controls: SceneControls | None = None,
) -> FrameFeatures:
    """Compute every per-actor feature of the paper for R (frame, agent) rows of one scene.

    Rows may come from many frames: the projections, labels and rasters of all their goal paths then run as
    single batched calls, which is what makes scenes with few actors per frame fast.

    Args:
        scene: the scene.
        frames: (R,) frame index of each row.
        agents: (R,) agent index of each row; each agent must be valid at its frame.
        config: feature configuration; defaults to the paper's.
        controls: the scene's prepared controls (pass it when calling many times for one scene).

    Returns:
        :class:`FrameFeatures` over the R rows (``frames`` and ``timestamps_us`` per row).
    """
    cfg = config or FeatureConfig()
    tracks = scene.tracks
    row_agent = np.asarray(agents, dtype=np.int64).reshape(-1)
    row_frame = np.broadcast_to(np.asarray(frames, dtype=np.int64).reshape(-1), row_agent.shape).copy()
    if len(row_agent) != len(row_frame):
        raise ValueError(f"compute_features: {len(row_frame)} frames for {len(row_agent)} agents")
    if len(row_agent) and (row_frame.min() < 0 or row_frame.max() >= tracks.num_frames):
        raise ValueError(f"scene {scene.scene_id}: frame index outside [0, {tracks.num_frames})")
    bad = ~tracks.valid[row_agent, row_frame] if len(row_agent) else np.zeros(0, dtype=bool)
    if bad.any():
        k = int(np.argmax(bad))
        raise ValueError(
            f"scene {scene.scene_id}: agent {tracks.ids[row_agent[k]]} is not valid at frame {row_frame[k]}"
        )
    ctrl = controls or SceneControls.build(scene.lanes, scene.stop_lines, scene.traffic_lights)
    timing = cfg.timing
    # per frame: states of everyone (for the targets and their neighbours)
    state_parts: list[AgentStates] = []
    nb_parts: list[Neighbors] = []
    nb_index: list[IntArray] = []
    if (np.diff(row_frame) < 0).any():
        raise ValueError("compute_features: rows must be sorted by frame")
    for fr in np.unique(row_frame).tolist():
        sel = row_agent[row_frame == fr]
        all_states = estimate_states(tracks, fr, cfg.kinematics)
        state_parts.append(_subset(all_states, sel))
        idx, ok = closest_neighbor_indices(all_states, sel, cfg.raster.num_neighbors)
        nb_parts.append(_neighbors_at(all_states, idx, ok))
        nb_index.append(idx)
    if state_parts:
        states, neighbors = _concat_states(state_parts), _concat_neighbors(nb_parts)
    else:
        empty = estimate_states(tracks, 0, cfg.kinematics) if tracks.num_frames else None
        states = _subset(empty, row_agent) if empty is not None else _empty_states()
        neighbors = closest_neighbors(states, row_agent, cfg.raster.num_neighbors)
    ts = tracks.timestamps_us[row_frame] if len(row_frame) else np.zeros(0, np.int64)
    hist_xy, hist_ok = history_window(tracks, row_agent, row_frame, timing)
    fut_xy, fut_ok = future_window(tracks, row_agent, row_frame, timing)
    k_nb = cfg.raster.num_neighbors
    nb_idx = np.concatenate(nb_index) if nb_index else np.zeros((len(row_agent), k_nb), np.int64)
    nb_hist_xy, nb_hist_ok = history_window(tracks, nb_idx.reshape(-1), np.repeat(row_frame, k_nb), timing)
    nb_hist_ok = nb_hist_ok.reshape(len(row_agent), k_nb, -1) & neighbors.valid[..., None]
    nb_hist_xy = np.where(nb_hist_ok[..., None], nb_hist_xy.reshape(len(row_agent), k_nb, -1, 2), 0.0)
    rollout = kinematic_rollout(
        states.xy, states.velocity, states.acceleration, timing.rollout_steps, timing.future_step_s
    )
    goals, stats = propose_goals(scene.lanes, states.xy, states.yaw, cfg.goals)
    n_paths = goals.num_paths
    r, f = timing.rollout_steps, timing.future_steps
    prep = None
    if n_paths:
        pts = np.concatenate([rollout[goals.actor], fut_xy[goals.actor]], axis=1)  # (P, R + F, 2)
        # labels use the paper's operator exactly; the path-frame features and targets extend the end segments,
        # which is the same inside the path and keeps points past its end invertible (fast actors, short paths)
        prep = prepare_paths(goals.points, goals.valid)  # once for both projections and the rasters
        ext = path_from_world(pts, goals.points, goals.valid, extend_ends=True, prepared=prep)
        ac = np.stack([ext.along_m, ext.cross_m], axis=-1)
        rollout_ac = ac[:, :r]
        future_ac = np.where(fut_ok[goals.actor][..., None], ac[:, r:], 0.0)
        # where the extended operator's closest point lies on the path itself it is also the paper's (clamping
        # only makes the end segments farther); only points projecting past an end need the paper's operator
        length = np.where(goals.valid[:, 1:], prep.seg_len, 0.0).sum(axis=1)  # prep.seg_len: hypot of each step
        along_f = ext.along_m[:, r:]
        cross_future = ext.cross_m[:, r:].copy()
        past = (along_f < 0.0) | (along_f > length[:, None])
        if past.any():  # each path's past-the-end points in one projection
            cross_future[past] = path_from_world_masked(
                fut_xy[goals.actor], past, goals.points, goals.valid, prepared=prep
            ).cross_m
    else:
        rollout_ac = np.zeros((0, r, 2))
        future_ac = np.zeros((0, f, 2))
        cross_future = np.zeros((0, f))
    labels = auto_label(cross_future, fut_ok, goals.path_offsets, cfg.labels)
    rasters = path_rasters(goals, neighbors, ctrl, ts, cfg.raster, prepared=prep)
    return FrameFeatures(
        frames=row_frame,
        timestamps_us=ts,
        agents=row_agent,
        states=states,
        history_xy=hist_xy,
        history_valid=hist_ok,
        future_xy=fut_xy,
        future_valid=fut_ok,
        rollout_xy=rollout,
        goals=goals,
        rollout_ac=rollout_ac,
        future_ac=future_ac,
        labels=labels,
        rasters=rasters,
        neighbors=neighbors,
        goal_stats=stats,
        neighbors_history_xy=nb_hist_xy,
        neighbors_history_valid=nb_hist_ok,
        map_context=cfg.map_context,
    )


def _empty_states() -> AgentStates:
    z1, z2 = np.zeros(0), np.zeros((0, 2))
    zb = np.zeros(0, dtype=bool)
    return AgentStates(z2, z1, z2, z2, z1, z1, z1, zb, zb, zb)


def compute_frame_features(
    scene: Scene,
    frame: int,
    agents: ArrayLike,
    config: FeatureConfig | None = None,
    controls: SceneControls | None = None,
) -> FrameFeatures:
    """:func:`compute_features` for A agents at one frame."""
    targets = np.asarray(agents, dtype=np.int64).reshape(-1)
    return compute_features(scene, np.full(len(targets), frame, dtype=np.int64), targets, config, controls)
