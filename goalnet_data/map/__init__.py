"""Lane graph with spatial index, and traffic controls."""

from goalnet_data.map.controls import LightState, StopLine, StopLineType, TrafficLight
from goalnet_data.map.lane_graph import LaneGraph, LaneGraphRepairs, LaneSpec, LaneType
from goalnet_data.map.spatial_index import NearbyPolylines, SegmentGrid

__all__ = [
    "LaneGraph",
    "LaneGraphRepairs",
    "LaneSpec",
    "LaneType",
    "LightState",
    "NearbyPolylines",
    "SegmentGrid",
    "StopLine",
    "StopLineType",
    "TrafficLight",
]
