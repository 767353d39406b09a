"""The synthetic road network: lanes as arcline pieces, junctions, controls and the polygons of a map.

This module holds the value types of a generated map (:class:`RoadNetwork` and its records). They are
source-format neutral: the nuScenes writer turns them into map-expansion layers, the MCAP writer into its
lane map. Every lane (and junction connector) is a tuple of :class:`ArclinePath` records; its centerline
polyline is the devkit-exact discretization of those records (:meth:`MapLane.poses`).
"""

from __future__ import annotations

import dataclasses
import enum
import hashlib

import numpy as np
from numpy.typing import NDArray

from goalnet_data.geometry.arcline import ArclinePath, discretize_lane
from goalnet_data.geometry.polyline import remove_repeated_points
from goalnet_data.map.controls import StopLineType
from goalnet_data.map.lane_graph import LaneGraph, LaneSpec, LaneType

Array = NDArray[np.float64]

CENTERLINE_RESOLUTION_M = 1.0
"""Resolution at which :meth:`MapLane.centerline` discretizes the arcline paths (devkit ``discretize_lanes``)."""


class CityStyle(enum.Enum):
    """The two city styles (train on one, test on the other: the paper's inter-city experiment, Table 4)."""

    GRID = "grid"
    ORGANIC = "organic"


MAP_NAME_OF_STYLE: dict[CityStyle, str] = {
    CityStyle.GRID: "boston-seaport",
    CityStyle.ORGANIC: "singapore-onenorth",
}
"""nuscenes-devkit only accepts its four location names, so each city style reuses one of them."""

CANVAS_EDGE_M: dict[str, tuple[float, float]] = {
    "boston-seaport": (2979.5, 2118.1),
    "singapore-onenorth": (1585.6, 2025.0),
    "singapore-hollandvillage": (2808.3, 2922.9),
    "singapore-queenstown": (3228.6, 3687.1),
}
"""Map sizes (metres) the devkit hard-codes per location; generated maps lie inside them."""


class JunctionKind(enum.Enum):
    """Kinds of junction, counted in the statistics."""

    T = "t"
    FOUR_WAY = "4-way"
    FIVE_WAY = "5-way"
    SIX_WAY = "6-way"
    ROUNDABOUT = "roundabout"
    MERGE = "merge"
    BEND = "bend"


class Control(enum.Enum):
    """How a junction is controlled."""

    SIGNAL = "signal"
    ALL_STOP = "all_stop"
    MINOR_STOP = "minor_stop"
    YIELD = "yield"
    NONE = "none"


class Turn(enum.Enum):
    """The movement a junction connector makes."""

    NONE = "none"
    STRAIGHT = "straight"
    LEFT = "left"
    RIGHT = "right"
    RING = "ring"


def token(seed: int, kind: str, index: int) -> str:
    """A deterministic hyphenated UUID-like map token (the map expansion's token format)."""
    h = hashlib.md5(f"{seed}:{kind}:{index}".encode()).hexdigest()
    return f"{h[:8]}-{h[8:12]}-{h[12:16]}-{h[16:20]}-{h[20:32]}"


@dataclasses.dataclass(frozen=True)
class MapLane:
    """One lane or junction connector.

    Attributes:
        id: map token.
        paths: arcline paths of the centerline, in driving order, each starting where the previous ends.
        successors: ids of lanes starting where this one ends.
        is_connector: a nuScenes ``lane_connector`` (inside a junction) rather than a ``lane``.
        junction: index into :attr:`RoadNetwork.junctions`, -1 outside junctions.
        road: index into :attr:`RoadNetwork.roads`, -1 for connectors.
        width_m: lane width.
        turn: the movement (connectors), :attr:`Turn.NONE` for lanes.
        right_turn_only: a turn pocket whose only successors turn right.
        stop_control: the stop line governing entry into this lane (connectors), None when uncontrolled.
        light: index into :attr:`RoadNetwork.lights` governing entry, -1 for none.
    """

    id: str
    paths: tuple[ArclinePath, ...]
    successors: tuple[str, ...]
    is_connector: bool
    junction: int
    road: int
    width_m: float
    turn: Turn = Turn.NONE
    right_turn_only: bool = False
    stop_control: StopLineType | None = None
    light: int = -1

    @property
    def length_m(self) -> float:
        """Centerline length (devkit ``length_of_lane``)."""
        return sum(p.length_m for p in self.paths)

    def poses(self, resolution_m: float = CENTERLINE_RESOLUTION_M) -> Array:
        """(N, 3) ``[x, y, yaw]`` devkit-exact discretization, junction poses duplicated as the devkit does."""
        return discretize_lane(self.paths, resolution_m)

    def centerline(self, resolution_m: float = CENTERLINE_RESOLUTION_M) -> Array:
        """(K, 2) centerline: :meth:`poses` xy with repeated (junction) points removed."""
        return remove_repeated_points(self.poses(resolution_m)[:, :2])


@dataclasses.dataclass(frozen=True)
class Junction:
    """A junction (intersection, roundabout, merge or bend).

    Attributes:
        id: map token of its road segment.
        kind: :class:`JunctionKind`.
        control: :class:`Control`.
        center: (2,) centre.
        polygon: (V, 2) outline.
        hole: (H, 2) central island (roundabouts), (0, 2) otherwise.
    """

    id: str
    kind: JunctionKind
    control: Control
    center: Array
    polygon: Array
    hole: Array


@dataclasses.dataclass(frozen=True)
class Road:
    """A road between two junctions: its segment outline and, per direction, its block outline.

    Attributes:
        id: map token of its road segment.
        polygon: (V, 2) outline of the carriageway (both directions).
        blocks: per direction ``(token, polygon (V, 2), from-edge (2, 2), to-edge (2, 2))``.
        divider: (D, 2) centre line between the directions ((0, 2) for none).
        lane_dividers: lines between same-direction lanes.
        arterial: a main road.
    """

    id: str
    polygon: Array
    blocks: tuple[tuple[str, Array, Array, Array], ...]
    divider: Array
    lane_dividers: tuple[Array, ...]
    arterial: bool


@dataclasses.dataclass(frozen=True)
class StopLineRecord:
    """A stop line area in front of the lanes it governs.

    Attributes:
        id: map token.
        type: :class:`StopLineType`.
        polygon: (4, 2) area.
        lane_ids: lanes (connectors) whose entry it governs.
        crossing_ids: ped crossings it protects.
        light_ids: traffic lights it belongs to.
        road: index of the road it lies on (-1 for none).
        direction: index into that road's blocks.
    """

    id: str
    type: StopLineType
    polygon: Array
    lane_ids: tuple[str, ...]
    crossing_ids: tuple[str, ...] = ()
    light_ids: tuple[str, ...] = ()
    road: int = -1
    direction: int = 0


@dataclasses.dataclass(frozen=True)
class LightRecord:
    """A traffic light at a signalised approach.

    Attributes:
        id: map token.
        junction: junction index.
        phase: its phase in the junction's cycle.
        position: (2,) mounting position.
        yaw_rad: direction it faces (towards the approaching traffic).
        lane_ids: connectors whose entry it governs.
        road: road index of the approach.
        direction: block index of the approach.
    """

    id: str
    junction: int
    phase: int
    position: Array
    yaw_rad: float
    lane_ids: tuple[str, ...]
    road: int
    direction: int


@dataclasses.dataclass(frozen=True)
class AreaRecord:
    """A polygon area: ped crossing, walkway or car park.

    Attributes:
        id: map token.
        polygon: (V, 2) outline.
        road: road index (-1 for none).
        orientation_rad: car parks: direction of the parked cars.
        junction: junction index of a crossing at a junction mouth, -1 otherwise.
    """

    id: str
    polygon: Array
    road: int = -1
    orientation_rad: float = 0.0
    junction: int = -1


@dataclasses.dataclass(frozen=True)
class RoadNetwork:
    """A complete generated map.

    Attributes:
        map_name: nuScenes location name it is written under.
        style: :class:`CityStyle`.
        seed: generation seed.
        lanes: lanes and connectors.
        junctions, roads: junction and road records.
        stop_lines, lights: traffic controls; light phases are timed per junction by :attr:`light_cycles`.
        crossings, walkways, carparks: areas.
        light_cycles: per junction ``(offset_s, green_s, yellow_s, all_red_s, num_phases[, main_phase,
            main_green_s])``: the main road's phase, when there is one, is green longer; empty tuple when the
            junction has no signals.
        sidewalks: walking paths (D, 2) along road edges, for pedestrians.
        parking_spots: (P, 3) ``[x, y, yaw]`` of parking places (roadside and car parks).
        parking_in_carpark: (P,) bool, the spot is in a car park.
        parking_road: (P,) int64, the road the spot lies along.
    """

    map_name: str
    style: CityStyle
    seed: int
    lanes: tuple[MapLane, ...]
    junctions: tuple[Junction, ...]
    roads: tuple[Road, ...]
    stop_lines: tuple[StopLineRecord, ...]
    lights: tuple[LightRecord, ...]
    crossings: tuple[AreaRecord, ...]
    walkways: tuple[AreaRecord, ...]
    carparks: tuple[AreaRecord, ...]
    light_cycles: tuple[tuple[float, ...], ...]
    sidewalks: tuple[Array, ...]
    parking_spots: Array
    parking_in_carpark: NDArray[np.bool_]
    parking_road: NDArray[np.int64]

    def lane_specs(self, resolution_m: float = CENTERLINE_RESOLUTION_M) -> list[LaneSpec]:
        """The lanes as :class:`LaneSpec` records, centerlines from the arcline paths (:meth:`MapLane.centerline`)."""
        return [
            LaneSpec(
                id=lane.id,
                centerline=lane.centerline(resolution_m),
                successors=lane.successors,
                is_intersection=lane.junction >= 0
                and self.junctions[lane.junction].kind not in (JunctionKind.MERGE, JunctionKind.BEND),
                lane_type=LaneType.VEHICLE,
            )
            for lane in self.lanes
        ]

    def lane_graph(self) -> LaneGraph:
        """The :class:`LaneGraph` of :meth:`lane_specs`."""
        return LaneGraph.from_specs(self.lane_specs())

    def lane_index(self) -> dict[str, int]:
        """Lane id -> index into :attr:`lanes`."""
        return {lane.id: i for i, lane in enumerate(self.lanes)}
