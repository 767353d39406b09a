"""The source-agnostic scene every source adapter ends at."""

from __future__ import annotations

import dataclasses

import numpy as np
from numpy.typing import NDArray

from goalnet_data.map.controls import StopLine, TrafficLight
from goalnet_data.map.lane_graph import LaneGraph
from goalnet_data.scene.tracks import AgentTracks


@dataclasses.dataclass(frozen=True)
class Scene:
    """One scene: agent tracks, the lane graph and traffic controls, all in one world frame.

    Attributes:
        scene_id: source scene id (nuScenes scene token, MCAP file stem).
        map_name: name of the map the scene is on.
        tracks: :class:`AgentTracks`.
        lanes: :class:`LaneGraph`.
        stop_lines: stop lines of the map (all of them or those near the scene).
        traffic_lights: traffic lights with their states over the scene.
        crosswalks: crosswalk polygons, each (M, 2) float64 world vertices, M >= 3 (empty when the source has
            none or does not read them).
        drivable_areas: drivable-area polygons, likewise.
    """

    scene_id: str
    map_name: str
    tracks: AgentTracks
    lanes: LaneGraph
    stop_lines: tuple[StopLine, ...] = ()
    traffic_lights: tuple[TrafficLight, ...] = ()
    crosswalks: tuple[NDArray[np.float64], ...] = ()
    drivable_areas: tuple[NDArray[np.float64], ...] = ()

    def __post_init__(self) -> None:
        """Check that traffic lights name lanes of the graph and that polygons are (M >= 3, 2) and finite."""
        object.__setattr__(self, "stop_lines", tuple(self.stop_lines))
        object.__setattr__(self, "traffic_lights", tuple(self.traffic_lights))
        for name in ("crosswalks", "drivable_areas"):
            given = getattr(self, name)
            polys = tuple(np.asarray(p, dtype=np.float64) for p in given)
            if isinstance(given, tuple) and all(a is b for a, b in zip(polys, given, strict=True)):
                polys = given  # keep the source's (per-map cached) tuple: the row builder is reused by identity
            for i, p in enumerate(polys):
                if p.ndim != 2 or p.shape[1] != 2 or len(p) < 3 or not np.isfinite(p).all():
                    raise ValueError(f"scene {self.scene_id}: {name}[{i}] must be finite (M >= 3, 2), got {p.shape}")
            object.__setattr__(self, name, polys)
        ids = set(self.lanes.lane_ids)
        for light in self.traffic_lights:
            missing = [lid for lid in light.lane_ids if lid not in ids]
            if missing:
                raise ValueError(f"scene {self.scene_id}: traffic light {light.id!r} controls unknown lanes {missing}")
