"""Write a :class:`~goalnet_data.scene.Scene` as an MCAP log per the input contract v1.

Two variants:

- ``"goalnet"``: tracked objects on ``/markers/annotations`` (each snapshot starts with a delete-all, as
  many writers do), the ego on ``/tf``, the lane map as one ``goalnet.LaneMap`` message at log start and
  light states as ``goalnet.TrafficLightStates`` at every state change; zstd chunks by default.
- ``"nuscenes2mcap"``: what foxglove/nuscenes2mcap writes: ids cut to 4 characters (collisions happen),
  ``frame_locked`` boxes without deletions, ``/tf`` ego poses, a ``/semantic_map`` of lane line strips (no
  topology), the ``scene-info`` metadata record with ``location`` = map name, no ``goalnet.LaneMap``; lz4.

Box z is half the box height (heights default to :data:`DEFAULT_HEIGHT_M`). Category names default to the
nuScenes name of each :class:`~goalnet_data.scene.AgentCategory` (:data:`NUSCENES_NAMES`).
Used by the tests and benchmarks, and by :mod:`goalnet_data.sources.synthetic.mcap_writer` (synthetic worlds).
"""

from __future__ import annotations

import json
from collections.abc import Mapping, Sequence
from pathlib import Path
from typing import Any

import numpy as np

from goalnet_data.map import LaneType, LightState, StopLineType
from goalnet_data.scene.categories import AgentCategory
from goalnet_data.scene.scene import Scene
from goalnet_data.sources.mcap import contract as C

DEFAULT_HEIGHT_M = 1.6

NUSCENES_NAMES: Mapping[AgentCategory, str] = {
    AgentCategory.CAR: "vehicle.car",
    AgentCategory.TRUCK: "vehicle.truck",
    AgentCategory.BUS: "vehicle.bus.rigid",
    AgentCategory.TRAILER: "vehicle.trailer",
    AgentCategory.CONSTRUCTION: "vehicle.construction",
    AgentCategory.EMERGENCY: "vehicle.emergency.police",
    AgentCategory.MOTORCYCLE: "vehicle.motorcycle",
    AgentCategory.BICYCLE: "vehicle.bicycle",
    AgentCategory.PEDESTRIAN: "human.pedestrian.adult",
    AgentCategory.ANIMAL: "animal",
    AgentCategory.OTHER: "movable_object.barrier",
}
"""A nuScenes category name per category (for writing)."""

VARIANTS = ("goalnet", "nuscenes2mcap")
COMPRESSIONS = ("zstd", "lz4", "none")


def lane_map_message(scene: Scene) -> dict[str, Any]:
    """The ``goalnet.LaneMap`` message of a scene's lanes, stop lines and traffic lights."""
    g = scene.lanes
    lanes = []
    for i, lid in enumerate(g.lane_ids):
        rec: dict[str, Any] = {
            "id": lid,
            "centerline": g.centerline(i).tolist(),
            "successors": [g.lane_ids[int(j)] for j in g.successors(i)],
            "lane_type": LaneType(int(g.lane_type[i])).name,
        }
        if g.intersection_known[i]:
            rec["is_intersection"] = bool(g.is_intersection[i])
        lanes.append(rec)
    return {
        "map_name": scene.map_name,
        "frame_id": C.WORLD_FRAME,
        "lanes": lanes,
        "stop_lines": [
            {"id": s.id, "polygon": s.polygon.tolist(), "type": StopLineType(s.type).name} for s in scene.stop_lines
        ],
        "traffic_lights": [
            {"id": t.id, "position": t.position.tolist(), "lane_ids": list(t.lane_ids)} for t in scene.traffic_lights
        ],
    }


def _quaternion(yaw: float) -> tuple[float, float, float, float]:
    return 0.0, 0.0, float(np.sin(yaw / 2)), float(np.cos(yaw / 2))


def write_scene_mcap(
    path: str | Path,
    scene: Scene,
    *,
    variant: str = "goalnet",
    category_names: Sequence[str] | None = None,
    heights_m: Sequence[float] | None = None,
    compression: str | None = None,
    chunk_size: int = 1 << 20,
    summary: bool = True,
    objects_topic: str = C.DEFAULT_OBJECTS_TOPIC,
    scene_info: Mapping[str, str] | None = None,
) -> Path:
    """Write ``scene`` to ``path`` (see the module docstring).

    Args:
        path: output file (written in place).
        scene: the scene; frame times become log times (µs -> ns).
        variant: "goalnet" or "nuscenes2mcap".
        category_names: (A,) nuScenes category names (default: from the categories).
        heights_m: (A,) box heights (default :data:`DEFAULT_HEIGHT_M`).
        compression: "zstd", "lz4" or "none" (default: zstd for goalnet, lz4 for nuscenes2mcap).
        chunk_size: chunk size in bytes.
        summary: write the summary section and indexes (False: a streamed file without them).
        objects_topic: the tracked-object topic.
        scene_info: extra ``scene-info`` metadata (nuscenes2mcap: ``location`` defaults to the map name).

    Returns:
        ``path``.
    """
    from foxglove_schemas_protobuf.FrameTransform_pb2 import FrameTransform
    from foxglove_schemas_protobuf.SceneUpdate_pb2 import SceneUpdate
    from mcap.writer import CompressionType, IndexType, Writer
    from mcap_protobuf.schema import build_file_descriptor_set

    if variant not in VARIANTS:
        raise ValueError(f"write_scene_mcap: variant must be one of {VARIANTS}, got {variant!r}")
    comp = compression or ("zstd" if variant == "goalnet" else "lz4")
    if comp not in COMPRESSIONS:
        raise ValueError(f"write_scene_mcap: compression must be one of {COMPRESSIONS}, got {comp!r}")
    tr = scene.tracks
    names = list(category_names) if category_names is not None else [NUSCENES_NAMES[c] for c in tr.categories()]
    heights = np.full(tr.num_agents, DEFAULT_HEIGHT_M) if heights_m is None else np.asarray(heights_m, float)
    if len(names) != tr.num_agents or heights.shape != (tr.num_agents,):
        raise ValueError(f"write_scene_mcap: category_names and heights_m need {tr.num_agents} entries")
    nus = variant == "nuscenes2mcap"
    out = Path(path)
    with open(out, "wb") as fh:
        w = Writer(
            fh,
            chunk_size=chunk_size,
            compression=CompressionType[comp.upper()],
            index_types=IndexType.ALL if summary else IndexType.NONE,
            use_statistics=summary,
            use_summary_offsets=summary,
            repeat_channels=summary,
            repeat_schemas=summary,
        )
        w.start(profile="", library="goalnet write_scene_mcap")

        def proto_channel(topic: str, cls: Any) -> int:
            fds = build_file_descriptor_set(cls).SerializeToString()
            sid = w.register_schema(cls.DESCRIPTOR.full_name, "protobuf", fds)
            return int(w.register_channel(topic, "protobuf", sid))

        def json_channel(topic: str, name: str, schema: dict[str, Any]) -> int:
            sid = w.register_schema(name, "jsonschema", json.dumps(schema).encode())
            return int(w.register_channel(topic, "json", sid))

        objects = proto_channel(objects_topic, SceneUpdate)
        tf_ch = proto_channel(C.TF_TOPIC, FrameTransform)
        start_ns = int(tr.timestamps_us[0]) * 1000 if tr.num_frames else 0
        if nus:
            info = {
                "name": scene.scene_id,
                "location": scene.map_name,
                "description": "",
                "vehicle": "",
                **(scene_info or {}),
            }
            w.add_metadata(C.SCENE_INFO_METADATA, dict(info))
            sem = proto_channel("/semantic_map", SceneUpdate)
            msg = SceneUpdate()
            for i in range(len(scene.lanes)):
                ent = msg.entities.add(id=str(i), frame_id=C.WORLD_FRAME, frame_locked=True)
                line = ent.lines.add(type=0, thickness=0.1)
                for x, y in scene.lanes.centerline(i):
                    line.points.add(x=float(x), y=float(y), z=0.0)
            w.add_message(sem, start_ns, msg.SerializeToString(), start_ns)
        else:
            if scene_info:
                w.add_metadata(C.SCENE_INFO_METADATA, dict(scene_info))
            lanes_ch = json_channel(C.LANE_MAP_TOPIC, C.LANE_MAP_SCHEMA, C.lane_map_schema())
            data = json.dumps(lane_map_message(scene)).encode()
            w.add_message(lanes_ch, start_ns, data, start_ns)
            _write_lights(w, scene, json_channel)
        others = np.flatnonzero(~tr.is_ego)
        egos = np.flatnonzero(tr.is_ego)
        for f in range(tr.num_frames):
            t_ns = int(tr.timestamps_us[f]) * 1000
            sec, nsec = divmod(t_ns, 1_000_000_000)
            msg = SceneUpdate()
            if not nus:
                msg.deletions.add(type=1).timestamp.FromNanoseconds(t_ns)
            for a in others[tr.valid[others, f]]:
                ent = msg.entities.add(id=str(tr.ids[a])[:4] if nus else str(tr.ids[a]), frame_id=C.WORLD_FRAME)
                ent.timestamp.seconds, ent.timestamp.nanos = sec, nsec
                ent.frame_locked = nus
                cube = ent.cubes.add()
                p = cube.pose.position
                p.x, p.y, p.z = float(tr.x[a, f]), float(tr.y[a, f]), float(heights[a] / 2)
                o = cube.pose.orientation
                o.x, o.y, o.z, o.w = _quaternion(float(tr.yaw[a, f]))
                cube.size.x, cube.size.y, cube.size.z = float(tr.length[a, f]), float(tr.width[a, f]), float(heights[a])
                ent.metadata.add(key=C.CATEGORY_KEY, value=names[a])
                if not nus and tr.parked[a, f]:
                    ent.metadata.add(key=C.PARKED_KEY, value="true")
            w.add_message(objects, t_ns, msg.SerializeToString(), t_ns)
            for a in egos[tr.valid[egos, f]]:
                tf = FrameTransform(parent_frame_id=C.WORLD_FRAME, child_frame_id=C.EGO_FRAME)
                tf.timestamp.seconds, tf.timestamp.nanos = sec, nsec
                tf.translation.x, tf.translation.y = float(tr.x[a, f]), float(tr.y[a, f])
                q = _quaternion(float(tr.yaw[a, f]))
                tf.rotation.x, tf.rotation.y, tf.rotation.z, tf.rotation.w = q
                w.add_message(tf_ch, t_ns, tf.SerializeToString(), t_ns)
        w.finish()  # type: ignore[no-untyped-call]
    return out


def _write_lights(w: Any, scene: Scene, json_channel: Any) -> None:
    """One ``goalnet.TrafficLightStates`` message per distinct state time, naming the lights reporting then."""
    if not scene.traffic_lights:
        return
    ch = json_channel(C.TRAFFIC_LIGHTS_TOPIC, C.TRAFFIC_LIGHT_STATES_SCHEMA, C.traffic_light_states_schema())
    by_time: dict[int, list[dict[str, str]]] = {}
    for light in scene.traffic_lights:
        for t_us, s in zip(light.state_timestamps_us.tolist(), light.states.tolist(), strict=True):
            by_time.setdefault(int(t_us), []).append({"id": light.id, "state": LightState(int(s)).name})
    for t_us in sorted(by_time):
        t_ns = t_us * 1000
        w.add_message(ch, t_ns, json.dumps({"states": by_time[t_us]}).encode(), t_ns)
