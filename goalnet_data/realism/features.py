"""Per-row motion features of a built dataset, from shard columns only (no scene, no map, no torch).

Rows are the *evaluation rows* of App. B.1 (``goalnet_data.shards.selection.Selection.EVAL``, the loaders' rule):
not parked, full 6 s future, labels valid, moved at least 1 m over the future.

Features (units in the names; all in the actor frame of the row, +x along the heading):

- ``speed_mps``: ``speed_mps`` column (backward differences over 0.5 s).
- ``long_accel_mps2``: longitudinal acceleration, ``acceleration_xy[0]`` where ``acceleration_valid``.
- ``yaw_rate_rps``: ``yaw_rate_rps`` where ``velocity_valid``.
- ``displacement_6s_m``: ``future_displacement_m``.
- ``stopped``: 1 where speed < :data:`STOPPED_MPS` (the issue's "share below 0.5 m/s").
- ``stop_duration_s``: lengths of the runs of consecutive stopped rows of one actor, over *all* non-parked rows
  with a speed estimate (``velocity_valid``: an actor's first row has none and stores speed 0, which is not a
  stop) - not only evaluation rows, whose selection would cut the runs; rows more than :data:`MAX_ROW_GAP_US`
  apart break a run. Runs cut by the first or last row of a track are included, so short scenes shorten them.
- ``time_headway_s``: gap to the leader / own speed, for rows at >= :data:`HEADWAY_MIN_SPEED_MPS`. The leader is
  the closest stored neighbour ahead (x > 0) within :data:`LEADER_LATERAL_M` of the heading line, heading within
  :data:`LEADER_YAW_RAD`, at most :data:`LEADER_MAX_M` ahead; the gap is bumper to bumper (both half lengths off).
  Only rows with such a leader contribute.
- ``turning``: 1 where |wrap(yaw_T - yaw_0)| > 10 deg (paper App. D.1). Shards store positions only, so yaw_T is
  the direction of the chord from the last future point back to the latest earlier point (the current position
  included) at least :data:`TURN_CHORD_M` away; yaw_0 = 0 (actor frame). A future that never spans the chord
  length has no measurable end heading and counts as not turning.
- ``lane_change``: 1 where no goal path keeps |cross-track| below :data:`LANE_KEEP_M` over the future, but the
  path the actor is closest to at t + 0.5 s (|c| < :data:`LANE_KEEP_M`) sees a cross-track shift between
  :data:`LANE_CHANGE_MIN_M` and :data:`LANE_CHANGE_MAX_M` by t + 6 s (about one lane width, to either side).
  Rows without goal paths count as no lane change. An approximation: a lane change onto a lane with no goal path
  of its own and a drift off a path look the same.
- ``num_goals``: goal paths per actor (Table 1).
- ``follows_goal``: 1 where any goal path is followed (auto-label of App. A.1).
"""

from __future__ import annotations

import dataclasses
import math

import numpy as np
import pyarrow as pa
from numpy.typing import NDArray

from goalnet_data.shards.dataset import ShardDataset
from goalnet_data.shards.selection import Selection, selection_mask
from goalnet_data.shards.tensors import ragged_to_numpy, to_numpy
from goalnet_data.turning import is_turning

Array = NDArray[np.float64]

STOPPED_MPS = 0.5
MAX_ROW_GAP_US = 750_000
HEADWAY_MIN_SPEED_MPS = 2.0
LEADER_LATERAL_M = 1.5
LEADER_YAW_RAD = math.radians(30.0)
LEADER_MAX_M = 80.0
LANE_KEEP_M = 1.0
LANE_CHANGE_MIN_M = 2.2
LANE_CHANGE_MAX_M = 5.0

FEATURES: tuple[str, ...] = (
    "speed_mps",
    "long_accel_mps2",
    "yaw_rate_rps",
    "displacement_6s_m",
    "stopped",
    "stop_duration_s",
    "time_headway_s",
    "turning",
    "lane_change",
    "num_goals",
    "follows_goal",
)
"""Feature names, in report order."""
BINARY_FEATURES = frozenset({"stopped", "turning", "lane_change", "follows_goal"})
"""Features that are 0/1 per row (reported as shares)."""

COLUMNS: tuple[str, ...] = (
    "scene_id",
    "actor_id",
    "timestamp_us",
    "is_parked",
    "has_full_future",
    "label_valid",
    "future_displacement_m",
    "speed_mps",
    "velocity_valid",
    "acceleration_xy",
    "acceleration_valid",
    "yaw_rate_rps",
    "length_m",
    "future_xy",
    "future_valid",
    "neighbors_xy",
    "neighbors_yaw",
    "neighbors_size",
    "neighbors_valid",
    "num_goals",
    "goal_followed",
    "future_ac",
)
"""The shard columns the features read."""


@dataclasses.dataclass(frozen=True)
class FeatureSamples:
    """Samples of every feature of one dataset.

    Attributes:
        eval_rows: number of evaluation rows.
        rows: number of rows read.
        values: feature name -> (n,) float64 samples (n differs per feature: see the module docstring).
        eval_scene_ids: (eval_rows,) scene of each evaluation row (the order of the per-row features).
    """

    eval_rows: int
    rows: int
    values: dict[str, Array]
    eval_scene_ids: NDArray[np.str_]


def _col(table: pa.Table | pa.RecordBatch, name: str) -> NDArray[np.generic]:
    out: NDArray[np.generic] = np.asarray(table.column(name).to_numpy(zero_copy_only=False))
    return out


def eval_mask(table: pa.Table | pa.RecordBatch) -> NDArray[np.bool_]:
    """(R,) rows of App. B.1's evaluation selection (:mod:`goalnet_data.shards.selection`, the loaders' rule)."""
    out: NDArray[np.bool_] = np.asarray(selection_mask(table, Selection.EVAL).to_numpy(zero_copy_only=False), bool)
    return out


def turning(future_xy: Array, future_valid: NDArray[np.bool_]) -> NDArray[np.bool_]:
    """(R,) App. D.1 on the observed future (:func:`goalnet_data.turning.is_turning`).

    Args:
        future_xy: (R, T, 2) future positions in the actor frame.
        future_valid: (R, T) observed points; the last valid point is the end.
    """
    return is_turning(future_xy, future_valid)


def time_headway(
    speed: Array, length: Array, nb_xy: Array, nb_yaw: Array, nb_size: Array, nb_valid: NDArray[np.bool_]
) -> Array:
    """(R,) time headway to the leader in seconds, NaN where there is none or the actor is slow.

    Args:
        speed: (R,) own speed.
        length: (R,) own length.
        nb_xy: (R, K, 2) neighbour positions, actor frame.
        nb_yaw: (R, K) neighbour headings relative to the actor.
        nb_size: (R, K, 2) neighbour [length, width].
        nb_valid: (R, K) filled slots.
    """
    x, y = nb_xy[..., 0], nb_xy[..., 1]
    rel = np.abs(np.remainder(nb_yaw + math.pi, 2 * math.pi) - math.pi)
    ahead = nb_valid & (x > 0) & (x <= LEADER_MAX_M) & (np.abs(y) <= LEADER_LATERAL_M) & (rel <= LEADER_YAW_RAD)
    gap = np.where(ahead, x - length[:, None] / 2 - nb_size[..., 0] / 2, np.inf)
    best = np.min(gap, axis=1) if gap.shape[1] else np.full(len(speed), np.inf)
    fast = speed >= HEADWAY_MIN_SPEED_MPS
    out: Array = np.where(np.isfinite(best) & fast, np.maximum(best, 0.0) / np.maximum(speed, 1e-6), np.nan)
    return out


def lane_change(num_goals: NDArray[np.int64], future_ac: Array, offsets: NDArray[np.int64]) -> NDArray[np.bool_]:
    """(R,) lane change over the future, from the per-path future (see the module docstring).

    Args:
        num_goals: (R,) goal paths per row.
        future_ac: (P, T, 2) future in each path frame, [a, c].
        offsets: (R + 1,) row -> path ranges.
    """
    r = len(num_goals)
    out = np.zeros(r, dtype=bool)
    if len(future_ac) == 0:
        return out
    c = future_ac[..., 1]
    keeps = np.max(np.abs(c), axis=1) < LANE_KEEP_M  # (P,)
    first = np.abs(c[:, 0])
    shift = np.abs(c[:, -1] - c[:, 0])
    row_of = np.repeat(np.arange(r), np.diff(offsets))
    any_keep = np.zeros(r, dtype=bool)
    np.logical_or.at(any_keep, row_of, keeps)
    # the path closest at t + 0.5 s, per row
    order = np.lexsort((first, row_of))
    head = np.ones(len(order), dtype=bool)
    head[1:] = row_of[order][1:] != row_of[order][:-1]
    closest = order[head]
    rows_c = row_of[closest]
    moved = (first[closest] < LANE_KEEP_M) & (shift[closest] >= LANE_CHANGE_MIN_M) & (
        shift[closest] <= LANE_CHANGE_MAX_M
    )
    out[rows_c] = moved
    result: NDArray[np.bool_] = out & ~any_keep
    return result


def stop_durations(
    scene: NDArray[np.str_], actor: NDArray[np.str_], timestamp_us: NDArray[np.int64], stopped: NDArray[np.bool_]
) -> Array:
    """Durations (s) of the runs of consecutive stopped rows of each actor.

    A run of k rows lasts from its first to its last timestamp plus one row spacing (a single stopped row at 2 Hz
    is 0.5 s). Rows more than :data:`MAX_ROW_GAP_US` apart belong to different runs.
    """
    if len(timestamp_us) == 0:
        return np.zeros(0)
    key = np.char.add(np.char.add(scene.astype(str), "\x00"), actor.astype(str))
    order = np.lexsort((timestamp_us, key))
    k, ts, st = key[order], timestamp_us[order].astype(np.int64), stopped[order]
    new_track = np.ones(len(k), dtype=bool)
    new_track[1:] = (k[1:] != k[:-1]) | (np.diff(ts) > MAX_ROW_GAP_US)
    spacing = np.diff(ts)
    step = float(np.median(spacing[~new_track[1:]])) if (~new_track[1:]).any() else 500_000.0
    starts = st & (new_track | ~np.concatenate([[False], st[:-1]]))
    run_id = np.cumsum(starts) - 1
    run_id = np.where(st, run_id, -1)
    n_runs = int(starts.sum())
    if n_runs == 0:
        return np.zeros(0)
    first = np.full(n_runs, np.iinfo(np.int64).max)
    last = np.full(n_runs, np.iinfo(np.int64).min)
    m = run_id >= 0
    np.minimum.at(first, run_id[m], ts[m])
    np.maximum.at(last, run_id[m], ts[m])
    out: Array = (last - first + step) / 1e6
    return out


def _batch_features(b: pa.RecordBatch | pa.Table) -> dict[str, Array]:
    """Per-row features of the evaluation rows of one batch, plus the stop series columns of all rows."""
    keep = eval_mask(b)
    speed_all = _col(b, "speed_mps").astype(np.float64)
    # rows without a speed estimate (an actor's first observation, the row after a gap) store speed 0: they are
    # left out of the stop series rather than counted as stopped
    moving = ~_col(b, "is_parked").astype(bool) & _col(b, "velocity_valid").astype(bool)
    series = {
        "_scene": _col(b, "scene_id")[moving].astype(str),
        "_actor": _col(b, "actor_id")[moving].astype(str),
        "_ts": _col(b, "timestamp_us")[moving].astype(np.int64),
        "_stopped": (speed_all[moving] < STOPPED_MPS).astype(np.float64),
    }
    e = b.filter(pa.array(keep))
    speed = _col(e, "speed_mps").astype(np.float64)
    acc = to_numpy(e.column("acceleration_xy"), (2,)).astype(np.float64)
    acc_ok = _col(e, "acceleration_valid").astype(bool)
    vel_ok = _col(e, "velocity_valid").astype(bool)
    fut = to_numpy(e.column("future_xy"), (12, 2)).astype(np.float64)
    fut_ok = to_numpy(e.column("future_valid"), (12,)).astype(bool)
    k = e.schema.field("neighbors_valid").type.list_size
    nb_xy = to_numpy(e.column("neighbors_xy"), (k, 2)).astype(np.float64)
    nb_yaw = to_numpy(e.column("neighbors_yaw"), (k,)).astype(np.float64)
    nb_size = to_numpy(e.column("neighbors_size"), (k, 2)).astype(np.float64)
    nb_ok = to_numpy(e.column("neighbors_valid"), (k,)).astype(bool)
    n_goals = _col(e, "num_goals").astype(np.int64)
    followed, f_off = ragged_to_numpy(e.column("goal_followed"), ())
    cum = np.concatenate([[0], np.cumsum(followed.astype(np.int64))])
    follows = (cum[f_off[1:]] - cum[f_off[:-1]]) > 0
    fac, a_off = ragged_to_numpy(e.column("future_ac"), (12, 2))
    headway = time_headway(speed, _col(e, "length_m").astype(np.float64), nb_xy, nb_yaw, nb_size, nb_ok)
    out = {
        "speed_mps": speed,
        "long_accel_mps2": acc[acc_ok, 0],
        "yaw_rate_rps": _col(e, "yaw_rate_rps").astype(np.float64)[vel_ok],
        "displacement_6s_m": _col(e, "future_displacement_m").astype(np.float64),
        "stopped": (speed < STOPPED_MPS).astype(np.float64),
        "time_headway_s": headway[np.isfinite(headway)],
        "turning": turning(fut, fut_ok).astype(np.float64),
        "lane_change": lane_change(n_goals, fac.astype(np.float64), a_off).astype(np.float64),
        "num_goals": n_goals.astype(np.float64),
        "follows_goal": follows.astype(np.float64),
        "_eval_scene": _col(e, "scene_id").astype(str),
    }
    out.update(series)
    return out


def table_features(tables: list[pa.Table | pa.RecordBatch]) -> FeatureSamples:
    """Feature samples over batches with the shard schema (any subset of columns including :data:`COLUMNS`)."""
    parts = [_batch_features(t) for t in tables if t.num_rows]
    rows = sum(t.num_rows for t in tables)

    def cat(name: str, dtype: type = np.float64) -> NDArray[np.generic]:
        return np.concatenate([p[name] for p in parts]) if parts else np.zeros(0, dtype=dtype)

    values = {f: cat(f).astype(np.float64) for f in FEATURES if f != "stop_duration_s"}
    values["stop_duration_s"] = stop_durations(
        cat("_scene", np.str_).astype(str), cat("_actor", np.str_).astype(str),
        cat("_ts", np.int64).astype(np.int64), cat("_stopped").astype(bool),
    )
    ordered = {f: values[f] for f in FEATURES}
    scenes = cat("_eval_scene", np.str_).astype(np.str_)
    return FeatureSamples(eval_rows=len(values["speed_mps"]), rows=rows, values=ordered, eval_scene_ids=scenes)


def dataset_features(dataset: ShardDataset) -> FeatureSamples:
    """Feature samples of a dataset, read shard by shard, only :data:`COLUMNS`."""
    tables = []
    for i in range(len(dataset.shards)):
        reader = dataset.open_shard(i)
        names = [c for c in COLUMNS if c in reader.schema.names]
        tables.append(reader.read_all().select(names))
    return table_features(tables)
