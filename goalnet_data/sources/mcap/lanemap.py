"""The lane map of a log: a ``goalnet.LaneMap`` message, or a nuScenes map expansion named by ``scene-info``.

Sources, the first present wins (input contract v1):

1. a ``goalnet.LaneMap`` channel: lanes, stop lines and traffic lights are read from its first message
   (:func:`parse_lane_map`; every bad field is a :class:`~goalnet_data.errors.SourceFormatError` naming it);
2. the metadata record ``scene-info`` with key ``location`` (nuscenes2mcap logs): the nuScenes map expansion
   ``<map-root>/expansion/<location>.json`` is read with :mod:`goalnet_data.sources.nuscenes.map_expansion`.
   ``--map-root`` may be the nuScenes ``maps`` folder or the dataroot above it.

Traffic-light states come from ``goalnet.TrafficLightStates`` messages (a state holds until the next report
naming the light). Lane ids of a light that name no lane of the graph (including lanes the graph dropped as
degenerate) are left out and counted. Ids in state messages that name no light are counted and ignored.
"""

from __future__ import annotations

import dataclasses
from collections import Counter
from pathlib import Path
from typing import Any

import numpy as np

from goalnet_data.errors import SourceFormatError
from goalnet_data.limits import DEFAULT_LIMITS, InputLimits, check_at_most, short
from goalnet_data.map import LaneGraph, LaneSpec, LaneType, LightState, StopLine, StopLineType, TrafficLight
from goalnet_data.sources.mcap import contract as C
from goalnet_data.sources.mcap.probe import ChannelInfo


@dataclasses.dataclass(frozen=True)
class LightSpec:
    """A traffic light of the lane map, before states are attached.

    Attributes:
        id: light id.
        position: [x, y].
        lane_ids: lanes it controls, as the map lists them.
    """

    id: str
    position: tuple[float, float]
    lane_ids: tuple[str, ...]


@dataclasses.dataclass(frozen=True)
class LaneMapParts:
    """What a ``goalnet.LaneMap`` message holds.

    Attributes:
        map_name: map name.
        lanes: lane records (repairs happen in :meth:`LaneGraph.from_specs`).
        stop_lines: stop lines.
        lights: traffic lights without states.
    """

    map_name: str
    lanes: tuple[LaneSpec, ...]
    stop_lines: tuple[StopLine, ...]
    lights: tuple[LightSpec, ...]


@dataclasses.dataclass(frozen=True)
class SceneMap:
    """The map a log's scene is on.

    Attributes:
        map_name: map name.
        lanes: the lane graph.
        stop_lines: stop lines.
        traffic_lights: traffic lights with their states over the log.
        report: JSON-ready description of where it came from and what was repaired.
    """

    map_name: str
    lanes: LaneGraph
    stop_lines: tuple[StopLine, ...]
    traffic_lights: tuple[TrafficLight, ...]
    report: dict[str, Any]


class _Fields:
    """Typed field access that names the field in errors."""

    def __init__(self, path: str, record: str, limits: InputLimits = DEFAULT_LIMITS) -> None:
        self.path = path
        self.record = record
        self.limits = limits

    def error(self, field: str, problem: str) -> SourceFormatError:
        return SourceFormatError(self.path, self.record, field, problem)

    def get(self, obj: dict[str, Any], key: str, field: str, kind: type | tuple[type, ...]) -> Any:
        if key not in obj:
            raise self.error(field, "missing")
        v = obj[key]
        if not isinstance(v, kind) or (kind is not bool and isinstance(v, bool)):
            raise self.error(field, f"expected {getattr(kind, '__name__', kind)}, got {type(v).__name__}")
        return v

    def points(self, v: Any, field: str, min_points: int) -> np.ndarray[Any, np.dtype[np.float64]]:
        if not isinstance(v, list) or len(v) < min_points:
            raise self.error(field, f"expected a list of at least {min_points} [x, y] points")
        try:
            arr = np.asarray(v, dtype=np.float64)
        except (TypeError, ValueError) as exc:
            raise self.error(field, f"expected [[x, y], ...] numbers ({exc})") from exc
        if arr.ndim != 2 or arr.shape[1] != 2:
            raise self.error(field, f"expected [[x, y], ...], got shape {arr.shape}")
        if not np.isfinite(arr).all():
            raise self.error(field, "non-finite coordinate")
        lim = self.limits
        check_at_most(float(np.abs(arr).max()), lim.max_coordinate_m, self.path, self.record, field, "|coordinate| (m)")
        return arr

    def lane_points(self, v: Any, field: str) -> np.ndarray[Any, np.dtype[np.float64]]:
        """A centerline, its point count and length checked against the limits (the grid index allocates per m)."""
        if isinstance(v, list):
            check_at_most(len(v), self.limits.max_lane_points, self.path, self.record, field, "centerline points")
        arr = self.points(v, field, 1)
        length = float(np.hypot(*np.diff(arr, axis=0).T).sum()) if len(arr) > 1 else 0.0
        check_at_most(length, self.limits.max_lane_length_m, self.path, self.record, field, "lane length (m)")
        return arr

    def strings(self, v: Any, field: str) -> tuple[str, ...]:
        if not isinstance(v, list) or not all(isinstance(s, str) for s in v):
            raise self.error(field, "expected a list of strings")
        return tuple(v)


def parse_lane_map(obj: Any, path: str, record: str, limits: InputLimits = DEFAULT_LIMITS) -> LaneMapParts:
    """Validate and convert one ``goalnet.LaneMap`` message (see :func:`.contract.lane_map_schema`).

    Raises:
        SourceFormatError: a field is missing, mistyped or out of range (the message names it).
        InputLimitError: (a SourceFormatError) a lane, or the lanes together, exceed ``limits``.
    """
    f = _Fields(path, record, limits)
    if not isinstance(obj, dict):
        raise f.error("<message>", "expected a JSON object")
    map_name = f.get(obj, "map_name", "map_name", str)
    frame_id = f.get(obj, "frame_id", "frame_id", str)
    if frame_id != C.WORLD_FRAME:
        raise f.error("frame_id", f"expected {C.WORLD_FRAME!r}, got {short(frame_id)}")
    lanes_raw = f.get(obj, "lanes", "lanes", list)
    lanes = []
    total_m = 0.0
    total_points = 0
    lo, hi = np.full(2, np.inf), np.full(2, -np.inf)
    for i, ln in enumerate(lanes_raw):
        at = f"lanes[{i}]"
        if not isinstance(ln, dict):
            raise f.error(at, "expected an object")
        lid = f.get(ln, "id", f"{at}.id", str)
        centerline = f.lane_points(ln.get("centerline"), f"{at}.centerline")
        total_points += len(centerline)
        total_m += float(np.hypot(*np.diff(centerline, axis=0).T).sum()) if len(centerline) > 1 else 0.0
        check_at_most(total_points, limits.max_map_points, path, record, f"{at}.centerline", "total centerline points")
        check_at_most(total_m, limits.max_map_lane_length_m, path, record, f"{at}.centerline", "total lane length (m)")
        lo, hi = np.minimum(lo, centerline.min(axis=0)), np.maximum(hi, centerline.max(axis=0))
        extent = float((hi - lo).max())
        check_at_most(extent, limits.max_map_extent_m, path, record, f"{at}.centerline", "map extent (m)")
        succ = f.strings(ln.get("successors", []), f"{at}.successors")
        inter = ln.get("is_intersection")
        if inter is not None and not isinstance(inter, bool):
            raise f.error(f"{at}.is_intersection", f"expected a boolean, got {type(inter).__name__}")
        kind = ln.get("lane_type", "VEHICLE")
        if kind not in C.LANE_TYPES:
            raise f.error(f"{at}.lane_type", f"expected one of {list(C.LANE_TYPES)}, got {short(kind)}")
        lanes.append(LaneSpec(lid, centerline, succ, inter, LaneType[kind]))
    seen: Counter[str] = Counter(ln.id for ln in lanes)
    dup = [k for k, c in seen.items() if c > 1]
    if dup:
        raise f.error("lanes[].id", f"duplicate lane id {dup[0]!r}")
    stops = []
    for i, sl in enumerate(f.get(obj, "stop_lines", "stop_lines", list)):
        at = f"stop_lines[{i}]"
        if not isinstance(sl, dict):
            raise f.error(at, "expected an object")
        sid = f.get(sl, "id", f"{at}.id", str)
        poly = f.points(sl.get("polygon"), f"{at}.polygon", 1)
        kind = sl.get("type")
        if kind not in C.STOP_LINE_TYPES:
            raise f.error(f"{at}.type", f"expected one of {list(C.STOP_LINE_TYPES)}, got {short(kind)}")
        stops.append(StopLine(sid, poly, StopLineType[kind]))
    lights = []
    for i, tl in enumerate(f.get(obj, "traffic_lights", "traffic_lights", list)):
        at = f"traffic_lights[{i}]"
        if not isinstance(tl, dict):
            raise f.error(at, "expected an object")
        tid = f.get(tl, "id", f"{at}.id", str)
        pos = f.points([tl.get("position")], f"{at}.position", 1)[0]
        lights.append(
            LightSpec(tid, (float(pos[0]), float(pos[1])), f.strings(tl.get("lane_ids", []), f"{at}.lane_ids"))
        )
    return LaneMapParts(map_name, tuple(lanes), tuple(stops), tuple(lights))


def attach_states(
    lights: tuple[LightSpec, ...], states: tuple[tuple[int, str, str], ...], graph: LaneGraph
) -> tuple[tuple[TrafficLight, ...], dict[str, int]]:
    """Traffic lights with their state histories; lane ids outside ``graph`` are left out.

    Args:
        lights: the map's lights.
        states: ``(log_time_ns, light id, state name)`` reports.
        graph: the lane graph.

    Returns:
        ``(lights, counts)``: the lights and the counts of dropped lane ids and unknown light ids.
    """
    known = set(graph.lane_ids)
    by_light: dict[str, list[tuple[int, int]]] = {}
    unknown = 0
    ids = {lt.id for lt in lights}
    for t_ns, lid, state in states:
        if lid not in ids:
            unknown += 1
            continue
        by_light.setdefault(lid, []).append((round(t_ns / 1000), LightState[state].value))
    out = []
    dropped = 0
    for lt in lights:
        lanes = tuple(x for x in lt.lane_ids if x in known)
        dropped += len(lt.lane_ids) - len(lanes)
        hist = sorted(by_light.get(lt.id, []), key=lambda p: p[0])
        ts = np.array([p[0] for p in hist], dtype=np.int64)
        st = np.array([p[1] for p in hist], dtype=np.int8)
        out.append(TrafficLight(lt.id, np.array(lt.position), lanes, ts, st))
    return tuple(out), {"light_lane_ids_dropped": dropped, "light_states_unknown_ids": unknown}


def _dataroot(map_root: Path) -> Path | None:
    """The dataroot above ``maps/expansion`` for a ``--map-root`` (the maps folder or the dataroot)."""
    if (map_root / "maps" / "expansion").is_dir():
        return map_root
    if map_root.name == "maps" and (map_root / "expansion").is_dir():
        return map_root.parent
    return None


def locate_nuscenes_map(path: str, location: str, map_root: str | None, found: str) -> Path:
    """The dataroot holding ``maps/expansion/<location>.json`` for a log without a ``goalnet.LaneMap``.

    Args:
        path: the log (for messages).
        location: ``scene-info`` location ("" when the log has none).
        map_root: ``--map-root`` (None when not given).
        found: what the log has instead, for the message.

    Raises:
        SourceFormatError: no location, no ``--map-root``, or no such map file; one line saying what was found.
    """
    if not location:
        raise SourceFormatError(
            path, "log", "lane map",
            f"no usable lane map: no {C.LANE_MAP_SCHEMA} channel and no {C.SCENE_INFO_METADATA} metadata with a "
            f"location; found instead: {found}",
        )  # fmt: skip
    if not map_root:
        raise SourceFormatError(
            path, f"metadata {C.SCENE_INFO_METADATA}", "location",
            f"no usable lane map: no {C.LANE_MAP_SCHEMA} channel, and location {location!r} needs --map-root "
            f"(a nuScenes maps folder with expansion/{location}.json); found instead: {found}",
        )  # fmt: skip
    root = _dataroot(Path(map_root))
    expansion = Path(map_root) / "expansion" if root is None else root / "maps" / "expansion"
    if root is None or not (expansion / f"{location}.json").is_file():
        have = sorted(p.stem for p in expansion.glob("*.json")) if expansion.is_dir() else []
        raise SourceFormatError(
            path, f"metadata {C.SCENE_INFO_METADATA}", "location",
            f"no usable lane map: no {C.LANE_MAP_SCHEMA} channel, and {expansion}/{location}.json does not exist "
            f"(maps there: {', '.join(have) or 'none'}); found instead: {found}",
        )  # fmt: skip
    return root


def resolve_map(
    path: str,
    lane_map: Any,
    lane_map_topic: str,
    light_states: tuple[tuple[int, str, str], ...],
    scene_info: dict[str, str] | None,
    map_root: str | None,
    skipped: tuple[tuple[ChannelInfo, str], ...],
) -> SceneMap:
    """The scene's map from the first source present (see the module docstring).

    Raises:
        SourceFormatError: no usable lane map; the one-line message says what the log has instead.
    """
    if lane_map is not None:
        record = f"{C.LANE_MAP_SCHEMA} message on {lane_map_topic}"
        parts = parse_lane_map(lane_map, path, record)
        graph = LaneGraph.from_specs(parts.lanes)
        if len(graph) == 0:
            raise SourceFormatError(path, record, "lanes", "no lane with two or more distinct centerline points")
        lights, counts = attach_states(parts.lights, light_states, graph)
        rep = graph.repairs
        report = {
            "source": f"{C.LANE_MAP_SCHEMA} on {lane_map_topic}",
            "map_name": parts.map_name,
            "lanes": len(graph),
            "stop_lines": len(parts.stop_lines),
            "traffic_lights": len(lights),
            "light_state_reports": len(light_states),
            "repairs": {
                "dropped_lanes": list(rep.dropped_lanes),
                "repeated_points_removed": rep.repeated_points_removed,
                "unknown_successors": rep.unknown_successors,
            },
            **counts,
        }
        return SceneMap(parts.map_name or Path(path).stem, graph, parts.stop_lines, lights, report)
    location = (scene_info or {}).get("location", "")
    found = "; ".join(f"{ch.label()}: {why}" for ch, why in skipped) or "no other channels"
    root = locate_nuscenes_map(path, location, map_root, found)
    from goalnet_data.sources.nuscenes.map_expansion import load_map_cached

    md = load_map_cached(root, location)
    rep = md.lanes.repairs
    report = {
        "source": f"nuScenes map expansion {md.path} (version {md.version}) via {C.SCENE_INFO_METADATA} location",
        "map_name": location,
        "lanes": len(md.lanes),
        "stop_lines": len(md.stop_lines),
        "traffic_lights": len(md.traffic_lights),
        "light_state_reports": 0,
        "repairs": {
            "dropped_lanes": len(rep.dropped_lanes),
            "repeated_points_removed": rep.repeated_points_removed,
            "unknown_successors": rep.unknown_successors,
        },
    }
    return SceneMap(location, md.lanes, md.stop_lines, md.traffic_lights, report)
