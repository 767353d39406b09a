"""Abstract city layouts (nodes and roads) and the mutable drafts the network builder works on."""

from __future__ import annotations

import dataclasses

from goalnet_data.geometry.arcline import ArclinePath
from goalnet_data.map.controls import StopLineType
from goalnet_data.sources.synthetic.network import Control, Turn

LANE_WIDTH_M = 3.5
PARKING_WIDTH_M = 2.4
POCKET_LENGTH_M = 35.0
RING_RADIUS_M = 16.0
ROAD_RADII_M = (400.0, 280.0, 200.0, 150.0, 110.0, 80.0, 60.0, 45.0, 35.0, 25.0, 18.0)


@dataclasses.dataclass(frozen=True)
class NodeDef:
    """A layout node: a junction (or a dead end at the map border when it has one road).

    Attributes:
        x, y: position, metres.
        roundabout: build a roundabout here.
        control: junction control.
    """

    x: float
    y: float
    roundabout: bool = False
    control: Control = Control.NONE


@dataclasses.dataclass(frozen=True)
class RoadDef:
    """A layout road from node ``a`` to node ``b``.

    Attributes:
        a, b: node indices.
        lanes_ab, lanes_ba: lanes per direction (>= 1).
        median_m: width between the two directions.
        bend_a_rad, bend_b_rad: how far the road leaves its nodes off the straight chord (curvy roads).
        pocket_at_a, pocket_at_b: a right-turn-only pocket on the approach arriving at that node.
        parking: roadside parking strip on both sides.
        arterial: a main road (priority at minor-stop junctions).
        carpark: a car park beside the road.
        midblock_crossing: a ped crossing in the middle.
    """

    a: int
    b: int
    lanes_ab: int = 1
    lanes_ba: int = 1
    median_m: float = 0.0
    bend_a_rad: float = 0.0
    bend_b_rad: float = 0.0
    pocket_at_a: bool = False
    pocket_at_b: bool = False
    parking: bool = False
    arterial: bool = False
    carpark: bool = False
    midblock_crossing: bool = False


@dataclasses.dataclass
class LaneDraft:
    """A lane or connector under construction (see :class:`MapLane`)."""

    id: str
    paths: list[ArclinePath]
    is_connector: bool
    junction: int
    road: int
    turn: Turn = Turn.NONE
    right_only: bool = False
    control: StopLineType | None = None
    light: int = -1
    successors: list[str] = dataclasses.field(default_factory=list)


@dataclasses.dataclass
class Approach:
    """One road at a node: its incoming and outgoing lanes there."""

    road: int
    direction: int  # 0: a -> b, 1: b -> a
    incoming: list[str]  # lane ids ending at the mouth, rightmost first (pocket first when present)
    pocket: str | None
    outgoing: list[str]  # lane ids starting at the mouth (the other direction), rightmost first
    angle: float  # direction of the road leaving the node
    half_width: float
    arterial: bool


