"""The goalnet MCAP input contract v1, as code.

A log that follows the contract has:

- **Tracked objects**: a channel with schema ``foxglove.SceneUpdate`` (protobuf), topic
  :data:`DEFAULT_OBJECTS_TOPIC` unless ``--objects-topic`` says otherwise. Each message is a snapshot of all
  objects at its ``log_time`` (ns). One ``SceneEntity`` per object: ``id`` = track id; ``timestamp`` (when
  non-zero, else ``log_time``); ``frame_id`` = :data:`WORLD_FRAME` (other frames are resolved through
  ``/tf``); ``cubes[0].pose`` = box centre and orientation (quaternion x, y, z, w); ``cubes[0].size`` x =
  length, y = width, z = height; metadata ``category`` = nuScenes category name, optional ``parked`` =
  ``true`` / ``false``. Deletions are ignored (snapshot semantics). Two entities with one id in one snapshot
  are an id collision: it is detected and reported, and two objects are never merged into one track.
- **Ego pose** (optional): ``foxglove.FrameTransform`` (or ``foxglove.FrameTransforms``) on ``/tf``, parent
  :data:`WORLD_FRAME`, child :data:`EGO_FRAME`.
- **Lane map**, the first present of: a ``goalnet.LaneMap`` channel (jsonschema / json, topic
  :data:`LANE_MAP_TOPIC`, one message; :func:`lane_map_schema`); for nuscenes2mcap logs, the metadata record
  :data:`SCENE_INFO_METADATA` whose ``location`` names a nuScenes map read from ``--map-root``.
- **Traffic-light states** (optional): ``goalnet.TrafficLightStates`` (jsonschema / json, topic
  :data:`TRAFFIC_LIGHTS_TOPIC`, any rate; :func:`traffic_light_states_schema`). A state holds until the next
  message that names the light.

The JSON schemas below are written to ``schemas/`` by ``python -m goalnet_data.shards.schema_files``.
"""

from __future__ import annotations

from typing import Any

CONTRACT_VERSION = "1.0.0"
"""Semantic version of the input contract (major: a reader of v1 cannot read the log)."""

WORLD_FRAME = "map"
"""The world frame id."""

EGO_FRAME = "base_link"
"""The ego vehicle's frame id; ``/tf`` ``map -> base_link`` is the ego pose."""

DEFAULT_OBJECTS_TOPIC = "/markers/annotations"
"""Default tracked-object topic."""

TF_TOPIC = "/tf"
"""Topic of the frame transforms."""

LANE_MAP_TOPIC = "/map/lanes"
"""Topic of the goalnet lane map."""

TRAFFIC_LIGHTS_TOPIC = "/map/traffic_lights"
"""Topic of the traffic-light states."""

SCENE_UPDATE_SCHEMA = "foxglove.SceneUpdate"
FRAME_TRANSFORM_SCHEMA = "foxglove.FrameTransform"
FRAME_TRANSFORMS_SCHEMA = "foxglove.FrameTransforms"
LANE_MAP_SCHEMA = "goalnet.LaneMap"
TRAFFIC_LIGHT_STATES_SCHEMA = "goalnet.TrafficLightStates"

SCENE_INFO_METADATA = "scene-info"
"""Metadata record written by nuscenes2mcap; key ``location`` is the nuScenes map name."""

CATEGORY_KEY = "category"
PARKED_KEY = "parked"

LANE_TYPES = ("VEHICLE", "BIKE", "BUS")
STOP_LINE_TYPES = ("STOP_SIGN", "YIELD", "TRAFFIC_LIGHT", "PED_CROSSING", "TURN_STOP")
LIGHT_STATES = ("RED", "YELLOW", "GREEN", "UNKNOWN")

_DRAFT = "https://json-schema.org/draft/2020-12/schema"


def _point() -> dict[str, Any]:
    return {"type": "array", "items": {"type": "number"}, "minItems": 2, "maxItems": 2}


def _polyline(min_items: int) -> dict[str, Any]:
    return {"type": "array", "items": _point(), "minItems": min_items}


def lane_map_schema() -> dict[str, Any]:
    """JSON schema of a ``goalnet.LaneMap`` message (the channel's schema data, encoding ``jsonschema``)."""
    lane = {
        "type": "object",
        "required": ["id", "centerline", "successors"],
        "properties": {
            "id": {"type": "string", "minLength": 1, "description": "lane id, unique in the map"},
            "centerline": {
                **_polyline(1),
                "description": "[[x, y], ...] in metres, world frame, in the direction of travel (one-point "
                "centerlines occur in real maps and are tolerated: the lane is bridged over)",
            },
            "successors": {
                "type": "array",
                "items": {"type": "string"},
                "description": "ids of the lanes continuing this one; ids naming no lane are tolerated",
            },
            "is_intersection": {"type": "boolean", "description": "lane lies in an intersection (absent: unknown)"},
            "lane_type": {
                "enum": list(LANE_TYPES),
                "description": "absent: VEHICLE; vehicle goal paths use VEHICLE and BUS lanes",
            },
        },
    }
    stop_line = {
        "type": "object",
        "required": ["id", "polygon", "type"],
        "properties": {
            "id": {"type": "string", "minLength": 1},
            "polygon": {**_polyline(1), "description": "[[x, y], ...] area vertices, closed implicitly"},
            "type": {"enum": list(STOP_LINE_TYPES)},
        },
    }
    light = {
        "type": "object",
        "required": ["id", "position", "lane_ids"],
        "properties": {
            "id": {"type": "string", "minLength": 1},
            "position": {**_point(), "description": "[x, y] in metres, world frame"},
            "lane_ids": {
                "type": "array",
                "items": {"type": "string"},
                "description": "lanes whose entry the light governs (ids naming no lane are dropped)",
            },
        },
    }
    return {
        "$schema": _DRAFT,
        "$id": f"goalnet.LaneMap/{CONTRACT_VERSION}",
        "title": LANE_MAP_SCHEMA,
        "description": (
            f"Lane graph in the world frame (goalnet MCAP input contract v{CONTRACT_VERSION}). Channel: schema "
            f"{LANE_MAP_SCHEMA}, schema encoding jsonschema, message encoding json, topic {LANE_MAP_TOPIC}, one "
            "message at log start."
        ),
        "type": "object",
        "required": ["map_name", "frame_id", "lanes", "stop_lines", "traffic_lights"],
        "properties": {
            "map_name": {"type": "string"},
            "frame_id": {"const": WORLD_FRAME},
            "lanes": {"type": "array", "items": lane, "minItems": 1},
            "stop_lines": {"type": "array", "items": stop_line},
            "traffic_lights": {"type": "array", "items": light},
        },
    }


def traffic_light_states_schema() -> dict[str, Any]:
    """JSON schema of a ``goalnet.TrafficLightStates`` message (encoding ``jsonschema`` / ``json``)."""
    return {
        "$schema": _DRAFT,
        "$id": f"goalnet.TrafficLightStates/{CONTRACT_VERSION}",
        "title": TRAFFIC_LIGHT_STATES_SCHEMA,
        "description": (
            f"Traffic-light states at the message's log_time (goalnet MCAP input contract v{CONTRACT_VERSION}). "
            f"Channel: schema {TRAFFIC_LIGHT_STATES_SCHEMA}, jsonschema / json, topic {TRAFFIC_LIGHTS_TOPIC}, any "
            "rate. A state holds until the next message naming the light; ids are those of the lane map's "
            "traffic_lights."
        ),
        "type": "object",
        "required": ["states"],
        "properties": {
            "states": {
                "type": "array",
                "items": {
                    "type": "object",
                    "required": ["id", "state"],
                    "properties": {"id": {"type": "string"}, "state": {"enum": list(LIGHT_STATES)}},
                },
            }
        },
    }


def contract_summary() -> dict[str, Any]:
    """The contract's constants, JSON-ready (part of the source description, hence of the build fingerprint)."""
    return {
        "version": CONTRACT_VERSION,
        "world_frame": WORLD_FRAME,
        "ego_frame": EGO_FRAME,
        "objects_schema": SCENE_UPDATE_SCHEMA,
        "lane_map_schema": LANE_MAP_SCHEMA,
        "traffic_light_states_schema": TRAFFIC_LIGHT_STATES_SCHEMA,
        "scene_info_metadata": SCENE_INFO_METADATA,
    }
