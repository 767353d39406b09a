"""Small hand-written MCAP logs for the MCAP source tests (Foxglove protobuf schemas, goalnet JSON channels)."""

from __future__ import annotations

import json
from collections.abc import Sequence
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import numpy as np
from foxglove_schemas_protobuf.FrameTransform_pb2 import FrameTransform
from foxglove_schemas_protobuf.SceneUpdate_pb2 import SceneUpdate
from mcap.writer import CompressionType, IndexType, Writer
from mcap_protobuf.schema import build_file_descriptor_set

from goalnet_data.sources.mcap import contract as C

T0_NS = 1_600_000_000_000_000_000


@dataclass
class Box:
    """One entity of a snapshot."""

    id: str
    x: float
    y: float
    yaw: float = 0.0
    category: str = "vehicle.car"
    frame_id: str = "map"
    length: float = 4.5
    width: float = 1.9
    parked: str | None = None
    timestamp_ns: int = 0


@dataclass
class Log:
    """What to write."""

    snapshots: list[tuple[int, list[Box]]] = field(default_factory=list)
    transforms: list[tuple[int, str, str, tuple[float, float, float], float]] = field(default_factory=list)
    lane_map: dict[str, Any] | None = None
    light_states: list[tuple[int, dict[str, Any]]] = field(default_factory=list)
    metadata: dict[str, dict[str, str]] = field(default_factory=dict)
    extra: list[tuple[str, str, str, str, bytes]] = field(default_factory=list)  # topic, schema, s_enc, m_enc, data
    objects_topic: str = C.DEFAULT_OBJECTS_TOPIC


def straight_lanes() -> dict[str, Any]:
    """Two 200 m eastbound lanes 3.5 m apart, and a successor."""
    return {
        "map_name": "test-map",
        "frame_id": "map",
        "lanes": [
            {"id": "a", "centerline": [[0.0, 0.0], [200.0, 0.0]], "successors": ["c"], "is_intersection": False},
            {"id": "b", "centerline": [[0.0, 3.5], [200.0, 3.5]], "successors": ["nowhere"]},
            {"id": "c", "centerline": [[200.0, 0.0], [400.0, 0.0]], "successors": [], "lane_type": "VEHICLE"},
            {"id": "single", "centerline": [[500.0, 500.0]], "successors": []},
        ],
        "stop_lines": [{"id": "s", "polygon": [[199, -2], [200, -2], [200, 2], [199, 2]], "type": "TRAFFIC_LIGHT"}],
        "traffic_lights": [{"id": "tl", "position": [201.0, -3.0], "lane_ids": ["c", "single"]}],
    }


def quat(yaw: float) -> tuple[float, float, float, float]:
    return 0.0, 0.0, float(np.sin(yaw / 2)), float(np.cos(yaw / 2))


def scene_update(boxes: Sequence[Box], delete_all: bool = True) -> bytes:
    msg = SceneUpdate()
    if delete_all:
        msg.deletions.add(type=1)
    for b in boxes:
        e = msg.entities.add(id=b.id, frame_id=b.frame_id)
        if b.timestamp_ns:
            e.timestamp.FromNanoseconds(b.timestamp_ns)
        c = e.cubes.add()
        c.pose.position.x, c.pose.position.y, c.pose.position.z = b.x, b.y, 0.8
        o = c.pose.orientation
        o.x, o.y, o.z, o.w = quat(b.yaw)
        c.size.x, c.size.y, c.size.z = b.length, b.width, 1.6
        e.metadata.add(key="category", value=b.category)
        if b.parked is not None:
            e.metadata.add(key="parked", value=b.parked)
    return msg.SerializeToString()


def write_log(
    path: Path,
    log: Log,
    compression: str = "zstd",
    summary: bool = True,
    chunk_size: int = 1 << 16,
    chunked: bool = True,
) -> Path:
    with open(path, "wb") as fh:
        w = Writer(
            fh,
            chunk_size=chunk_size,
            compression=CompressionType[compression.upper()],
            index_types=IndexType.ALL if summary else IndexType.NONE,
            use_statistics=summary,
            use_summary_offsets=summary,
            repeat_channels=summary,
            repeat_schemas=summary,
            use_chunking=chunked,
        )
        w.start()

        def proto(topic: str, cls: Any) -> int:
            sid = w.register_schema(
                cls.DESCRIPTOR.full_name, "protobuf", build_file_descriptor_set(cls).SerializeToString()
            )
            return int(w.register_channel(topic, "protobuf", sid))

        for name, kv in log.metadata.items():
            w.add_metadata(name, kv)
        for topic, schema, senc, menc, data in log.extra:
            sid = w.register_schema(schema, senc, b"# opaque schema") if schema else 0
            ch = w.register_channel(topic, menc, sid)
            w.add_message(ch, T0_NS, data, T0_NS)
        if log.lane_map is not None:
            sid = w.register_schema(C.LANE_MAP_SCHEMA, "jsonschema", json.dumps(C.lane_map_schema()).encode())
            ch = w.register_channel(C.LANE_MAP_TOPIC, "json", sid)
            w.add_message(ch, T0_NS, json.dumps(log.lane_map).encode(), T0_NS)
        if log.light_states:
            sid = w.register_schema(
                C.TRAFFIC_LIGHT_STATES_SCHEMA, "jsonschema", json.dumps(C.traffic_light_states_schema()).encode()
            )
            ch = w.register_channel(C.TRAFFIC_LIGHTS_TOPIC, "json", sid)
            for t, obj in log.light_states:
                w.add_message(ch, t, json.dumps(obj).encode(), t)
        tf = proto(C.TF_TOPIC, FrameTransform) if log.transforms else 0
        for t, parent, child, xyz, yaw in log.transforms:
            m = FrameTransform(parent_frame_id=parent, child_frame_id=child)
            m.timestamp.FromNanoseconds(t)
            m.translation.x, m.translation.y, m.translation.z = xyz
            m.rotation.x, m.rotation.y, m.rotation.z, m.rotation.w = quat(yaw)
            w.add_message(tf, t, m.SerializeToString(), t)
        if log.snapshots:
            objects = proto(log.objects_topic, SceneUpdate)
            for t, boxes in log.snapshots:
                w.add_message(objects, t, scene_update(boxes), t)
        w.finish()
    return path


def moving_cars(n_frames: int = 20, rate_hz: float = 2.0, speed: float = 10.0) -> list[tuple[int, list[Box]]]:
    """Car 'a' on lane a and car 'b' on lane b driving east, one snapshot per 1/rate_hz s."""
    out = []
    for k in range(n_frames):
        t = T0_NS + round(k * 1e9 / rate_hz)
        s = k / rate_hz
        out.append((t, [Box("a", 10 + speed * s, 0.0), Box("b", 5 + speed * s, 3.5)]))
    return out
