"""Deterministic toy worlds for tests and benchmarks.

:func:`grid_city` builds a Manhattan grid of 4-way intersections (roads with ``lanes_per_direction`` lanes each
way, connectors for straight, left from the inner lane, right from the outer lane, stop signs or traffic
lights on every approach). :func:`lane_following_tracks` drives vehicles along random lane sequences at
constant speed. They are simple on purpose: realistic worlds are ``goalnet_data.sources.synthetic``'s job.
"""

from __future__ import annotations

import dataclasses

import numpy as np
from numpy.typing import NDArray

from goalnet_data.errors import SourceFormatError
from goalnet_data.map.builders import connector, straight
from goalnet_data.map.controls import LightState, StopLine, StopLineType, TrafficLight
from goalnet_data.map.lane_graph import LaneGraph, LaneSpec
from goalnet_data.pipeline.source import SourceScene, default_targets
from goalnet_data.scene.categories import AgentCategory
from goalnet_data.scene.scene import Scene
from goalnet_data.scene.tracks import AgentTracks

LANE_WIDTH_M = 3.5

# approach directions: unit travel vectors of the four headings
_DIRS = {"E": (1.0, 0.0), "N": (0.0, 1.0), "W": (-1.0, 0.0), "S": (0.0, -1.0)}
_LEFT_OF = {"E": "N", "N": "W", "W": "S", "S": "E"}
_RIGHT_OF = {v: k for k, v in _LEFT_OF.items()}


@dataclasses.dataclass(frozen=True)
class ToyMap:
    """Lanes and controls of a toy map."""

    lanes: tuple[LaneSpec, ...]
    stop_lines: tuple[StopLine, ...]
    traffic_lights: tuple[TrafficLight, ...]

    def graph(self) -> LaneGraph:
        """The lane graph."""
        return LaneGraph.from_specs(self.lanes)


def grid_city(
    nx: int,
    ny: int,
    block_m: float = 100.0,
    lanes_per_direction: int = 2,
    light_every: int = 2,
    duration_s: float = 60.0,
) -> ToyMap:
    """A grid of nx x ny 4-way intersections ``block_m`` apart.

    Args:
        nx: intersections along x (>= 1).
        ny: intersections along y (>= 1).
        block_m: intersection spacing.
        lanes_per_direction: lanes each way on every road.
        light_every: intersections with (i + j) % light_every == 0 get traffic lights, the others stop signs.
        duration_s: light states are generated over [0, duration_s] (60 s cycle, east-west green first).

    Returns:
        :class:`ToyMap`.
    """
    if nx < 1 or ny < 1 or lanes_per_direction < 1 or not block_m > 0:
        raise ValueError("grid_city: nx, ny, lanes_per_direction >= 1 and block_m > 0 required")
    half = lanes_per_direction * LANE_WIDTH_M + 2.0  # half size of the intersection box
    if block_m <= 2 * half + 2:
        raise ValueError(f"grid_city: block_m must exceed {2 * half + 2} for {lanes_per_direction} lanes")
    n_lanes = lanes_per_direction
    lanes: dict[str, tuple[NDArray[np.float64], list[str], bool]] = {}

    def center(i: int, j: int) -> NDArray[np.float64]:
        return np.array([i * block_m, j * block_m])

    def road_id(i: int, j: int, d: str, m: int) -> str:
        return f"road_{i}_{j}_{d}_{m}"  # leaves intersection (i, j) heading d, lane m (0 = inner)

    def exists(i: int, j: int, d: str) -> bool:
        dx, dy = _DIRS[d]
        ti, tj = i + int(dx), j + int(dy)
        return 0 <= ti < nx and 0 <= tj < ny

    def lane_geom(i: int, j: int, d: str, m: int) -> tuple[NDArray[np.float64], NDArray[np.float64]]:
        u = np.array(_DIRS[d])
        right = np.array([u[1], -u[0]])
        off = right * (m + 0.5) * LANE_WIDTH_M
        a = center(i, j) + u * half + off
        b = center(i, j) + u * (block_m - half) + off
        return a, b

    for i in range(nx):
        for j in range(ny):
            for d in _DIRS:
                if exists(i, j, d):
                    for m in range(n_lanes):
                        a, b = lane_geom(i, j, d, m)
                        lanes[road_id(i, j, d, m)] = (straight(a, b), [], False)
    stop_lines: list[StopLine] = []
    lights: list[TrafficLight] = []
    t_us = np.arange(0, int(duration_s) + 1, 30, dtype=np.int64) * 1_000_000
    for i in range(nx):
        for j in range(ny):
            has_light = (i + j) % light_every == 0
            for d in _DIRS:  # d = travel direction of the approach into (i, j)
                dx, dy = _DIRS[d]
                fi, fj = i - int(dx), j - int(dy)
                if not (0 <= fi < nx and 0 <= fj < ny):
                    continue
                u = np.array(_DIRS[d])
                right = np.array([u[1], -u[0]])
                controlled: list[str] = []
                for m in range(n_lanes):
                    src = road_id(fi, fj, d, m)
                    _, end = lane_geom(fi, fj, d, m)
                    yaw_in = float(np.arctan2(u[1], u[0]))
                    turns: list[tuple[str, int]] = [(d, m)]
                    if m == 0:
                        turns.append((_LEFT_OF[d], 0))
                    if m == n_lanes - 1:
                        turns.append((_RIGHT_OF[d], n_lanes - 1))
                    for out_d, out_m in turns:
                        if not exists(i, j, out_d):
                            continue
                        dst = road_id(i, j, out_d, out_m)
                        start, _ = lane_geom(i, j, out_d, out_m)
                        yaw_out = float(np.arctan2(_DIRS[out_d][1], _DIRS[out_d][0]))
                        cid = f"conn_{i}_{j}_{d}{m}_{out_d}{out_m}"
                        lanes[cid] = (connector(end, yaw_in, start, yaw_out), [dst], True)
                        lanes[src][1].append(cid)
                        controlled.append(cid)
                # a 1 m deep stop line across the approach lanes, just before the box
                base = center(i, j) - u * half
                poly = np.array(
                    [
                        base - u * 1.0,
                        base - u * 1.0 + right * n_lanes * LANE_WIDTH_M,
                        base + right * n_lanes * LANE_WIDTH_M,
                        base,
                    ]
                )
                kind = StopLineType.TRAFFIC_LIGHT if has_light else StopLineType.STOP_SIGN
                stop_lines.append(StopLine(f"stop_{i}_{j}_{d}", poly, kind))
                if has_light:
                    ew = d in ("E", "W")
                    first = LightState.GREEN if ew else LightState.RED
                    second = LightState.RED if ew else LightState.GREEN
                    states = np.array([(first if k % 2 == 0 else second).value for k in range(len(t_us))], np.int8)
                    pos = base + right * (n_lanes * LANE_WIDTH_M + 1.0)
                    lights.append(TrafficLight(f"light_{i}_{j}_{d}", pos, tuple(controlled), t_us, states))
    specs = tuple(LaneSpec(lid, geom, tuple(succ), is_int) for lid, (geom, succ, is_int) in lanes.items())
    return ToyMap(specs, tuple(stop_lines), tuple(lights))


def lane_following_tracks(
    graph: LaneGraph,
    num_agents: int,
    num_frames: int,
    step_s: float = 0.5,
    seed: int = 0,
    speed_range_mps: tuple[float, float] = (4.0, 14.0),
) -> AgentTracks:
    """Cars driving along random successor chains at constant speed, starting at random lane points.

    Positions are exact points on the centerlines (no noise); yaw follows the centerline direction.
    """
    rng = np.random.default_rng(seed)
    ts = (np.arange(num_frames) * step_s * 1e6).astype(np.int64)
    x = np.zeros((num_agents, num_frames))
    y = np.zeros((num_agents, num_frames))
    yaw = np.zeros((num_agents, num_frames))
    for a in range(num_agents):
        speed = rng.uniform(*speed_range_mps)
        total = speed * step_s * (num_frames - 1) + 1.0
        lane = int(rng.integers(len(graph)))
        seq = [lane]
        covered = float(graph.length_m[lane])
        while covered < total + graph.length_m[lane]:
            succ = graph.successors(seq[-1])
            if len(succ) == 0:
                break
            seq.append(int(succ[rng.integers(len(succ))]))
            covered += float(graph.length_m[seq[-1]])
        pts = np.concatenate([graph.centerline(k) for k in seq])
        keep = np.ones(len(pts), dtype=bool)
        keep[1:] = np.hypot(*np.diff(pts, axis=0).T) > 1e-6
        pts = pts[keep]
        cum = np.concatenate([[0.0], np.cumsum(np.hypot(*np.diff(pts, axis=0).T))])
        s0 = rng.uniform(0, graph.length_m[lane] * 0.9)
        s = np.minimum(s0 + speed * step_s * np.arange(num_frames), cum[-1])
        x[a] = np.interp(s, cum, pts[:, 0])
        y[a] = np.interp(s, cum, pts[:, 1])
        seg = np.clip(np.searchsorted(cum, s, side="right") - 1, 0, len(pts) - 2)
        d = pts[seg + 1] - pts[seg]
        yaw[a] = np.arctan2(d[:, 1], d[:, 0])
    shape = (num_agents, num_frames)
    return AgentTracks(
        ids=np.array([f"car_{a}" for a in range(num_agents)]),
        category=np.full(num_agents, AgentCategory.CAR.value, np.int8),
        timestamps_us=ts,
        x=x,
        y=y,
        yaw=yaw,
        length=np.full(shape, 4.5),
        width=np.full(shape, 1.9),
        valid=np.ones(shape, dtype=bool),
        parked=np.zeros(shape, dtype=bool),
        is_ego=np.zeros(num_agents, dtype=bool),
    )


def toy_scene(nx: int = 3, ny: int = 3, num_agents: int = 20, num_frames: int = 40, seed: int = 0) -> Scene:
    """A grid city with lane-following cars, ready for :func:`goalnet_data.features.compute_frame_features`."""
    city = grid_city(nx, ny, duration_s=num_frames * 0.5)
    graph = city.graph()
    tracks = lane_following_tracks(graph, num_agents, num_frames, seed=seed)
    return Scene(f"toy-{nx}x{ny}-{seed}", "toy-grid", tracks, graph, city.stop_lines, city.traffic_lights)


@dataclasses.dataclass(frozen=True)
class ToySource:
    """A deterministic :class:`goalnet_data.pipeline.source.SceneSource` of toy grid-city scenes.

    Scene ``toy-<i>`` has ``num_agents`` cars on a ``grid`` x ``grid`` city, seeded by i. ``broken`` lists scene
    indices whose load fails (for testing skip-and-record).
    """

    num_scenes: int = 4
    grid: int = 3
    num_agents: int = 12
    num_frames: int = 30
    broken: tuple[int, ...] = ()
    name: str = "toy"

    def describe(self) -> dict[str, object]:
        """Manifest description."""
        return {
            "kind": self.name,
            "scenes": self.num_scenes,
            "grid": self.grid,
            "agents": self.num_agents,
            "frames": self.num_frames,
            "broken": list(self.broken),
        }

    def scene_keys(self) -> list[str]:
        """toy-0 .. toy-(n-1)."""
        return [f"toy-{i}" for i in range(self.num_scenes)]

    def load(self, key: str) -> SourceScene:
        """Build the scene for ``key``."""
        i = int(key.split("-")[1])
        if i in self.broken:
            raise SourceFormatError(f"<toy>/{key}", key, "tracks", "deliberately broken test scene")
        scene = toy_scene(self.grid, self.grid, self.num_agents, self.num_frames, seed=i)
        scene = dataclasses.replace(scene, scene_id=key)
        ids = tuple(f"{key}-s{t}" for t in range(self.num_frames))
        return SourceScene(scene, ids, default_targets(scene), "train")
