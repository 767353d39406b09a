"""nuScenes map expansion v1.3 (``maps/expansion/<map_name>.json``) -> lane graph and traffic controls.

What is read, and the rules used:

- **Lanes**: every ``lane`` and ``lane_connector`` record is one lane of the :class:`LaneGraph`, with the
  record token as id. Its centerline comes from its ``arcline_path_3`` entry
  (:mod:`goalnet_data.geometry.arcline`): each path is sampled at ``ceil(L / resolution_m) + 1`` evenly
  spaced points (the devkit's ``discretize`` rule, spacing ``h <= resolution_m``, default 0.25 m) and
  junction duplicates are dropped. The chord error is bounded by the sagitta ``h^2 / (8 R)``: < 1 mm for
  R >= 8 m at 0.25 m (the polyline is also about ``h^3 / (24 R^2)`` shorter per chord: 0.4 mm on a 90-degree,
  10 m-radius turn). For exactly spaced points use :attr:`MapData.arclines` with
  :func:`goalnet_data.geometry.arcline.sample_lane`.
- **Successors**: ``connectivity[token]["outgoing"]``; tokens naming no lane are tolerated and counted by
  :meth:`LaneGraph.from_specs`. A lane missing from ``connectivity`` has no successors.
- **lane_type**: ``CAR`` -> VEHICLE, ``BIKE`` -> BIKE, ``BUS`` -> BUS; a missing field means CAR.
- **is_intersection**: lane connectors are intersection lanes (True). A lane is True when the midpoint (by
  arc length) of its centerline lies in the polygon of a ``road_segment`` with ``is_intersection`` true,
  False otherwise; when the map has no road segments at all, lanes are unknown (None).
- **Stop lines**: one :class:`StopLine` per ``stop_line`` record, polygon from its ``polygon_token``'s
  exterior nodes, type from ``stop_line_type`` (STOP_SIGN, YIELD, TRAFFIC_LIGHT, PED_CROSSING, TURN_STOP).
- **Traffic lights**: position = ``pose.tx, pose.ty``; the controlled lanes are the lane connectors whose
  first centerline point lies within :data:`STOP_LINE_TOLERANCE_M` of the polygon of a stop line that
  lists the light in ``traffic_light_tokens`` (the stop line a vehicle waits at before entering those
  connectors). No states: nuScenes has none, so every light reads ``LightState.UNKNOWN``.
- **Crosswalks and drivable area**: ``ped_crossing`` and ``drivable_area`` polygons (holes bridged into one
  ring), :mod:`goalnet_data.sources.nuscenes.map_polygons`; optional layers (absent: none).

The map name is any ``<name>.json`` under ``maps/expansion/`` (not only the devkit's four). Bad input
raises :class:`~goalnet_data.errors.SourceFormatError` naming the file, record token and field: missing
layers, an old version, lanes without arcline paths, malformed arcline records, NaN/inf coordinates,
dangling node / polygon / traffic-light tokens, unknown types.
"""

from __future__ import annotations

import dataclasses
import functools
import logging
import math
from collections.abc import Mapping
from pathlib import Path
from typing import Any

import numpy as np
from numpy.typing import NDArray

from goalnet_data.errors import MapError, SourceFormatError
from goalnet_data.geometry.arcline import SHAPES, ArclinePath, lane_centerline, num_points
from goalnet_data.geometry.polygon import distance_to_polygon, points_in_polygon
from goalnet_data.limits import DEFAULT_LIMITS, InputLimits, check_at_most, short
from goalnet_data.map import LaneGraph, LaneSpec, LaneType, StopLine, StopLineType, TrafficLight
from goalnet_data.sources.nuscenes.jsonstream import load_json
from goalnet_data.sources.nuscenes.map_polygons import load_polygons
from goalnet_data.sources.nuscenes.records import RecordReader

logger = logging.getLogger(__name__)

EXPANSION_DIR = Path("maps") / "expansion"
"""Map expansion folder, relative to the dataroot."""

MIN_VERSION = (1, 3)
"""Oldest map expansion version read (``arcline_path_3`` appeared in 1.3)."""

DEFAULT_RESOLUTION_M = 0.25
"""Default largest centerline point spacing, metres (see the module docstring for the error bound)."""

STOP_LINE_TOLERANCE_M = 1.0
"""How far a lane connector's start may lie from a traffic-light stop line and still be controlled."""

REQUIRED_LAYERS = (
    "node",
    "polygon",
    "lane",
    "lane_connector",
    "road_segment",
    "stop_line",
    "traffic_light",
    "arcline_path_3",
    "connectivity",
)
"""Top-level keys the reader needs (the devkit needs all 19; unused layers may be absent here)."""

_LANE_TYPES = {"CAR": LaneType.VEHICLE, "BIKE": LaneType.BIKE, "BUS": LaneType.BUS}


@dataclasses.dataclass(frozen=True)
class MapData:
    """One map: lane graph, traffic controls and the raw arclines.

    Attributes:
        name: map name (the log location, e.g. ``singapore-onenorth``).
        path: the map expansion file.
        version: its ``version`` string.
        lanes: :class:`LaneGraph` of lanes and lane connectors (ids = tokens).
        stop_lines: all stop lines.
        traffic_lights: all traffic lights (no states).
        arclines: token -> arcline paths, for every lane and lane connector that has them.
        lane_tokens: ``lane`` record tokens, in file order.
        connector_tokens: ``lane_connector`` record tokens, in file order.
        outgoing: token -> outgoing tokens as the file lists them (before graph repairs).
        resolution_m: centerline resolution used for :attr:`lanes`.
        lanes_without_arclines: lanes / connectors left out for want of arcline paths (only with
            ``skip_lanes_without_arclines``).
        crosswalks: ``ped_crossing`` polygons, (M, 2) world rings.
        drivable_areas: ``drivable_area`` polygons, (M, 2) world rings, holes bridged in (even-odd fill).
    """

    name: str
    path: Path
    version: str
    lanes: LaneGraph
    stop_lines: tuple[StopLine, ...]
    traffic_lights: tuple[TrafficLight, ...]
    arclines: Mapping[str, tuple[ArclinePath, ...]]
    lane_tokens: tuple[str, ...]
    connector_tokens: tuple[str, ...]
    outgoing: Mapping[str, tuple[str, ...]]
    resolution_m: float
    lanes_without_arclines: tuple[str, ...] = ()
    crosswalks: tuple[NDArray[np.float64], ...] = ()
    drivable_areas: tuple[NDArray[np.float64], ...] = ()


def available_maps(dataroot: str | Path) -> tuple[str, ...]:
    """Names of the map expansion files under ``<dataroot>/maps/expansion`` (sorted)."""
    folder = Path(dataroot) / EXPANSION_DIR
    return tuple(sorted(p.stem for p in folder.glob("*.json"))) if folder.is_dir() else ()


def map_path(dataroot: str | Path, map_name: str) -> Path:
    """``<dataroot>/maps/expansion/<map_name>.json``, which must exist.

    Raises:
        SourceFormatError: no such map.
    """
    path = Path(dataroot) / EXPANSION_DIR / f"{map_name}.json"
    try:
        found = bool(map_name) and "/" not in map_name and "\0" not in map_name and path.is_file()
    except OSError:  # a name too long for the file system
        found = False
    if not found:
        known = ", ".join(available_maps(dataroot)) or "none"
        raise SourceFormatError(
            str(Path(dataroot) / EXPANSION_DIR), map_name, "map_name", f"unknown map (available: {known})"
        )
    return path


@functools.lru_cache(maxsize=8)
def _cached(dataroot: str, map_name: str, resolution_m: float, skip_lanes_without_arclines: bool) -> MapData:
    return load_map(dataroot, map_name, resolution_m, skip_lanes_without_arclines=skip_lanes_without_arclines)


def load_map_cached(
    dataroot: str | Path,
    map_name: str,
    resolution_m: float = DEFAULT_RESOLUTION_M,
    *,
    skip_lanes_without_arclines: bool = False,
) -> MapData:
    """:func:`load_map`, cached per process by its arguments; a dataset has <= 4 maps."""
    return _cached(str(Path(dataroot).resolve()), map_name, float(resolution_m), skip_lanes_without_arclines)


def _parse_version(text: str) -> tuple[int, ...]:
    try:
        return tuple(int(x) for x in text.split("."))
    except ValueError:
        return ()


class _PointBudget:
    """Lane lengths and the points their discretization will allocate, checked against the limits first."""

    def __init__(self, path: str, resolution_m: float, limits: InputLimits) -> None:
        self.path = path
        self.resolution_m = resolution_m
        self.limits = limits
        self.length_m = 0.0
        self.points = 0

    def add_lane(self, token: str, paths: tuple[ArclinePath, ...]) -> None:
        lim = self.limits
        length = sum(p.length_m for p in paths)  # each part is finite; the sum may not be
        check_at_most(
            length, lim.max_lane_length_m, self.path, token, "arcline_path_3.segment_length", "lane length (m)"
        )
        points = sum(num_points(p.length_m, self.resolution_m) for p in paths)
        check_at_most(points, lim.max_lane_points, self.path, token, "arcline_path_3", "centerline points")
        self.length_m += length
        self.points += points
        check_at_most(
            self.length_m, lim.max_map_lane_length_m, self.path, token, "arcline_path_3", "total lane length (m)"
        )
        check_at_most(self.points, lim.max_map_points, self.path, token, "arcline_path_3", "total centerline points")


_NUMBER_TYPES = (float, int)
"""JSON number types (``type(v) in``: a bool is not a coordinate)."""


class _MapParser:
    def __init__(self, path: Path, data: Any, limits: InputLimits = DEFAULT_LIMITS) -> None:
        self.path = path
        self.limits = limits
        self.rd = RecordReader(path)
        if not isinstance(data, dict):
            raise SourceFormatError(str(path), "-", "-", f"expected a JSON object, got {type(data).__name__}")
        self.data: dict[str, Any] = data
        for key in REQUIRED_LAYERS:
            if key not in data:
                raise SourceFormatError(str(path), "-", key, "missing layer")
        kinds = {"arcline_path_3": dict, "connectivity": dict}
        for key in REQUIRED_LAYERS:
            want = kinds.get(key, list)
            if not isinstance(data[key], want):
                raise SourceFormatError(str(path), "-", key, f"expected a JSON {'object' if want is dict else 'list'}")
        version = data.get("version", "1.0")
        if not isinstance(version, str) or _parse_version(version) < MIN_VERSION:
            raise SourceFormatError(str(path), "-", "version", f"map expansion version {version!r} < 1.3")
        self.version = version
        self.nodes = self._nodes()
        self.polygons: dict[str, list[str]] = {}
        for i, rec in enumerate(data["polygon"]):
            r = self.rd.obj(rec, i)
            self.polygons[self.rd.str_(r, i, "token")] = self.rd.str_list(r, i, "exterior_node_tokens")

    def _nodes(self) -> dict[str, tuple[float, float]]:
        out: dict[str, tuple[float, float]] = {}
        limit = self.limits.max_coordinate_m
        for i, rec in enumerate(self.data["node"]):
            try:  # fast path for a well-formed node; anything else goes through the checked reader below
                tok, x, y = rec["token"], rec["x"], rec["y"]
                if type(tok) is not str or type(x) not in _NUMBER_TYPES or type(y) not in _NUMBER_TYPES:
                    raise TypeError
                xy = (float(x), float(y))
                if not (abs(xy[0]) <= limit and abs(xy[1]) <= limit and math.isfinite(xy[0]) and math.isfinite(xy[1])):
                    raise TypeError
            except (KeyError, TypeError, OverflowError):
                tok, xy = self._node_checked(rec, i)
            out[tok] = xy
        return out

    def _node_checked(self, rec: Any, i: int) -> tuple[str, tuple[float, float]]:
        """One node through the record reader: the error naming the field (or the node, when it is fine)."""
        r = self.rd.obj(rec, i)
        xy = (self.rd.float_(r, i, "x"), self.rd.float_(r, i, "y"))
        tok = self.rd.str_(r, i, "token")
        for k, v in zip("xy", xy, strict=True):
            check_at_most(abs(v), self.limits.max_coordinate_m, str(self.path), tok, k, "|coordinate| (m)")
        return tok, xy

    def polygon(self, layer: str, record: dict[str, Any], index: int) -> NDArray[np.float64]:
        """(V, 2) exterior of the polygon a record points at via ``polygon_token``."""
        tok = self.rd.str_(record, index, "polygon_token")
        nodes = self.polygons.get(tok)
        if nodes is None:
            raise self.rd.error(record, index, "polygon_token", f"dangling token {tok!r}: no such polygon ({layer})")
        pts = []
        for n in nodes:
            xy = self.nodes.get(n)
            if xy is None:
                raise SourceFormatError(str(self.path), tok, "exterior_node_tokens", f"dangling node token {n!r}")
            pts.append(xy)
        return np.array(pts, dtype=np.float64).reshape(-1, 2)

    def arclines(self, token: str, layer: str) -> tuple[ArclinePath, ...]:
        entry = self.data["arcline_path_3"].get(token)
        if not entry:
            raise SourceFormatError(str(self.path), token, "arcline_path_3", f"{layer} without arcline paths")
        if not isinstance(entry, list):
            raise SourceFormatError(str(self.path), token, "arcline_path_3", "expected a list of arcline paths")
        return tuple(self._arcline(token, k, p) for k, p in enumerate(entry))

    def _arcline(self, token: str, k: int, rec: Any) -> ArclinePath:
        where = f"arcline_path_3[{k}]"

        def err(field: str, problem: str) -> SourceFormatError:
            return SourceFormatError(str(self.path), token, f"{where}.{field}", problem)

        if not isinstance(rec, dict):
            raise err("-", "expected a JSON object")
        values: dict[str, Any] = {}
        for field, n in (("start_pose", 3), ("segment_length", 3)):
            v = rec.get(field)
            if not isinstance(v, list) or len(v) != n or not all(_is_number(x) for x in v):
                raise err(field, f"expected {n} numbers, got {short(v)}")
            if not all(math.isfinite(x) for x in v):
                raise err(field, f"non-finite value in {short(v)}")
            values[field] = tuple(float(x) for x in v)
        for x in values["start_pose"][:2]:
            lim = self.limits.max_coordinate_m
            check_at_most(abs(x), lim, str(self.path), token, f"{where}.start_pose", "|x|, |y| (m)")
        if any(x < 0 for x in values["segment_length"]):
            raise err("segment_length", f"negative length in {values['segment_length']!r}")
        total = sum(values["segment_length"])  # parts are finite, their sum may overflow: bound it here
        lim = self.limits.max_lane_length_m
        check_at_most(total, lim, str(self.path), token, f"{where}.segment_length", "lane length (m)")
        shape = rec.get("shape")
        if shape not in SHAPES:
            raise err("shape", f"expected one of {SHAPES}, got {short(shape)}")
        radius: Any = rec.get("radius")
        if not _is_number(radius) or not math.isfinite(radius) or radius <= 0:
            raise err("radius", f"expected a finite number > 0, got {short(radius)}")
        return ArclinePath(values["start_pose"], shape, float(radius), values["segment_length"])

    def outgoing(self, token: str) -> tuple[str, ...]:
        entry = self.data["connectivity"].get(token)
        if entry is None:
            return ()
        out = entry.get("outgoing") if isinstance(entry, dict) else None
        if not isinstance(out, list) or not all(isinstance(t, str) for t in out):
            raise SourceFormatError(str(self.path), token, "connectivity.outgoing", "expected a list of tokens")
        return tuple(out)


def _is_number(v: Any) -> bool:
    return isinstance(v, (int, float)) and not isinstance(v, bool)


def load_map(
    dataroot: str | Path,
    map_name: str,
    resolution_m: float = DEFAULT_RESOLUTION_M,
    *,
    skip_lanes_without_arclines: bool = False,
    limits: InputLimits = DEFAULT_LIMITS,
) -> MapData:
    """Read one map expansion file (see the module docstring for the rules).

    Args:
        dataroot: the nuScenes dataroot.
        map_name: a ``<name>.json`` under ``maps/expansion``.
        resolution_m: largest centerline point spacing, metres, > 0.
        skip_lanes_without_arclines: instead of raising, leave out lanes and connectors whose
            ``arcline_path_3`` entry is missing or empty; the lane graph bridges over them (their
            predecessors get their successors) and lists them in ``repairs.dropped_lanes``, and
            :attr:`MapData.lanes_without_arclines` names them. Malformed arcline records still raise.
        limits: resource bounds, checked before the centerlines are discretized (lane length, points per lane
            and per map, coordinates, JSON depth).

    Returns:
        :class:`MapData`.

    Raises:
        SourceFormatError: unknown map or bad content.
        InputLimitError: (a SourceFormatError) the map asks for more than ``limits`` allow.
        MapError: the map has lanes but none with two distinct centerline points.
        ValueError: ``resolution_m`` is not > 0.
    """
    if not resolution_m > 0:
        raise ValueError(f"load_map: resolution_m must be > 0, got {resolution_m}")
    path = map_path(dataroot, map_name)
    mp = _MapParser(path, load_json(path, max_depth=limits.max_json_depth), limits)
    rd = mp.rd
    budget = _PointBudget(str(path), resolution_m, limits)
    arclines: dict[str, tuple[ArclinePath, ...]] = {}
    centerlines: dict[str, NDArray[np.float64]] = {}
    lane_types: dict[str, LaneType] = {}
    lane_tokens: list[str] = []
    connector_tokens: list[str] = []
    missing: list[str] = []
    for layer, tokens in (("lane", lane_tokens), ("lane_connector", connector_tokens)):
        for i, rec in enumerate(mp.data[layer]):
            r = rd.obj(rec, i)
            tok = rd.str_(r, i, "token", allow_empty=False)
            if tok in lane_types:
                raise rd.error(r, i, "token", "duplicate lane / lane_connector token")
            kind = r.get("lane_type", "CAR") if layer == "lane" else "CAR"
            if not isinstance(kind, str) or kind not in _LANE_TYPES:
                raise rd.error(
                    r, i, "lane_type", f"unknown lane type {short(kind)}; expected one of {sorted(_LANE_TYPES)}"
                )
            lane_types[tok] = _LANE_TYPES[kind]
            tokens.append(tok)
            if skip_lanes_without_arclines and not mp.data["arcline_path_3"].get(tok):
                missing.append(tok)
                centerlines[tok] = np.zeros((0, 2))
                continue
            arclines[tok] = mp.arclines(tok, layer)
            budget.add_lane(tok, arclines[tok])
            centerlines[tok] = lane_centerline(arclines[tok], resolution_m)[:, :2]
    drawn = [c for c in centerlines.values() if len(c)]
    if drawn:
        lo = np.min([c.min(axis=0) for c in drawn], axis=0)
        hi = np.max([c.max(axis=0) for c in drawn], axis=0)
        extent = float((hi - lo).max())
        check_at_most(extent, limits.max_map_extent_m, str(path), "-", "arcline_path_3", "map extent (m)")
    intersections = _intersection_polygons(mp)
    specs: list[LaneSpec] = []
    for tok in lane_tokens + connector_tokens:
        is_connector = len(specs) >= len(lane_tokens)
        inter: bool | None = True if is_connector else _lane_in_intersection(centerlines[tok], intersections)
        specs.append(LaneSpec(tok, centerlines[tok], mp.outgoing(tok), inter, lane_types[tok]))
    graph = LaneGraph.from_specs(specs)
    if specs and len(graph) == 0:
        raise MapError(f"{path}: record -: field arcline_path_3: no lane with two or more distinct centerline points")
    stop_lines, light_lines = _stop_lines(mp)
    lights = _traffic_lights(mp, light_lines, connector_tokens, centerlines, set(graph.lane_ids))
    crosswalks, drivable = load_polygons(path, mp.data, mp.nodes, limits)
    rep = graph.repairs
    logger.info(
        "%s: %d lanes, %d connectors, %d stop lines, %d lights, %d crosswalks, %d drivable-area polygons; "
        "repairs: %d dropped, %d unknown successors",
        path, len(lane_tokens), len(connector_tokens), len(stop_lines), len(lights), len(crosswalks), len(drivable),
        len(rep.dropped_lanes), rep.unknown_successors,
    )  # fmt: skip
    return MapData(
        name=map_name,
        path=path,
        version=mp.version,
        lanes=graph,
        stop_lines=stop_lines,
        traffic_lights=lights,
        arclines=arclines,
        lane_tokens=tuple(lane_tokens),
        connector_tokens=tuple(connector_tokens),
        outgoing={tok: mp.outgoing(tok) for tok in lane_types},
        resolution_m=float(resolution_m),
        lanes_without_arclines=tuple(missing),
        crosswalks=crosswalks,
        drivable_areas=drivable,
    )


def _intersection_polygons(mp: _MapParser) -> list[tuple[NDArray[np.float64], NDArray[np.float64]]] | None:
    """(polygon, bbox) of intersection road segments; None when the map has no road segments."""
    records = mp.data["road_segment"]
    if not records:
        return None
    out = []
    for i, rec in enumerate(records):
        r = mp.rd.obj(rec, i)
        if mp.rd.bool_(r, i, "is_intersection"):
            poly = mp.polygon("road_segment", r, i)
            if len(poly) >= 3:
                out.append((poly, np.concatenate([poly.min(axis=0), poly.max(axis=0)])))
    return out


def _lane_in_intersection(
    centerline: NDArray[np.float64], polygons: list[tuple[NDArray[np.float64], NDArray[np.float64]]] | None
) -> bool | None:
    if polygons is None:
        return None
    seg = np.hypot(*np.diff(centerline, axis=0).T)
    cum = np.concatenate([[0.0], np.cumsum(seg)])
    mid = np.array([np.interp(cum[-1] / 2, cum, centerline[:, k]) for k in range(2)])
    for poly, box in polygons:
        if box[0] <= mid[0] <= box[2] and box[1] <= mid[1] <= box[3] and points_in_polygon(mid[None], poly)[0]:
            return True
    return False


def _stop_lines(mp: _MapParser) -> tuple[tuple[StopLine, ...], dict[str, list[NDArray[np.float64]]]]:
    """Stop lines, and light token -> polygons of the stop lines that list the light."""
    rd = mp.rd
    light_tokens = set()
    for i, rec in enumerate(mp.data["traffic_light"]):
        light_tokens.add(rd.str_(rd.obj(rec, i), i, "token"))
    out = []
    by_light: dict[str, list[NDArray[np.float64]]] = {}
    for i, rec in enumerate(mp.data["stop_line"]):
        r = rd.obj(rec, i)
        tok = rd.str_(r, i, "token", allow_empty=False)
        kind = rd.str_(r, i, "stop_line_type")
        if kind not in StopLineType.__members__:
            raise rd.error(
                r, i, "stop_line_type", f"unknown type {short(kind)}; expected one of {list(StopLineType.__members__)}"
            )
        poly = mp.polygon("stop_line", r, i)
        if len(poly) == 0:
            raise rd.error(r, i, "polygon_token", "stop line polygon without nodes")
        out.append(StopLine(tok, poly, StopLineType[kind]))
        for light in rd.str_list(r, i, "traffic_light_tokens") if "traffic_light_tokens" in r else []:
            if light not in light_tokens:
                raise rd.error(r, i, "traffic_light_tokens", f"dangling token {light!r}: no such traffic_light")
            by_light.setdefault(light, []).append(poly)
    return tuple(out), by_light


def _traffic_lights(
    mp: _MapParser,
    light_lines: dict[str, list[NDArray[np.float64]]],
    connector_tokens: list[str],
    centerlines: dict[str, NDArray[np.float64]],
    graph_ids: set[str],
) -> tuple[TrafficLight, ...]:
    rd = mp.rd
    connector_tokens = [t for t in connector_tokens if len(centerlines[t])]
    starts = (
        np.array([centerlines[t][0] for t in connector_tokens], dtype=np.float64)
        if connector_tokens
        else np.zeros((0, 2))
    )
    out = []
    for i, rec in enumerate(mp.data["traffic_light"]):
        r = rd.obj(rec, i)
        tok = rd.str_(r, i, "token", allow_empty=False)
        pose = rd.get(r, i, "pose")
        if not isinstance(pose, dict):
            raise rd.error(r, i, "pose", f"expected an object with tx, ty, got {short(pose)}")
        xy = [rd.finite(r, i, f"pose.{k}", pose.get(k)) for k in ("tx", "ty")]
        controlled: list[str] = []
        for poly in light_lines.get(tok, []):
            if len(starts):
                near = distance_to_polygon(starts, poly) <= STOP_LINE_TOLERANCE_M
                controlled.extend(connector_tokens[k] for k in np.flatnonzero(near))
        lane_ids = tuple(t for t in dict.fromkeys(controlled) if t in graph_ids)
        out.append(TrafficLight(tok, np.array(xy), lane_ids))
    return tuple(out)
