"""The shard schema, declared once in code; ``schemas/*.json`` are generated from it.

One row per (sample, actor). Tensor columns are nested fixed-size lists (shape in the type, e.g. ``(12, 2)`` is
``fixed_size_list<fixed_size_list<float32, 2>, 12>``); per-goal columns are a variable ``list`` of such tensors,
N goals per row, in the same goal order across all ``goal_*`` columns. Coordinates are float32 metres in the
actor frame (origin at the actor's box centre, +x along its heading, +y left) unless a column says otherwise;
path-frame columns are ``[along, cross]`` (paper Eqs. 1-2).

Versioning (semantic): a **major** bump removes, renames or retypes a column or changes its meaning, units or
frame; a **minor** bump adds a column; a **patch** bump changes documentation only. Readers refuse another major
version and ignore columns they do not know. The fingerprint is the sha256 of the canonical JSON of every
column's name, type, nullability and description.
"""

from __future__ import annotations

import dataclasses
import hashlib
import json
from typing import Any

import pyarrow as pa

from goalnet_data.errors import SchemaVersionError

SCHEMA_NAME = "goalnet.actor_sample"
SCHEMA_VERSION = "1.1.0"
METADATA_KEY = b"goalnet"

HISTORY_POINTS = 5  # 2 s at 2 Hz plus the current position
FUTURE_STEPS = 12
GOAL_POINTS = 80
RASTER_SHAPE = (8, 80, 4)
NEIGHBORS = 20


def tensor(value: pa.DataType, shape: tuple[int, ...]) -> pa.DataType:
    """Nested fixed-size lists with the given shape, innermost last."""
    out = value
    for n in reversed(shape):
        out = pa.list_(out, n)
    return out


def ragged(inner: pa.DataType) -> pa.DataType:
    """A variable-length list (one entry per goal)."""
    return pa.list_(inner)


@dataclasses.dataclass(frozen=True)
class Column:
    """One shard column: name, Arrow type, and what it holds (with units and frame)."""

    name: str
    type: pa.DataType
    doc: str
    nullable: bool = False

    def field(self) -> pa.Field:
        """The Arrow field, with the description in its metadata."""
        return pa.field(self.name, self.type, nullable=self.nullable, metadata={b"doc": self.doc.encode()})


F32, F64, I64 = pa.float32(), pa.float64(), pa.int64()

COLUMNS: tuple[Column, ...] = (
    # keys
    Column("scene_id", pa.string(), "source scene id (nuScenes scene token, MCAP log name)"),
    Column("sample_id", pa.string(), "source sample id (nuScenes sample token; MCAP: '<log>@<timestamp_us>')"),
    Column("actor_id", pa.string(), "source actor id (nuScenes instance token, MCAP track id)"),
    Column("timestamp_us", I64, "time of the sample, microseconds"),
    Column("map_name", pa.string(), "map the scene is on"),
    Column("split", pa.string(), "split the row was built for (e.g. train, val, mini_train)"),
    Column(
        "frame_index",
        pa.int32(),
        "index of the sample's frame in its scene (nuScenes: keyframe; MCAP: picked frame of the log window)",
    ),
    # actor state
    Column("world_from_actor", tensor(F64, (3,)), "actor pose in the world frame [x_m, y_m, yaw_rad]"),
    Column("category", pa.int8(), "goalnet_data.scene.AgentCategory value"),
    Column("category_name", pa.string(), "AgentCategory name (CAR, TRUCK, BUS, ...)"),
    Column("length_m", F32, "box length, m"),
    Column("width_m", F32, "box width, m"),
    Column("speed_mps", F32, "speed by backward differences, m/s (0 if unknown)"),
    Column("velocity_xy", tensor(F32, (2,)), "velocity in the actor frame, m/s"),
    Column("acceleration_xy", tensor(F32, (2,)), "acceleration in the actor frame, m/s^2"),
    Column("yaw_rate_rps", F32, "yaw rate, rad/s"),
    Column("velocity_valid", pa.bool_(), "velocity and yaw rate could be estimated"),
    Column("acceleration_valid", pa.bool_(), "acceleration could be estimated"),
    # trajectories
    Column("history_xy", tensor(F32, (HISTORY_POINTS, 2)), "past positions at 2 Hz, oldest first, current last"),
    Column("history_valid", tensor(pa.bool_(), (HISTORY_POINTS,)), "history point observed"),
    Column("future_xy", tensor(F32, (FUTURE_STEPS, 2)), "ground-truth future at t + 0.5 s .. t + 6 s"),
    Column("future_valid", tensor(pa.bool_(), (FUTURE_STEPS,)), "future point observed"),
    Column("rollout_xy", tensor(F32, (FUTURE_STEPS, 2)), "kinematic rollout s0 + v0 t + a0 t^2 / 2 (Sec. 3.3)"),
    # neighbours (the 20 closest other actors, as drawn in the rasters)
    Column("neighbors_xy", tensor(F32, (NEIGHBORS, 2)), "closest other actors' positions, nearest first"),
    Column("neighbors_yaw", tensor(F32, (NEIGHBORS,)), "their headings relative to the actor, rad"),
    Column("neighbors_size", tensor(F32, (NEIGHBORS, 2)), "their box [length_m, width_m]"),
    Column("neighbors_speed", tensor(F32, (NEIGHBORS,)), "their speeds, m/s"),
    Column("neighbors_valid", tensor(pa.bool_(), (NEIGHBORS,)), "slot filled"),
    Column(
        "neighbors_past_xy",
        tensor(F32, (NEIGHBORS, HISTORY_POINTS - 1, 2)),
        "their past positions at 2 Hz (t - 2 s .. t - 0.5 s, oldest first) minus their current neighbors_xy, "
        "actor frame, m (0 where invalid; relative, so still actors compress to nothing)",
    ),
    Column(
        "neighbors_past_valid",
        tensor(pa.bool_(), (NEIGHBORS, HISTORY_POINTS - 1)),
        "their past point observed (all False in an unfilled slot)",
    ),
    # goals (N per row)
    Column("num_goals", pa.int32(), "N, number of goal paths (may be 0)"),
    Column(
        "goals_capped",
        pa.bool_(),
        "some root-to-leaf goal paths are missing: cut by the per-actor cap (GoalConfig.max_paths) or a walk bound",
    ),
    Column("goal_paths_xy", ragged(tensor(F32, (GOAL_POINTS, 2))), "goal paths, point j at along-track j m"),
    Column("goal_paths_valid", ragged(tensor(pa.bool_(), (GOAL_POINTS,))), "path point exists (a prefix)"),
    Column("goal_path_length_m", ragged(F32), "true path length from its start, m"),
    Column("goal_lane_ids", ragged(pa.list_(pa.string())), "lane ids each goal path follows, in order"),
    Column(
        "goal_rasters",
        ragged(tensor(F32, RASTER_SHAPE)),
        "path rasters (8 channels, 80 along, 4 across; encoding in goalnet_data.raster)",
    ),
    Column(
        "goal_rollouts_ac",
        ragged(tensor(F32, (FUTURE_STEPS, 2))),
        "rollout in each path frame [a, c], the path's end segments extended (the edge feature)",
    ),
    Column(
        "future_ac",
        ragged(tensor(F32, (FUTURE_STEPS, 2))),
        "future in each path frame [a, c], end segments extended (0 where invalid): the regression target",
    ),
    Column(
        "goal_max_cross_track_m",
        ragged(F32),
        "max |cross-track| of the future per path, paper's operator (App. A.1; inf: no future)",
    ),
    Column("goal_followed", ragged(pa.bool_()), "auto-label: the actor follows this path (App. A.1)"),
    Column("target_probs", ragged(F32), "target spatial distribution, N goals then the goal-free mode"),
    # local map context (goalnet_data.map_context): the map inside the MapContextConfig window, clipped to it
    Column(
        "map_lane_xy",
        ragged(ragged(tensor(F32, (2,)))),
        "lane centerlines inside the window, resampled (MapContextConfig.lane_spacing_m), each >= 2 points",
    ),
    Column("map_lane_ids", ragged(pa.string()), "lane id of each map lane (repeated for a lane cut in pieces)"),
    Column("map_lane_type", ragged(pa.int8()), "goalnet_data.map.lane_graph.LaneType value of each map lane"),
    Column("map_lane_is_intersection", ragged(pa.bool_()), "map lane lies in an intersection (False: unknown)"),
    Column(
        "map_lane_light",
        ragged(pa.int8()),
        "LightState value of the lights controlling each map lane at the sample (most restrictive; UNKNOWN: none)",
    ),
    Column(
        "map_control_xy",
        ragged(tensor(F32, (2, 2))),
        "traffic controls as segment end points (stop lines; signs and lights as degenerate segments)",
    ),
    Column("map_control_kind", ragged(pa.int8()), "goalnet_data.map_context.ControlKind value of each control"),
    Column("map_polygon_xy", ragged(ragged(tensor(F32, (2,)))), "crosswalk / drivable-area polygons, >= 3 vertices"),
    Column("map_polygon_kind", ragged(pa.int8()), "goalnet_data.map_context.PolygonKind value of each polygon"),
    # selection flags (App. B.1), so filters apply on read
    Column("is_parked", pa.bool_(), "parked at the sample (excluded from training and evaluation)"),
    Column("has_full_future", pa.bool_(), "all 12 future points observed (training needs 6 s of future)"),
    Column("future_displacement_m", F32, "distance from the current to the last future position (0 if unknown)"),
    Column("label_valid", pa.bool_(), "at least one future point observed, so the labels mean something"),
)


def arrow_schema(extra_metadata: dict[str, Any] | None = None) -> pa.Schema:
    """The Arrow schema with the ``goalnet`` metadata key (name, version, fingerprint, plus ``extra_metadata``)."""
    meta = {"name": SCHEMA_NAME, "version": SCHEMA_VERSION, "fingerprint": fingerprint()}
    meta.update(extra_metadata or {})
    return pa.schema([c.field() for c in COLUMNS], metadata={METADATA_KEY: json.dumps(meta, sort_keys=True).encode()})


def describe() -> dict[str, Any]:
    """The schema as JSON-ready data: what ``schemas/actor_sample.schema.json`` holds."""
    return {
        "name": SCHEMA_NAME,
        "version": SCHEMA_VERSION,
        "fingerprint": fingerprint(),
        "columns": [{"name": c.name, "type": str(c.type), "nullable": c.nullable, "doc": c.doc} for c in COLUMNS],
    }


def fingerprint() -> str:
    """sha256 of the canonical JSON of the columns."""
    cols = [[c.name, str(c.type), c.nullable, c.doc] for c in COLUMNS]
    digest = hashlib.sha256(json.dumps(cols, separators=(",", ":")).encode()).hexdigest()
    return f"sha256:{digest}"


def read_metadata(schema: pa.Schema, where: str) -> dict[str, Any]:
    """The ``goalnet`` metadata of a shard schema; checks that its major version is supported.

    Raises:
        SchemaVersionError: no goalnet metadata, another schema name or an unsupported major version.
    """
    raw = (schema.metadata or {}).get(METADATA_KEY)
    if raw is None:
        raise SchemaVersionError(f"{where}: no '{METADATA_KEY.decode()}' schema metadata: not a goalnet shard")
    meta: dict[str, Any] = json.loads(raw)
    check_version(meta.get("name", ""), meta.get("version", ""), where)
    return meta


def check_version(name: str, version: str, where: str) -> None:
    """Refuse another schema name or major version, naming both versions."""
    if name != SCHEMA_NAME:
        raise SchemaVersionError(f"{where}: schema {name!r} is not {SCHEMA_NAME!r}")
    major = version.split(".")[0]
    if major != SCHEMA_VERSION.split(".")[0]:
        raise SchemaVersionError(
            f"{where}: schema version {version} is not supported by this goalnet (supports {SCHEMA_VERSION}: "
            "same major version only)"
        )
