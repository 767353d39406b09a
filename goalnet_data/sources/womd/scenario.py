"""A WOMD ``Scenario`` -> tracks, lanes and traffic controls, every field checked.

- **Tracks**: one per ``Track`` (``actor_id`` = its ``id`` as text); ``states`` must be one per
  ``timestamps_seconds`` entry; a state is used where ``valid``; box centre, heading, length and width per
  state (real sizes); ``object_type`` vehicle -> CAR, pedestrian -> PEDESTRIAN, cyclist -> BICYCLE, other and
  unset -> OTHER. The SDC (``sdc_track_index``) is the ego. WOMD has no parked flag (all False).
- **Time**: ``timestamp_us`` = ``timestamps_seconds`` x 1e6 rounded (relative to the scenario, 0 at step 0).
- **Lanes**: ``MapFeature.lane``: polyline, ``exit_lanes`` as successors, type (freeway, surface street,
  undefined -> VEHICLE; bike lane -> BIKE); WOMD has no intersection flag (unknown). A lane with one polyline
  point is bridged over by the lane graph (reported under ``repairs``).
- **Stop signs**: one STOP_SIGN polygon per (stop sign, controlled lane), 1 m along x 3.5 m across the lane,
  centred on the lane's point nearest the sign; a sign naming no lane is put on the nearest lane within
  :data:`STOP_SNAP_M`, else it is a 1 m square at the sign (constructed, like the MCAP copies: WOMD has
  sign positions, not stop lines).
- **Crosswalks**: PED_CROSSING stop-line polygons (the controls of the map context, as before) and the same
  polygons as :attr:`WomdScene.crosswalks` (the Scene's crosswalks: the map context's polygons and the BEV
  crosswalk channel). WOMD has no drivable-area polygons: its road edges are open polylines (``road_edge``,
  not read), so the Scene's drivable areas stay empty.
- **Signals**: ``dynamic_map_states[t].lane_states`` -> one light per signalled lane (id
  ``signal_lane_<lane>``, at its first ``stop_point``) with its state at every step: STOP / ARROW_STOP /
  FLASHING_STOP -> RED, CAUTION / ARROW_CAUTION / FLASHING_CAUTION -> YELLOW, GO / ARROW_GO -> GREEN,
  UNKNOWN or absent at a step -> UNKNOWN.

Problems raise :class:`~goalnet_data.errors.SourceFormatError` naming the file, the record (index and
scenario id) and the field.
"""

from __future__ import annotations

import dataclasses
import math
from typing import Any

import numpy as np
from numpy.typing import NDArray

from goalnet_data.errors import SourceFormatError
from goalnet_data.map.controls import LightState, StopLine, StopLineType, TrafficLight
from goalnet_data.map.lane_graph import LaneGraph, LaneSpec, LaneType
from goalnet_data.scene.categories import AgentCategory
from goalnet_data.scene.tracks import AgentTracks
from goalnet_data.sources.checks import MAX_ABS_COORD_M, check_coordinates, check_index_size

OBJECT_CATEGORIES: dict[str, AgentCategory] = {
    "TYPE_VEHICLE": AgentCategory.CAR,
    "TYPE_PEDESTRIAN": AgentCategory.PEDESTRIAN,
    "TYPE_CYCLIST": AgentCategory.BICYCLE,
    "TYPE_OTHER": AgentCategory.OTHER,
    "TYPE_UNSET": AgentCategory.OTHER,
}
"""WOMD ``Track.ObjectType`` names -> category (WOMD has one vehicle class)."""

_OBJECT_BY_NUMBER = {1: "TYPE_VEHICLE", 2: "TYPE_PEDESTRIAN", 3: "TYPE_CYCLIST", 4: "TYPE_OTHER", 0: "TYPE_UNSET"}
_LANE_TYPE = {0: LaneType.VEHICLE, 1: LaneType.VEHICLE, 2: LaneType.VEHICLE, 3: LaneType.BIKE}
_SIGNAL = {
    0: LightState.UNKNOWN,
    1: LightState.RED,
    2: LightState.YELLOW,
    3: LightState.GREEN,
    4: LightState.RED,
    5: LightState.YELLOW,
    6: LightState.GREEN,
    7: LightState.RED,
    8: LightState.YELLOW,
}
STOP_ALONG_M = 1.0
STOP_ACROSS_M = 3.5
STOP_SNAP_M = 5.0
"""A sign that names no lane is put on the nearest lane within this distance, else drawn as a 1 m square."""


@dataclasses.dataclass(frozen=True)
class ScenarioLimits:
    """Bounds checked before allocation: steps, tracks, map features, points per polyline."""

    max_steps: int = 2_000
    max_tracks: int = 10_000
    max_features: int = 200_000
    max_points: int = 100_000


@dataclasses.dataclass(frozen=True)
class WomdScene:
    """What one Scenario gives.

    Attributes:
        scenario_id: the id.
        tracks: every track on the full 10 Hz grid.
        lanes: the lane graph.
        stop_lines: stop-sign and crosswalk polygons.
        lights: one light per signalled lane.
        crosswalks: crosswalk polygons, (M >= 3, 2) world vertices.
        current_step: ``current_time_index``.
        to_predict: (A,) bool, ``tracks_to_predict``.
        of_interest: (A,) bool, ``objects_of_interest``.
        report: JSON-ready counts.
    """

    scenario_id: str
    tracks: AgentTracks
    lanes: LaneGraph
    stop_lines: tuple[StopLine, ...]
    lights: tuple[TrafficLight, ...]
    current_step: int
    to_predict: NDArray[np.bool_]
    of_interest: NDArray[np.bool_]
    report: dict[str, Any]
    crosswalks: tuple[NDArray[np.float64], ...] = ()


class _Ctx:
    def __init__(self, path: str, record: str) -> None:
        self.path = path
        self.record = record

    def fail(self, field: str, problem: str) -> SourceFormatError:
        return SourceFormatError(self.path, self.record, field, problem)


def _finite(ctx: _Ctx, field: str, *values: float) -> None:
    for v in values:
        if not math.isfinite(v):
            raise ctx.fail(field, f"non-finite value {v}")


def _polyline(ctx: _Ctx, field: str, points: Any, limits: ScenarioLimits) -> NDArray[np.float64]:
    if len(points) > limits.max_points:
        raise ctx.fail(field, f"{len(points)} points, more than {limits.max_points}")
    out = np.array([(p.x, p.y) for p in points], dtype=np.float64).reshape(-1, 2)
    check_coordinates(ctx.path, ctx.record, field, out)
    return out


def _tracks(
    ctx: _Ctx, msg: Any, times_us: NDArray[np.int64], limits: ScenarioLimits
) -> tuple[AgentTracks, dict[str, int]]:
    n_t = len(times_us)
    n_a = len(msg.tracks)
    if n_a > limits.max_tracks:
        raise ctx.fail("tracks", f"{n_a} tracks, more than {limits.max_tracks}")
    if n_a == 0:
        raise ctx.fail("tracks", "no tracks")
    sdc = int(msg.sdc_track_index) if msg.HasField("sdc_track_index") else -1
    if msg.HasField("sdc_track_index") and not 0 <= sdc < n_a:
        raise ctx.fail("sdc_track_index", f"{sdc} is not a track index (0..{n_a - 1})")
    arrays = {k: np.zeros((n_a, n_t)) for k in ("x", "y", "yaw", "length", "width")}
    valid = np.zeros((n_a, n_t), dtype=bool)
    ids: list[str] = []
    cats = np.zeros(n_a, dtype=np.int8)
    counts = {"unset_type": 0, "unknown_type": 0}
    for a, tr in enumerate(msg.tracks):
        field = f"tracks[{a}]"
        if not tr.HasField("id"):
            raise ctx.fail(f"{field}.id", "missing")
        ids.append(str(tr.id))
        name = _OBJECT_BY_NUMBER.get(int(tr.object_type))
        if name is None:
            counts["unknown_type"] += 1
            name = "TYPE_OTHER"
        counts["unset_type"] += name == "TYPE_UNSET"
        cats[a] = OBJECT_CATEGORIES[name].value
        if len(tr.states) != n_t:
            raise ctx.fail(f"{field}.states", f"{len(tr.states)} states for {n_t} timestamps")
        rows = np.array(
            [(st.center_x, st.center_y, st.heading, st.length, st.width, st.valid) for st in tr.states], np.float64
        ).reshape(n_t, 6)
        ok = rows[:, 5] > 0
        vals = rows[ok, :5]
        bad = ~np.isfinite(vals).all(axis=1)
        bad |= ~(np.abs(vals[:, :2]) <= MAX_ABS_COORD_M).all(axis=1)
        bad |= (np.abs(vals[:, 2]) > 1e3) | (vals[:, 3:5].max(axis=1) > 1e3) | ~(vals[:, 3:5] > 0).all(axis=1)
        if bad.any():
            t = int(np.flatnonzero(ok)[np.argmax(bad)])
            x, y, h, length, width = rows[t, :5]
            where = f"{field}.states[{t}]"
            _finite(ctx, where, x, y, h, length, width)
            check_coordinates(ctx.path, ctx.record, where, np.array([x, y]))
            if not (length > 0 and width > 0):
                raise ctx.fail(f"{where}.length", f"box {length} x {width} m is not physical")
            raise ctx.fail(where, f"heading {h} or box {length} x {width} m absurd")
        valid[a] = ok
        for k, name_ in enumerate(("x", "y", "yaw", "length", "width")):
            arrays[name_][a, ok] = vals[:, k]
    if len(set(ids)) != len(ids):
        dup = next(i for i in ids if ids.count(i) > 1)
        raise ctx.fail("tracks.id", f"track id {dup} appears twice")
    is_ego = np.zeros(n_a, dtype=bool)
    if sdc >= 0:
        is_ego[sdc] = True
    tracks = AgentTracks(
        ids=np.array(ids, dtype=np.str_),
        category=cats,
        timestamps_us=times_us,
        valid=valid,
        parked=np.zeros((n_a, n_t), dtype=bool),
        is_ego=is_ego,
        **arrays,
    )
    return tracks, counts


def _stop_polygon(center: NDArray[np.float64], heading: float) -> NDArray[np.float64]:
    c, s = math.cos(heading), math.sin(heading)
    along = np.array([c, s]) * STOP_ALONG_M / 2
    across = np.array([-s, c]) * STOP_ACROSS_M / 2
    out: NDArray[np.float64] = np.stack(
        [center + along + across, center - along + across, center - along - across, center + along - across]
    )
    return out


def _nearest_pose(line: NDArray[np.float64], point: NDArray[np.float64]) -> tuple[NDArray[np.float64], float, float]:
    """The point of a polyline nearest ``point`` (on its segments), the segment's heading and the distance."""
    if len(line) == 1:
        return line[0], 0.0, float(np.hypot(*(line[0] - point)))
    a, b = line[:-1], line[1:]
    d = b - a
    seg2 = np.maximum((d**2).sum(axis=1), 1e-12)
    t = np.clip(((point - a) * d).sum(axis=1) / seg2, 0.0, 1.0)
    foot = a + t[:, None] * d
    dist = np.hypot(*(foot - point).T)
    k = int(np.argmin(dist))
    return foot[k], math.atan2(d[k, 1], d[k, 0]), float(dist[k])


def _nearest_lane(lanes: LaneGraph, point: NDArray[np.float64]) -> tuple[str, float]:
    best, best_d = "", math.inf
    for i, lid in enumerate(lanes.lane_ids):
        _, _, dist = _nearest_pose(lanes.centerline(i), point)
        if dist < best_d:
            best, best_d = lid, dist
    return best, best_d


def parse_scenario(path: str, index: int, data: bytes, limits: ScenarioLimits | None = None) -> WomdScene:
    """Decode and convert one serialized Scenario (see the module docstring).

    Raises:
        SourceFormatError: undecodable bytes or a bad field; names the file, record and field.
    """
    from google.protobuf.message import DecodeError

    from goalnet_data.sources.womd.messages import Scenario

    lim = limits or ScenarioLimits()
    ctx = _Ctx(path, str(index))
    try:
        msg = Scenario.FromString(data)
    except (DecodeError, RecursionError, ValueError) as exc:
        raise ctx.fail("-", f"not a Scenario message: {str(exc)[:120] or type(exc).__name__}") from None
    if not msg.scenario_id:
        raise ctx.fail("scenario_id", "missing")
    ctx.record = f"{index} (scenario {msg.scenario_id})"[:200]
    n_t = len(msg.timestamps_seconds)
    if not 1 <= n_t <= lim.max_steps:
        raise ctx.fail("timestamps_seconds", f"{n_t} timestamps, expected 1..{lim.max_steps}")
    secs = np.array(msg.timestamps_seconds, dtype=np.float64)
    if not np.isfinite(secs).all() or np.abs(secs).max() > 1e9:
        raise ctx.fail("timestamps_seconds", "non-finite or absurd time")
    times_us = np.round(secs * 1e6).astype(np.int64)
    if (np.diff(times_us) <= 0).any():
        raise ctx.fail("timestamps_seconds", "not strictly increasing")
    current = int(msg.current_time_index)
    if not 0 <= current < n_t:
        raise ctx.fail("current_time_index", f"{current} outside 0..{n_t - 1}")
    tracks, counts = _tracks(ctx, msg, times_us, lim)

    if len(msg.map_features) > lim.max_features:
        raise ctx.fail("map_features", f"{len(msg.map_features)} features, more than {lim.max_features}")
    specs: list[LaneSpec] = []
    signs: list[tuple[str, NDArray[np.float64], list[str]]] = []
    crossings: list[StopLine] = []
    for k, mf in enumerate(msg.map_features):
        field = f"map_features[{k}]"
        fid = str(mf.id)
        if mf.HasField("lane"):
            ln = mf.lane
            line = _polyline(ctx, f"{field}.lane.polyline", ln.polyline, lim)
            lane_type = _LANE_TYPE.get(int(ln.type))
            if lane_type is None:
                raise ctx.fail(f"{field}.lane.type", f"unknown lane type {int(ln.type)}")
            specs.append(LaneSpec(fid, line, tuple(str(x) for x in ln.exit_lanes), None, lane_type))
        elif mf.HasField("stop_sign"):
            pos = mf.stop_sign.position
            _finite(ctx, f"{field}.stop_sign.position", pos.x, pos.y)
            check_coordinates(ctx.path, ctx.record, f"{field}.stop_sign.position", np.array([pos.x, pos.y]))
            signs.append((fid, np.array([pos.x, pos.y]), [str(x) for x in mf.stop_sign.lane]))
        elif mf.HasField("crosswalk"):
            poly = _polyline(ctx, f"{field}.crosswalk.polygon", mf.crosswalk.polygon, lim)
            if len(poly) >= 3:
                crossings.append(StopLine(f"crosswalk_{fid}", poly, StopLineType.PED_CROSSING))
    ids = [s.id for s in specs]
    if len(set(ids)) != len(ids):
        dup = next(i for i in ids if ids.count(i) > 1)
        raise ctx.fail("map_features.id", f"lane id {dup} appears twice")
    if not specs:
        raise ctx.fail("map_features", "no lanes")
    check_index_size(ctx.path, ctx.record, [s.centerline for s in specs])
    lanes = LaneGraph.from_specs(specs)

    stops: list[StopLine] = []
    signs_without_lane = 0
    for fid, pos, lane_ids in signs:
        used = [lid for lid in lane_ids if lid in lanes.index_of]
        if not used:
            signs_without_lane += 1
            nearest, dist = _nearest_lane(lanes, pos)
            if dist > STOP_SNAP_M:
                square = pos + 0.5 * np.array([[1.0, 1.0], [-1.0, 1.0], [-1.0, -1.0], [1.0, -1.0]])
                stops.append(StopLine(f"stop_sign_{fid}", square, StopLineType.STOP_SIGN))
                continue
            center, heading, _ = _nearest_pose(lanes.centerline(lanes.index_of[nearest]), pos)
            stops.append(StopLine(f"stop_sign_{fid}", _stop_polygon(center, heading), StopLineType.STOP_SIGN))
        for lid in used:
            center, heading, _ = _nearest_pose(lanes.centerline(lanes.index_of[lid]), pos)
            polygon = _stop_polygon(center, heading)
            stops.append(StopLine(f"stop_sign_{fid}_lane_{lid}", polygon, StopLineType.STOP_SIGN))

    if len(msg.dynamic_map_states) > n_t:
        raise ctx.fail("dynamic_map_states", f"{len(msg.dynamic_map_states)} states for {n_t} timestamps")
    per_lane: dict[str, tuple[NDArray[np.float64], NDArray[np.int8]]] = {}
    unknown_lanes: set[str] = set()
    for t, dms in enumerate(msg.dynamic_map_states):
        for j, ls in enumerate(dms.lane_states):
            lid = str(ls.lane)
            state = _SIGNAL.get(int(ls.state))
            if state is None:
                raise ctx.fail(f"dynamic_map_states[{t}].lane_states[{j}].state", f"unknown state {int(ls.state)}")
            if lid not in lanes.index_of:
                unknown_lanes.add(lid)
                continue
            if lid not in per_lane:
                sp = ls.stop_point
                where = f"dynamic_map_states[{t}].lane_states[{j}].stop_point"
                check_coordinates(ctx.path, ctx.record, where, np.array([sp.x, sp.y]))
                per_lane[lid] = (np.array([sp.x, sp.y]), np.full(n_t, LightState.UNKNOWN.value, dtype=np.int8))
            per_lane[lid][1][t] = state.value
    lights = tuple(
        TrafficLight(f"signal_lane_{lid}", pos, (lid,), times_us.copy(), states)
        for lid, (pos, states) in per_lane.items()
    )
    sdc = np.flatnonzero(tracks.is_ego)
    to_predict = np.zeros(tracks.num_agents, dtype=bool)
    for j, rp in enumerate(msg.tracks_to_predict):
        if not 0 <= rp.track_index < tracks.num_agents:
            raise ctx.fail(f"tracks_to_predict[{j}].track_index", f"{rp.track_index} is not a track index")
        to_predict[rp.track_index] = True
    id_index = {tid: a for a, tid in enumerate(tracks.ids.tolist())}
    of_interest = np.zeros(tracks.num_agents, dtype=bool)
    for oid in msg.objects_of_interest:
        if str(oid) in id_index:
            of_interest[id_index[str(oid)]] = True
    report = {
        "scenario": msg.scenario_id,
        "steps": n_t,
        "current_time_index": current,
        "tracks": tracks.num_agents,
        "sdc_track_id": str(tracks.ids[sdc[0]]) if len(sdc) else None,
        "tracks_to_predict": [str(tracks.ids[a]) for a in np.flatnonzero(to_predict)],
        "objects_of_interest": [str(tracks.ids[a]) for a in np.flatnonzero(of_interest)],
        "lanes": len(lanes),
        "lane_repairs": {
            k: list(v) if isinstance(v, tuple) else v for k, v in dataclasses.asdict(lanes.repairs).items()
        },
        "stop_sign_polygons": len(stops),
        "stop_signs_without_lane": signs_without_lane,
        "crosswalks": len(crossings),
        "signalled_lanes": len(lights),
        "signal_lanes_not_in_map": sorted(unknown_lanes),
        **counts,
    }
    return WomdScene(
        msg.scenario_id, tracks, lanes, tuple(stops + crossings), lights, current, to_predict, of_interest, report,
        tuple(c.polygon for c in crossings),
    )
