"""Foxglove export: a dataset (and, from ``goalnet-eval``, its predictions) as one MCAP file to scrub through.

Per sample (one time step of a scene; messages at the sample's ``timestamp_us``), everything in the world
frame :data:`~goalnet_data.sources.mcap.contract.WORLD_FRAME`:

=========================  ===================================================================================
topic                      content
=========================  ===================================================================================
``/markers/annotations``   ``foxglove.SceneUpdate``: a delete-all, then one cube per actor row (id = actor id,
                           metadata ``category`` = nuScenes name, ``parked``), as the MCAP input contract reads
``/goalnet/goal_paths``    ``foxglove.SceneUpdate``: per actor one line strip per goal path (render colours;
                           followed paths thicker, metadata ``followed``)
``/goalnet/history``       ``foxglove.SceneUpdate``: per actor its observed history (line strip)
``/goalnet/future``        ``foxglove.SceneUpdate``: per actor its ground-truth future (line strip)
``/goalnet/local_lanes``   ``foxglove.SceneUpdate``: the rows' local lane centerlines (only with map context)
``/goalnet/predictions``   ``foxglove.SceneUpdate``: per actor one line strip per predicted mode and a text
                           with its probability (only with predictions)
``/tf``                    ``foxglove.FrameTransform``: ``map -> actor/<actor id>`` for each actor row
``/map/lanes``             ``goalnet.LaneMap`` (json), once at log start: the union of the local lanes, with
                           successors from the goal paths' lane sequences (only with map context, one map)
=========================  ===================================================================================

Scenes follow one another in time: a scene whose times overlap the previous one's is shifted to start 1 s after
it ended (:func:`scene_offsets_us`; a single scene keeps its own times), so scrubbing never shows two scenes at
once.

So a file with map context satisfies the MCAP input contract (tracked objects + lane map) and builds again with
``goalnet-data build --source mcap``. Without map context there is no lane map to write; when the rows are on one
map the file carries the ``scene-info`` metadata record with ``location`` = the map name, so a nuScenes-based
export builds again with ``--source mcap --map-root <nuScenes maps>``. The actors are the dataset's rows (its
neighbour slots carry no ids, so they are not exported). Writes are atomic (a temporary name, then a rename).
"""

from __future__ import annotations

import dataclasses
import itertools
import json
import logging
from collections.abc import Callable, Iterable, Mapping, Sequence
from pathlib import Path
from typing import Any

import numpy as np
import pyarrow as pa
from numpy.typing import NDArray

from goalnet_data.geometry.transforms import world_from_actor
from goalnet_data.render import (
    ACTOR_COLOR,
    FUTURE_COLOR,
    GOAL_COLORS,
    HISTORY_COLOR,
    LANE_COLOR,
    PREDICTION_COLOR,
)
from goalnet_data.scene.categories import AgentCategory
from goalnet_data.sources.mcap import contract as C

log = logging.getLogger(__name__)

Array = NDArray[np.float64]
Predictions = Mapping[tuple[str, str], tuple[Array, Array]]
"""``(sample_id, actor_id) -> (trajectories (K, T, 2) in the actor frame, probabilities (K,))``."""

TOPICS = {
    "objects": C.DEFAULT_OBJECTS_TOPIC,
    "goals": "/goalnet/goal_paths",
    "history": "/goalnet/history",
    "future": "/goalnet/future",
    "lanes": "/goalnet/local_lanes",
    "predictions": "/goalnet/predictions",
}
"""The ``foxglove.SceneUpdate`` topics written (``/tf`` and ``/map/lanes`` besides)."""

ACTOR_FRAME_PREFIX = "actor/"
"""``/tf`` child frame of an actor: ``actor/<actor id>``."""

EXPORT_COLUMNS = (
    "scene_id",
    "sample_id",
    "actor_id",
    "timestamp_us",
    "map_name",
    "world_from_actor",
    "category",
    "length_m",
    "width_m",
    "is_parked",
    "history_xy",
    "history_valid",
    "future_xy",
    "future_valid",
    "goal_paths_xy",
    "goal_paths_valid",
    "goal_followed",
    "goal_lane_ids",
)
"""Shard columns the export reads (plus the ``map_*`` columns when present)."""

BOX_HEIGHT_M = 1.6


@dataclasses.dataclass(frozen=True)
class ExportSummary:
    """What :func:`write_rows_mcap` wrote."""

    path: Path
    samples: int
    actors: int
    messages: dict[str, int]
    lane_map: bool


def _nuscenes_name(category: int) -> str:
    from goalnet_data.sources.mcap.writer import NUSCENES_NAMES

    try:
        return NUSCENES_NAMES[AgentCategory(int(category))]
    except ValueError:
        return NUSCENES_NAMES[AgentCategory.OTHER]


def _quaternion(yaw: float) -> tuple[float, float, float, float]:
    return 0.0, 0.0, float(np.sin(yaw / 2)), float(np.cos(yaw / 2))


def _world(points: Any, pose: Array, valid: Any = None) -> Array:
    p = np.asarray(points, dtype=np.float64).reshape(-1, 2)
    if valid is not None:
        p = p[np.asarray(valid, dtype=bool).reshape(-1)]
    return world_from_actor(p[None], pose[None])[0] if len(p) else p


def _rgba(color: tuple[int, int, int], alpha: float = 1.0) -> dict[str, float]:
    return {"r": color[0] / 255, "g": color[1] / 255, "b": color[2] / 255, "a": alpha}


def _line(entity: Any, points: Array, color: tuple[int, int, int], thickness: float, alpha: float = 1.0) -> None:
    line = entity.lines.add(type=0, thickness=thickness, scale_invariant=False)  # LINE_STRIP
    line.pose.orientation.w = 1.0
    for k, v in _rgba(color, alpha).items():
        setattr(line.color, k, v)
    for x, y in points:
        line.points.add(x=float(x), y=float(y), z=0.05)


def _distance_to_polyline(points: Array, line: Array) -> Array:
    """(T,) distance of each point to a (K, 2) polyline, K >= 2."""
    a, ab = line[:-1], np.diff(line, axis=0)  # (S, 2)
    ap = points[:, None, :] - a[None]  # (T, S, 2)
    t = np.clip((ap * ab[None]).sum(-1) / np.maximum((ab * ab).sum(-1), 1e-12)[None], 0.0, 1.0)
    closest = a[None] + t[..., None] * ab[None]
    out: Array = np.hypot(*np.moveaxis(points[:, None, :] - closest, -1, 0)).min(axis=1)
    return out


def merge_lane_pieces(pieces: Sequence[Array], tolerance_m: float = 0.05) -> Array:
    """One centerline from pieces of it (each in travel direction), as clipped by the rows' map windows.

    Starting from the longest piece, a piece that starts on the merged line and leaves it extends it at the end,
    one that joins it from outside extends it at the start, one lying on it adds nothing; repeated until nothing
    changes. Pieces that never touch the merged line (a lane seen in windows that do not overlap) are dropped.

    Args:
        pieces: (K_i, 2) polylines, world frame.
        tolerance_m: a point within this of the merged line lies on it.

    Returns:
        (K, 2) centerline (empty (0, 2) without a piece of two points).
    """
    from goalnet_data.geometry.polyline import remove_repeated_points

    usable = [q for q in (remove_repeated_points(p) for p in pieces) if len(q) >= 2]
    if not usable:
        return np.zeros((0, 2))
    usable.sort(key=lambda q: -float(np.hypot(*np.diff(q, axis=0).T).sum()))
    merged, rest = usable[0], usable[1:]
    changed = True
    while rest and changed:
        changed, left = False, []
        for q in rest:
            on = _distance_to_polyline(q, merged) <= tolerance_m
            if on.all():
                changed = True  # covered
            elif not on.any():
                left.append(q)
            else:
                first, last = int(np.argmax(on)), len(on) - 1 - int(np.argmax(on[::-1]))
                head, tail = q[:first], q[last + 1 :]
                merged = remove_repeated_points(np.vstack([head, merged, tail]))
                changed = True
        rest = left
    if rest:
        log.debug("export: %d lane piece(s) do not touch the rest of their lane and are left out", len(rest))
    return merged


def lane_map_from_contexts(rows: Sequence[dict[str, Any]], contexts: Sequence[Any]) -> dict[str, Any] | None:
    """A ``goalnet.LaneMap`` message from the rows' local lanes (world frame), or None without lanes / maps.

    Each lane's pieces (clipped by every row's window, a lane that re-enters a window once per piece) are
    merged into one centerline (:func:`merge_lane_pieces`); successors are the consecutive pairs of every goal
    path's ``goal_lane_ids`` whose both lanes are in the map.
    """
    maps = {str(r["map_name"]) for r in rows}
    if len(maps) != 1:
        if maps:
            log.warning("export: %d maps in the selection, no /map/lanes written (export one scene)", len(maps))
        return None
    pieces: dict[str, list[Array]] = {}
    intersection: dict[str, bool] = {}
    for row, ctx in zip(rows, contexts, strict=True):
        if ctx is None:
            continue
        pose = np.asarray(row["world_from_actor"], dtype=np.float64)
        flags = np.asarray(getattr(ctx, "lane_is_intersection", np.zeros(len(ctx.lane_ids), bool)), dtype=bool)
        for lane_id, xy, inter in zip(ctx.lane_ids, ctx.lane_xy, flags.tolist(), strict=True):
            if len(xy) >= 2:
                pieces.setdefault(lane_id, []).append(_world(xy, pose))
                intersection[lane_id] = intersection.get(lane_id, False) or bool(inter)
    lanes = {lid: merge_lane_pieces(p) for lid, p in pieces.items()}
    lanes = {lid: xy for lid, xy in lanes.items() if len(xy) >= 2}
    if not lanes:
        return None
    successors: dict[str, list[str]] = {lid: [] for lid in lanes}
    for row in rows:
        for seq in row["goal_lane_ids"]:
            for a, b in itertools.pairwise(seq):
                if a in lanes and b in lanes and b not in successors[a]:
                    successors[a].append(b)
    return {
        "map_name": next(iter(maps)),
        "frame_id": C.WORLD_FRAME,
        "lanes": [
            {"id": lid, "centerline": xy.tolist(), "successors": successors[lid], "is_intersection": intersection[lid]}
            for lid, xy in lanes.items()
        ],
        "stop_lines": [],
        "traffic_lights": [],
    }


SCENE_GAP_US = 1_000_000
"""Gap between scenes whose times overlap, once laid out one after the other."""


def scene_offsets_us(rows: Sequence[dict[str, Any]]) -> dict[str, int]:
    """Per scene, microseconds added to its times so that scenes follow one another without overlapping.

    Scenes are taken in order of their first sample time; a scene that starts after the previous one ended keeps
    its times (offset 0, so a single scene's file has the dataset's own times); one that would overlap starts
    :data:`SCENE_GAP_US` after the previous one's end.
    """
    spans: dict[str, list[int]] = {}
    for r in rows:
        t = int(r["timestamp_us"])
        lo_hi = spans.setdefault(str(r["scene_id"]), [t, t])
        lo_hi[0], lo_hi[1] = min(lo_hi[0], t), max(lo_hi[1], t)
    offsets: dict[str, int] = {}
    end: int | None = None
    for scene, (lo, hi) in sorted(spans.items(), key=lambda kv: (kv[1][0], kv[0])):
        shift = 0 if end is None or lo > end else end + SCENE_GAP_US - lo
        offsets[scene] = shift
        end = hi + shift
    return offsets


def write_rows_mcap(
    rows: Sequence[dict[str, Any]],
    out: str | Path,
    contexts: Sequence[Any] | None = None,
    predictions: Predictions | None = None,
    on_sample: Callable[[], None] | None = None,
) -> ExportSummary:
    """Write shard rows (dicts as ``pyarrow.Table.to_pylist`` gives) to an MCAP file; see the module docstring.

    Args:
        rows: rows of one or more samples, any order (sorted here by time, scene, sample, actor).
        out: the ``.mcap`` file.
        contexts: per row, its map context (actor frame) or None; None: no map.
        predictions: per (sample_id, actor_id), predicted modes in the actor frame and their probabilities.
        on_sample: called after each sample (progress).

    Returns:
        What was written.
    """
    from foxglove_schemas_protobuf.FrameTransform_pb2 import FrameTransform
    from foxglove_schemas_protobuf.SceneUpdate_pb2 import SceneUpdate
    from mcap.writer import CompressionType, Writer
    from mcap_protobuf.schema import build_file_descriptor_set

    out = Path(out)
    offset_us = scene_offsets_us(rows)
    order = sorted(
        range(len(rows)),
        key=lambda i: (
            int(rows[i]["timestamp_us"]) + offset_us[rows[i]["scene_id"]],
            rows[i]["scene_id"],
            rows[i]["sample_id"],
            rows[i]["actor_id"],
        ),
    )
    rows = [rows[i] for i in order]
    ctxs = [contexts[i] for i in order] if contexts is not None else [None] * len(rows)
    lane_map = lane_map_from_contexts(rows, ctxs) if contexts is not None else None
    counts = dict.fromkeys([*TOPICS.values(), C.TF_TOPIC, C.LANE_MAP_TOPIC], 0)
    samples: list[list[int]] = []
    for i, row in enumerate(rows):
        if samples and (rows[samples[-1][0]]["sample_id"], rows[samples[-1][0]]["scene_id"]) == (
            row["sample_id"],
            row["scene_id"],
        ):
            samples[-1].append(i)
        else:
            samples.append([i])
    tmp = out.with_name(f".{out.name}.tmp")
    out.parent.mkdir(parents=True, exist_ok=True)
    try:
        with open(tmp, "wb") as fh:
            w = Writer(fh, compression=CompressionType.ZSTD)
            w.start(profile="", library="goalnet export")

            def proto_channel(topic: str, cls: Any) -> int:
                sid = w.register_schema(
                    cls.DESCRIPTOR.full_name, "protobuf", build_file_descriptor_set(cls).SerializeToString()
                )
                return int(w.register_channel(topic, "protobuf", sid))

            maps = sorted({str(r["map_name"]) for r in rows})
            if len(maps) == 1:  # lets --source mcap --map-root find the map when there is no lane map channel
                scenes = sorted({str(r["scene_id"]) for r in rows})
                w.add_metadata(
                    C.SCENE_INFO_METADATA, {"location": maps[0], "name": scenes[0] if len(scenes) == 1 else ""}
                )
            channels = {name: proto_channel(topic, SceneUpdate) for name, topic in TOPICS.items()}
            tf_channel = proto_channel(C.TF_TOPIC, FrameTransform)

            def emit(channel: int, topic: str, t_ns: int, data: bytes) -> None:
                w.add_message(channel, t_ns, data, t_ns)
                counts[topic] += 1

            if lane_map is not None and rows:
                sid = w.register_schema(C.LANE_MAP_SCHEMA, "jsonschema", json.dumps(C.lane_map_schema()).encode())
                lane_ch = int(w.register_channel(C.LANE_MAP_TOPIC, "json", sid))
                t0 = (int(rows[0]["timestamp_us"]) + offset_us[rows[0]["scene_id"]]) * 1000
                emit(lane_ch, C.LANE_MAP_TOPIC, t0, json.dumps(lane_map).encode())
            for members in samples:
                first = rows[members[0]]
                t_ns = (int(first["timestamp_us"]) + offset_us[first["scene_id"]]) * 1000
                sec, nsec = divmod(t_ns, 1_000_000_000)
                msgs = {name: SceneUpdate() for name in TOPICS}
                for m in msgs.values():
                    m.deletions.add(type=1).timestamp.FromNanoseconds(t_ns)  # ALL: each message is a snapshot
                for i in members:
                    _add_actor(rows[i], ctxs[i], predictions, msgs, sec, nsec)
                    pose = rows[i]["world_from_actor"]
                    tf = FrameTransform(
                        parent_frame_id=C.WORLD_FRAME, child_frame_id=ACTOR_FRAME_PREFIX + rows[i]["actor_id"]
                    )
                    tf.timestamp.seconds, tf.timestamp.nanos = sec, nsec
                    tf.translation.x, tf.translation.y = float(pose[0]), float(pose[1])
                    tf.rotation.x, tf.rotation.y, tf.rotation.z, tf.rotation.w = _quaternion(float(pose[2]))
                    emit(tf_channel, C.TF_TOPIC, t_ns, tf.SerializeToString())
                for name, m in msgs.items():
                    if (name == "lanes" and contexts is None) or (name == "predictions" and predictions is None):
                        continue
                    emit(channels[name], TOPICS[name], t_ns, m.SerializeToString())
                if on_sample is not None:
                    on_sample()
            w.finish()  # type: ignore[no-untyped-call]
    except BaseException:
        tmp.unlink(missing_ok=True)  # our own partial file, never visible under the real name
        raise
    tmp.replace(out)
    return ExportSummary(
        out,
        len(samples),
        len({r["actor_id"] for r in rows}),
        {k: v for k, v in counts.items() if v},
        lane_map is not None,
    )


def _add_actor(
    row: dict[str, Any], ctx: Any, predictions: Predictions | None, msgs: dict[str, Any], sec: int, nsec: int
) -> None:
    pose = np.asarray(row["world_from_actor"], dtype=np.float64)
    actor = str(row["actor_id"])

    def entity(name: str, suffix: str = "") -> Any:
        ent = msgs[name].entities.add(id=actor + suffix, frame_id=C.WORLD_FRAME)
        ent.timestamp.seconds, ent.timestamp.nanos = sec, nsec
        return ent

    box = entity("objects")
    cube = box.cubes.add()
    cube.pose.position.x, cube.pose.position.y, cube.pose.position.z = float(pose[0]), float(pose[1]), BOX_HEIGHT_M / 2
    o = cube.pose.orientation
    o.x, o.y, o.z, o.w = _quaternion(float(pose[2]))
    cube.size.x, cube.size.y, cube.size.z = float(row["length_m"]), float(row["width_m"]), BOX_HEIGHT_M
    for k, v in _rgba(ACTOR_COLOR, 0.8).items():
        setattr(cube.color, k, v)
    box.metadata.add(key=C.CATEGORY_KEY, value=_nuscenes_name(row["category"]))
    box.metadata.add(key=C.PARKED_KEY, value="true" if row["is_parked"] else "false")

    goals = entity("goals", "/goals")
    for g, (path, valid) in enumerate(zip(row["goal_paths_xy"], row["goal_paths_valid"], strict=True)):
        followed = bool(row["goal_followed"][g])
        _line(goals, _world(path, pose, valid), GOAL_COLORS[g % len(GOAL_COLORS)], 0.5 if followed else 0.25)
        goals.metadata.add(key=f"goal_{g + 1}", value="followed" if followed else "not followed")
    hist = _world(row["history_xy"], pose, row["history_valid"])
    if len(hist) >= 2:
        _line(entity("history", "/history"), hist, HISTORY_COLOR, 0.3)
    fut = _world(row["future_xy"], pose, row["future_valid"])
    if len(fut):
        _line(entity("future", "/future"), np.vstack([pose[None, :2], fut]), FUTURE_COLOR, 0.3)
    if ctx is not None and len(ctx.lane_xy):
        lanes = entity("lanes", "/lanes")
        for xy in ctx.lane_xy:
            if len(xy) >= 2:
                _line(lanes, _world(xy, pose), LANE_COLOR, 0.15, 0.8)
    pred = None if predictions is None else predictions.get((str(row["sample_id"]), actor))
    if pred is not None:
        ent = entity("predictions", "/predictions")
        trajs, probs = pred
        for rank, k in enumerate(np.argsort(-np.asarray(probs, dtype=np.float64), kind="stable").tolist()):
            p = float(probs[k])
            pts = np.vstack([pose[None, :2], _world(trajs[k], pose)])
            _line(ent, pts, PREDICTION_COLOR, 0.1 + 0.5 * p, 0.4 + 0.6 * p)
            text = ent.texts.add(billboard=True, font_size=14.0, scale_invariant=True, text=f"{rank + 1}: {p:.2f}")
            text.pose.position.x, text.pose.position.y, text.pose.position.z = float(pts[-1, 0]), float(pts[-1, 1]), 0.5
            text.pose.orientation.w = 1.0
            for kk, v in _rgba(PREDICTION_COLOR).items():
                setattr(text.color, kk, v)
            ent.metadata.add(key=f"mode_{rank + 1}_probability", value=f"{p:.6f}")


def _select(table: pa.Table, scenes: frozenset[str] | None) -> pa.Table:
    import pyarrow.compute as pc

    if scenes:
        table = table.filter(pc.is_in(table.column("scene_id"), value_set=pa.array(sorted(scenes))))
    keep = [c for c in table.column_names if c in EXPORT_COLUMNS or c.startswith("map_")]
    return table.select(keep)


def export_dataset_mcap(
    dataset: Any,
    out: str | Path,
    scenes: Iterable[str] | None = None,
    predictions: Predictions | None = None,
    on_sample: Callable[[], None] | None = None,
) -> ExportSummary:
    """Export a :class:`~goalnet_data.shards.dataset.ShardDataset` (optionally only ``scenes``) to ``out``.

    Shards are read through ``open_shard`` (every reader check applies); with predictions, only the rows that
    have one are exported.

    Raises:
        ValueError: a scene that is not in the dataset, or nothing to export.
    """
    from goalnet_data.render import map_contexts

    wanted = frozenset(scenes) if scenes else None
    known = {s for shard in dataset.shards for s in shard.scenes}
    if wanted:
        missing = sorted(wanted - known)
        if missing:
            raise ValueError(f"--scene {missing[0]}: not in the dataset ({len(known)} scenes)")
    rows: list[dict[str, Any]] = []
    contexts: list[Any] | None = []
    for index, shard in enumerate(dataset.shards):
        if wanted and not wanted & set(shard.scenes):
            continue
        table = _select(dataset.read_shard(index), wanted)
        if predictions is not None:
            import pyarrow.compute as pc

            keys = [f"{s}\x00{a}" for s, a in predictions]
            joined = pc.binary_join_element_wise(table.column("sample_id"), table.column("actor_id"), "\x00")
            table = table.filter(pc.is_in(joined, value_set=pa.array(keys)))
        found = map_contexts(table)
        contexts = None if found is None or contexts is None else [*contexts, *found]
        rows.extend(table.to_pylist())
    if not rows:
        raise ValueError("export: no rows to export")
    return write_rows_mcap(rows, out, contexts, predictions, on_sample)
