"""The project's own protobuf definitions of the WOMD ``Scenario`` fields goalnet reads.

Built at import with ``descriptor_pb2`` (no generated code, no ``protoc``). Only the fields used are declared;
the parser skips every other field (lidar, camera tokens, road lines, boundaries, ...). Field numbers and wire
types are those of WOMD's ``scenario.proto`` / ``map.proto`` (proto2); enum fields are declared ``int32``
(the same varint on the wire) so that an unknown enum value reaches the reader, which maps or reports it.
Repeated scalars accept both the packed and the unpacked encoding, as every protobuf parser does.
"""

from __future__ import annotations

from typing import Any

from google.protobuf import descriptor_pb2, descriptor_pool, message_factory

PACKAGE = "goalnet.womd"

_T = descriptor_pb2.FieldDescriptorProto
_TYPES = {
    "double": _T.TYPE_DOUBLE,
    "float": _T.TYPE_FLOAT,
    "int32": _T.TYPE_INT32,
    "int64": _T.TYPE_INT64,
    "bool": _T.TYPE_BOOL,
    "string": _T.TYPE_STRING,
}

# message -> [(field name, number, type or message name, repeated)]
FIELDS: dict[str, list[tuple[str, int, str, bool]]] = {
    "ObjectState": [
        ("center_x", 2, "double", False),
        ("center_y", 3, "double", False),
        ("center_z", 4, "double", False),
        ("length", 5, "float", False),
        ("width", 6, "float", False),
        ("height", 7, "float", False),
        ("heading", 8, "float", False),
        ("velocity_x", 9, "float", False),
        ("velocity_y", 10, "float", False),
        ("valid", 11, "bool", False),
    ],
    "Track": [("id", 1, "int32", False), ("object_type", 2, "int32", False), ("states", 3, "ObjectState", True)],
    "MapPoint": [("x", 1, "double", False), ("y", 2, "double", False), ("z", 3, "double", False)],
    "TrafficSignalLaneState": [
        ("lane", 1, "int64", False),
        ("state", 2, "int32", False),
        ("stop_point", 3, "MapPoint", False),
    ],
    "DynamicMapState": [("lane_states", 1, "TrafficSignalLaneState", True)],
    "RequiredPrediction": [("track_index", 1, "int32", False), ("difficulty", 2, "int32", False)],
    "LaneCenter": [
        ("speed_limit_mph", 1, "double", False),
        ("type", 2, "int32", False),
        ("interpolating", 3, "bool", False),
        ("polyline", 8, "MapPoint", True),
        ("entry_lanes", 9, "int64", True),
        ("exit_lanes", 10, "int64", True),
    ],
    "StopSign": [("lane", 1, "int64", True), ("position", 2, "MapPoint", False)],
    "Crosswalk": [("polygon", 1, "MapPoint", True)],
    "MapFeature": [
        ("id", 1, "int64", False),
        ("lane", 3, "LaneCenter", False),
        ("stop_sign", 7, "StopSign", False),
        ("crosswalk", 8, "Crosswalk", False),
    ],
    "Scenario": [
        ("timestamps_seconds", 1, "double", True),
        ("tracks", 2, "Track", True),
        ("objects_of_interest", 4, "int32", True),
        ("scenario_id", 5, "string", False),
        ("sdc_track_index", 6, "int32", False),
        ("dynamic_map_states", 7, "DynamicMapState", True),
        ("map_features", 8, "MapFeature", True),
        ("current_time_index", 10, "int32", False),
        ("tracks_to_predict", 11, "RequiredPrediction", True),
    ],
}

OBJECT_TYPES = {0: "TYPE_UNSET", 1: "TYPE_VEHICLE", 2: "TYPE_PEDESTRIAN", 3: "TYPE_CYCLIST", 4: "TYPE_OTHER"}
LANE_TYPES = {0: "TYPE_UNDEFINED", 1: "TYPE_FREEWAY", 2: "TYPE_SURFACE_STREET", 3: "TYPE_BIKE_LANE"}
SIGNAL_STATES = {
    0: "LANE_STATE_UNKNOWN",
    1: "LANE_STATE_ARROW_STOP",
    2: "LANE_STATE_ARROW_CAUTION",
    3: "LANE_STATE_ARROW_GO",
    4: "LANE_STATE_STOP",
    5: "LANE_STATE_CAUTION",
    6: "LANE_STATE_GO",
    7: "LANE_STATE_FLASHING_STOP",
    8: "LANE_STATE_FLASHING_CAUTION",
}


def file_descriptor() -> descriptor_pb2.FileDescriptorProto:
    """The ``goalnet/womd.proto`` file descriptor."""
    fd = descriptor_pb2.FileDescriptorProto(name="goalnet/womd.proto", package=PACKAGE, syntax="proto2")
    for msg_name, fields in FIELDS.items():
        msg = fd.message_type.add(name=msg_name)
        for name, number, kind, repeated in fields:
            f = msg.field.add(name=name, number=number)
            f.label = _T.LABEL_REPEATED if repeated else _T.LABEL_OPTIONAL
            if kind in _TYPES:
                f.type = _TYPES[kind]
            else:
                f.type = _T.TYPE_MESSAGE
                f.type_name = f".{PACKAGE}.{kind}"
    return fd


def _classes() -> dict[str, Any]:
    pool = descriptor_pool.DescriptorPool()
    pool.Add(file_descriptor())
    return {name: message_factory.GetMessageClass(pool.FindMessageTypeByName(f"{PACKAGE}.{name}")) for name in FIELDS}


CLASSES = _classes()
Scenario: Any = CLASSES["Scenario"]
"""The Scenario message class (``Scenario.FromString(data)``)."""
