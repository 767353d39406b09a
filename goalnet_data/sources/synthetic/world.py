"""Synthetic worlds: one generated city map and a number of 20 s scenes of traffic on it.

The world is independent of any file format: :func:`generate_world` returns a :class:`World` holding the
:class:`RoadNetwork` (lanes as arcline paths, controls, areas) and per scene a
:class:`goalnet_data.scene.Scene` (annotated tracks at 2 Hz keyframes, the lane graph, stop lines and
traffic-light states) plus :class:`AgentInfo` (nuScenes category names, heights, attributes, whether a track
is map-compliant). Writers (nuScenes, MCAP) only serialise a world. Everything is a pure function of
:class:`WorldConfig`: the same config gives the same world, bit for bit.
"""

from __future__ import annotations

import dataclasses
import hashlib
import json
import logging
import math
from collections.abc import Callable, Iterator
from importlib import resources

import numpy as np
from numpy.typing import NDArray

from goalnet_data.map.controls import LightState, StopLine, TrafficLight
from goalnet_data.map.lane_graph import LaneGraph
from goalnet_data.scene import AgentTracks, Scene
from goalnet_data.sources.nuscenes.categories import category_from_nuscenes
from goalnet_data.sources.synthetic import calibration as C
from goalnet_data.sources.synthetic.agents import (
    SampledVehicles,
    StaticAgents,
    crossing_pedestrians,
    merge_static,
    parked_vehicles,
    pedestrians,
    sample_vehicles,
)
from goalnet_data.sources.synthetic.cities import build_city
from goalnet_data.sources.synthetic.network import CityStyle, RoadNetwork
from goalnet_data.sources.synthetic.routes import ROUTE_STEP_M, Route, build_route, crossing_gates, make_noncompliant
from goalnet_data.sources.synthetic.simmap import SimMap, build_sim_map
from goalnet_data.sources.synthetic.traffic import Drivers, simulate

logger = logging.getLogger(__name__)

Array = NDArray[np.float64]

SPLITS = ("train", "train_val", "val")
_SPLIT_CYCLE = ("train", "train_val", "val", "train", "train", "train", "train")


@dataclasses.dataclass(frozen=True)
class WorldConfig:
    """Everything a synthetic world depends on.

    Attributes:
        style: city style.
        num_scenes: scenes to generate (>= 1).
        seed: the seed; the same config gives the same world.
        keyframes: keyframes per scene (nuScenes: about 40 at 2 Hz, 20 s).
        keyframe_interval_s: keyframe spacing (2 Hz).
        warmup_s: simulated time before the first keyframe (queues form, lights cycle).
        spawn_radius_m: vehicles are placed on lanes within this distance of the ego's route.
        annotation_radius_m: agents farther than this from the ego are not annotated (range of (min, max)).
        traffic_density: scales the number of vehicles.
        noncompliant_share: probability that a moving vehicle's route leaves the lane graph (shoulder, U-turn,
            car park); a track is flagged only where an annotated keyframe lies on the manoeuvre, so about 8-10 %
            of the moving vehicles' tracks are not map-compliant in the grid city, about 5 % in the organic one
            (fewer two-lane roads for U-turns; measured on 24 scenes, seed 0).
        pedestrians: range of pedestrians per scene walking or standing on sidewalks.
        crossers: range of pedestrians per scene crossing the road on ped crossings (vehicles yield to them).
        parking_occupancy: share of parking spots taken.
        position_noise_m: annotation noise (standard deviation) of box centres.
        yaw_noise_rad: annotation noise of headings.
        dropout: probability that an in-range agent is not annotated at a keyframe.
        start_time_us: timestamp of the first scene.
    """

    style: CityStyle = CityStyle.GRID
    num_scenes: int = 10
    seed: int = 0
    keyframes: int = 40
    keyframe_interval_s: float = 0.5
    warmup_s: float = 8.0
    spawn_radius_m: float = 220.0
    annotation_radius_m: tuple[float, float] = (80.0, 110.0)
    traffic_density: float = 1.0
    noncompliant_share: float = 0.12
    pedestrians: tuple[int, int] = (6, 28)
    crossers: tuple[int, int] = (0, 1)
    parking_occupancy: float = 0.65
    position_noise_m: float = 0.04
    yaw_noise_rad: float = 0.012
    dropout: float = 0.01
    start_time_us: int = 1_533_151_603_547_590

    def __post_init__(self) -> None:
        """Check ranges."""
        if not isinstance(self.style, CityStyle):
            raise ValueError(f"WorldConfig.style must be a CityStyle, got {self.style!r}")
        if self.num_scenes < 1:
            raise ValueError(f"WorldConfig.num_scenes must be >= 1, got {self.num_scenes}")
        if self.seed < 0:
            raise ValueError(f"WorldConfig.seed must be >= 0, got {self.seed}")
        if self.keyframes < 2 or not self.keyframe_interval_s > 0:
            raise ValueError("WorldConfig needs keyframes >= 2 and keyframe_interval_s > 0")
        if not 0 <= self.noncompliant_share <= 1 or not 0 <= self.parking_occupancy <= 1:
            raise ValueError("WorldConfig shares must lie in [0, 1]")
        if self.traffic_density <= 0 or self.pedestrians[0] < 0 or self.pedestrians[1] < self.pedestrians[0]:
            raise ValueError("WorldConfig needs traffic_density > 0 and a valid pedestrians range")

    def to_dict(self) -> dict[str, object]:
        """JSON-ready dict."""
        d = dataclasses.asdict(self)
        d["style"] = self.style.value
        return d


@dataclasses.dataclass(frozen=True)
class AgentInfo:
    """What a scene's agents are beyond :class:`AgentTracks` (A agents, T keyframes).

    Attributes:
        category_name: (A,) nuScenes category names (the ego: "vehicle.car").
        height_m: (A,) box heights.
        z_m: (A,) box centre heights above the ground.
        attribute: (A, T) nuScenes attribute names ("" where not annotated).
        visibility: (A, T) int8 visibility levels 1..4.
        num_lidar_pts: (A, T) int64 simulated lidar point counts.
        map_compliant: (A,) bool, the track follows the lane graph.
        maneuver: (A,) "" or the non-compliant manoeuvre.
    """

    category_name: NDArray[np.str_]
    height_m: Array
    z_m: Array
    attribute: NDArray[np.str_]
    visibility: NDArray[np.int8]
    num_lidar_pts: NDArray[np.int64]
    map_compliant: NDArray[np.bool_]
    maneuver: NDArray[np.str_]


@dataclasses.dataclass(frozen=True)
class SyntheticScene:
    """One generated scene.

    Attributes:
        index: position in the world.
        name: scene name (``scene-NNNN``; see :func:`scene_names`).
        split: "train", "train_val" or "val" (the nuScenes prediction-challenge splits).
        scene: the source-agnostic :class:`Scene` (``scene_id`` is the nuScenes scene token).
        info: :class:`AgentInfo`.
        description: a one-line description.
        log_index: the log (drive) it belongs to.
    """

    index: int
    name: str
    split: str
    scene: Scene
    info: AgentInfo
    description: str
    log_index: int


@dataclasses.dataclass(frozen=True)
class World:
    """A generated world.

    Attributes:
        config: what it was generated from.
        network: the map.
        lane_graph: the map's lane graph (shared by every scene).
        scenes: the scenes.
    """

    config: WorldConfig
    network: RoadNetwork
    lane_graph: LaneGraph
    scenes: tuple[SyntheticScene, ...]


SCENES_PER_LOG = 8
MANOEUVRE_SHOWN_M = 1.0
"""A non-compliant manoeuvre counts (``map_compliant`` False) once an annotated keyframe is this far past its start."""
CYCLIST_OFFSET_M = 1.35
"""Cyclists ride this far right of the lane centre; cars pass them rather than follow."""
EGO_SIZE_M = (4.084, 1.730)
"""Ego length and width: the nuScenes Renault Zoe."""


def _off_graph_span(route: Route) -> tuple[float, float]:
    """Route arc lengths where it first leaves the lane graph and where it is back on a lane (inf, inf: compliant)."""
    if route.compliant:
        return math.inf, math.inf
    k0 = int(np.argmax(route.lane < 0))
    back = np.flatnonzero(route.lane[k0:] >= 0)
    return k0 * ROUTE_STEP_M, (k0 + int(back[0])) * ROUTE_STEP_M if len(back) else math.inf


def hex_token(*parts: object) -> str:
    """A deterministic 32-hex-digit token (the nuScenes table token format)."""
    return hashlib.md5(":".join(str(p) for p in parts).encode()).hexdigest()


def scene_names(num_scenes: int) -> list[tuple[str, str]]:
    """``(name, split)`` per scene index.

    Splits cycle train / train_val / val / train x 4 (5:1:1). Names are taken in order from the scene
    names nuscenes-devkit 1.2.0 assigns to each prediction-challenge split (``train`` = its train list from
    the 201st name on, ``train_val`` = the first 200, ``val``), so that the devkit's
    ``get_prediction_challenge_split`` finds the scenes; past a split's 500 / 200 / 150 names the scenes
    are called ``scene-1NNNN`` (unknown to the devkit's split lists).
    """
    table = json.loads(resources.files(__package__).joinpath("nuscenes_scene_names.json").read_text())
    used = {s: 0 for s in SPLITS}
    out = []
    for i in range(num_scenes):
        split = _SPLIT_CYCLE[i % len(_SPLIT_CYCLE)]
        k = used[split]
        used[split] += 1
        names = table[split]
        out.append((names[k] if k < len(names) else f"scene-{10000 + i}", split))
    return out


def _heading(xy: Array) -> Array:
    d = np.zeros_like(xy)
    d[1:-1] = xy[2:] - xy[:-2]
    d[0] = xy[1] - xy[0]
    d[-1] = xy[-1] - xy[-2]
    out: Array = np.arctan2(d[:, 1], d[:, 0])
    return out


class _SceneMaker:
    def __init__(self, config: WorldConfig, net: RoadNetwork, sm: SimMap, graph: LaneGraph) -> None:
        self.cfg, self.net, self.sm, self.graph = config, net, sm, graph
        lanes = [i for i in range(len(net.lanes)) if not sm.is_item[i]]
        self.road_lanes = np.array(lanes, dtype=np.int64)
        self.stop_lines = tuple(StopLine(s.id, s.polygon, s.type) for s in net.stop_lines)
        all_pts = [sm.centerlines[i] for i in lanes]
        self.pts = np.concatenate(all_pts)
        self.pt_lane = np.concatenate([np.full(len(p), i) for i, p in zip(lanes, all_pts, strict=True)])
        self.pt_s = np.concatenate([sm.cum_m[i] for i in lanes])

    def _ego_route(self, rng: np.random.Generator, need_m: float) -> Route:
        w = self.sm.length_m[self.road_lanes]
        best: Route | None = None
        for _ in range(30):
            lane = int(rng.choice(self.road_lanes, p=w / w.sum()))
            s0 = float(rng.uniform(0.0, max(self.sm.length_m[lane] - 2.0, 0.1)))
            r = build_route(self.sm, rng, lane, s0, need_m, p_lane_change=0.3)
            if best is None or r.length_m > best.length_m:
                best = r
            if r.length_m >= need_m * 0.98:
                break
        assert best is not None
        return best

    def _red_for(self, crossing: int, t0_abs: float, t1_abs: float) -> bool:
        """Whether the vehicles crossing ped crossing ``crossing`` have red throughout [t0, t1] (True: no signal)."""
        cw = self.net.crossings[crossing]
        lights = [i for i, li in enumerate(self.net.lights) if li.junction == cw.junction and li.road == cw.road]
        if cw.junction < 0 or not lights:
            return True
        times = np.arange(t0_abs, t1_abs + 0.25, 0.25)
        return all(
            self.sm.light_state(li, float(t)) in (LightState.RED,) for li in lights for t in times
        )

    def make(self, index: int, name: str, split: str) -> SyntheticScene:
        cfg, sm, net = self.cfg, self.sm, self.net
        rng = np.random.default_rng([cfg.seed, 7, index])
        n_t = cfg.keyframes
        duration = cfg.warmup_s + (n_t - 1) * cfg.keyframe_interval_s + 0.5
        ego_route = self._ego_route(rng, C.ARTERIAL_SPEED_MPS * 1.3 * duration + 40.0)
        probe = ego_route.xy[:: int(10 / ROUTE_STEP_M)][: int(260 / 10)]
        d2 = np.min(
            (self.pts[:, None, 0] - probe[None, :, 0]) ** 2 + (self.pts[:, None, 1] - probe[None, :, 1]) ** 2, axis=1
        )
        near = d2 < cfg.spawn_radius_m**2
        density = cfg.traffic_density * float(rng.uniform(0.6, 1.4))
        mean_extra = C.ORGANIC_SPAWN_MEAN_EXTRA_M if cfg.style == CityStyle.ORGANIC else C.SPAWN_MEAN_EXTRA_M
        starts: list[tuple[int, float]] = []
        ego_lane, ego_s = int(ego_route.lane[0]), float(ego_route.s_in_lane[0])
        for lane in self.road_lanes:
            m = near & (self.pt_lane == lane)
            if not m.any():
                continue
            lo, hi = float(self.pt_s[m].min()), float(self.pt_s[m].max())
            s = lo + float(rng.uniform(0.0, 12.0))
            while s < hi:
                if not (lane == ego_lane and abs(s - ego_s) < 14.0):
                    starts.append((int(lane), s))
                s += C.SPAWN_GAP_M + float(rng.exponential(mean_extra / density))
        n = 1 + len(starts)
        veh = sample_vehicles(rng, n, ego=True, ego_size_m=EGO_SIZE_M)
        routes = [ego_route]
        for k, (lane, s) in enumerate(starts, start=1):
            need = min(float(veh.max_speed_mps[k]), C.ARTERIAL_SPEED_MPS * 1.3) * duration + 20.0
            r = build_route(sm, rng, lane, s, need)
            if veh.category[k] not in ("vehicle.bicycle",) and rng.random() < cfg.noncompliant_share:
                at = float(rng.uniform(30.0, 110.0))
                if at < r.length_m - 15.0:
                    r = make_noncompliant(sm, rng, r, at)
            routes.append(r)
        drivers = Drivers(
            length_m=veh.length_m,
            speed_factor=veh.speed_factor,
            accel_mps2=veh.accel_mps2,
            decel_mps2=rng.uniform(*C.DECEL_MPS2, n),
            headway_s=rng.uniform(*C.HEADWAY_S, n),
            min_gap_m=rng.uniform(*C.MIN_GAP_M, n),
            max_speed_mps=veh.max_speed_mps,
            keeps_right=veh.category == "vehicle.bicycle",
        )
        t_abs0 = index * 41.3 + cfg.seed * 7.1
        # near the driver's desired speed at the start (the allowed speed times its factor), below its top speed
        start_v = np.array([float(r.speed_mps[0]) for r in routes]) * np.minimum(
            rng.uniform(*C.START_SPEED_SHARE, n) * veh.speed_factor, veh.max_speed_mps / C.ARTERIAL_SPEED_MPS
        )
        start_v = np.minimum(start_v, veh.max_speed_mps)
        focus = ego_route.xy[min(int(100.0 / ROUTE_STEP_M), len(ego_route.xy) - 1)]
        crossers = crossing_pedestrians(
            rng, net, focus, 90.0, int(rng.integers(cfg.crossers[0], cfg.crossers[1] + 1)), duration,
            lambda c, t0, t1: self._red_for(c, t_abs0 + t0, t_abs0 + t1),
        )
        sim_times = np.arange(round(duration / 0.25) + 1, dtype=np.float64) * 0.25
        busy = crossers.busy(len(net.crossings), sim_times)
        gates = crossing_gates(net, routes, sorted(set(crossers.crossing.tolist())))
        res = simulate(sm, routes, np.zeros(n), start_v, drivers, t_abs0, duration, 0.25, gates, busy)
        # keyframe times (simulation seconds), with a few ms of jitter as in nuScenes
        jitter = np.concatenate([[0.0], rng.uniform(-0.004, 0.004, n_t - 1)])
        t_kf = cfg.warmup_s + np.arange(n_t) * cfg.keyframe_interval_s + jitter
        scene_start_us = cfg.start_time_us + index * 25_000_000 + (index // SCENES_PER_LOG) * 3_600_000_000
        timestamps = scene_start_us + np.round((t_kf - cfg.warmup_s) * 1e6).astype(np.int64)
        step = np.clip(np.searchsorted(res.times_s, t_kf, side="right") - 1, 0, len(res.times_s) - 2)
        frac = (t_kf - res.times_s[step]) / (res.times_s[step + 1] - res.times_s[step])
        s_kf = res.s_m[:, step] * (1 - frac) + res.s_m[:, step + 1] * frac
        v_kf = res.v_mps[:, step] * (1 - frac) + res.v_mps[:, step + 1] * frac
        act = res.active[:, step] & res.active[:, step + 1]
        xs = np.zeros((n, n_t))
        ys = np.zeros((n, n_t))
        yaws = np.zeros((n, n_t))
        for i, r in enumerate(routes):
            pos = np.clip(s_kf[i] / ROUTE_STEP_M, 0.0, len(r.xy) - 1.0)
            k0 = np.minimum(pos.astype(np.int64), len(r.xy) - 2)
            f = (pos - k0)[:, None]
            p = r.xy[k0] * (1 - f) + r.xy[k0 + 1] * f
            xs[i], ys[i] = p[:, 0], p[:, 1]
            yaws[i] = _heading(r.xy)[np.rint(pos).astype(np.int64)]
            if veh.category[i] == "vehicle.bicycle":
                xs[i] += CYCLIST_OFFSET_M * np.sin(yaws[i])
                ys[i] -= CYCLIST_OFFSET_M * np.cos(yaws[i])
        ego_xy = np.stack([xs[0], ys[0]], axis=-1)
        mid = ego_xy[n_t // 2]
        times_rel = t_kf - cfg.warmup_s
        static = merge_static(
            [
                parked_vehicles(rng, net, mid, 130.0, cfg.parking_occupancy, n_t),
                pedestrians(rng, net, mid, 80.0, int(rng.integers(cfg.pedestrians[0], cfg.pedestrians[1] + 1)),
                            times_rel),
                crossers.at(t_kf),
            ],
            n_t,
        )
        # a manoeuvre counts only where the annotated part of the track shows it: a keyframe on the route's part off
        # the lane graph (a U-turn annotated only once back on a lane looks compliant, and is)
        off = np.array([_off_graph_span(r) for r in routes]).reshape(-1, 2)
        shown = (s_kf > off[:, :1] + MANOEUVRE_SHOWN_M) & (s_kf < off[:, 1:])
        return self._assemble(index, name, split, rng, timestamps, t_abs0 + t_kf, veh, routes, xs, ys, yaws, v_kf,
                              act, static, shown)

    def _assemble(
        self, index: int, name: str, split: str, rng: np.random.Generator, timestamps: NDArray[np.int64],
        t_abs: Array, veh: SampledVehicles, routes: list[Route], xs: Array, ys: Array, yaws: Array, v_kf: Array,
        act: NDArray[np.bool_], static: StaticAgents, shown: NDArray[np.bool_],
    ) -> SyntheticScene:
        cfg = self.cfg
        n_t = cfg.keyframes
        n_dyn = len(routes)
        n_st = len(static.category)
        x = np.concatenate([xs, static.x])
        y = np.concatenate([ys, static.y])
        yaw = np.concatenate([yaws, static.yaw])
        cat = np.concatenate([veh.category, static.category])
        length = np.concatenate([veh.length_m, static.length_m])
        width = np.concatenate([veh.width_m, static.width_m])
        height = np.concatenate([veh.height_m, static.height_m])
        active = np.concatenate([act, np.ones((n_st, n_t), dtype=bool)])
        moving = np.concatenate([v_kf > 0.25, static.moving])
        parked_agent = np.concatenate([np.zeros(n_dyn, dtype=bool), static.parked])
        shown_all = np.concatenate([shown, np.zeros((n_st, n_t), dtype=bool)])
        maneuver = np.concatenate([[r.maneuver for r in routes], np.full(n_st, "")]).astype(np.str_)
        radius = float(rng.uniform(*cfg.annotation_radius_m))
        dist = np.hypot(x - x[0:1], y - y[0:1])
        valid = active & (dist <= radius) & (rng.random(active.shape) >= cfg.dropout)
        compliant = ~(shown_all & valid).any(axis=1)
        valid[0] = True
        keep = valid.any(axis=1)
        keep[0] = True
        sel = np.flatnonzero(keep)
        n = len(sel)
        x, y, yaw, valid, dist, moving = x[sel], y[sel], yaw[sel], valid[sel], dist[sel], moving[sel]
        cat, length, width, height = cat[sel], length[sel], width[sel], height[sel]
        parked_agent, compliant, maneuver = parked_agent[sel], compliant[sel], maneuver[sel]
        maneuver = np.where(compliant, "", maneuver).astype(np.str_)
        noise = np.ones(n)
        noise[0] = 0.25
        x = x + rng.normal(0.0, cfg.position_noise_m, (n, n_t)) * noise[:, None]
        y = y + rng.normal(0.0, cfg.position_noise_m, (n, n_t)) * noise[:, None]
        yaw = yaw + rng.normal(0.0, cfg.yaw_noise_rad, (n, n_t)) * noise[:, None]
        yaw = np.mod(yaw + math.pi, 2 * math.pi) - math.pi
        attr = np.full((n, n_t), "", dtype=object)
        for i in range(n):
            c = str(cat[i])
            for t in range(n_t):
                if not valid[i, t]:
                    continue
                if c.startswith("human"):
                    attr[i, t] = "pedestrian.moving" if moving[i, t] else "pedestrian.standing"
                elif c in ("vehicle.bicycle", "vehicle.motorcycle"):
                    attr[i, t] = "cycle.with_rider"
                elif parked_agent[i]:
                    attr[i, t] = "vehicle.parked"
                else:
                    attr[i, t] = "vehicle.moving" if moving[i, t] else "vehicle.stopped"
        visibility = np.select([dist < 20, dist < 32, dist < 45], [4, 3, 2], 1).astype(np.int8)
        lidar = np.maximum((40000.0 * length[:, None] * height[:, None] / (dist + 3.0) ** 2).astype(np.int64), 1)
        scene_token = hex_token(cfg.seed, "scene", index)
        ids = np.array([hex_token(cfg.seed, "instance", index, int(k)) for k in sel], dtype=np.str_)
        tracks = AgentTracks(
            ids=ids,
            category=np.array([category_from_nuscenes(str(c)).value for c in cat], dtype=np.int8),
            timestamps_us=timestamps,
            x=x,
            y=y,
            yaw=yaw,
            length=length[:, None] * np.ones((1, n_t)),
            width=width[:, None] * np.ones((1, n_t)),
            valid=valid,
            parked=parked_agent[:, None] & valid,
            is_ego=np.arange(n) == 0,
        )
        lights = tuple(
            TrafficLight(
                id=rec.id,
                position=rec.position,
                lane_ids=rec.lane_ids,
                state_timestamps_us=timestamps,
                states=self.sm.light_states(li, t_abs),
            )
            for li, rec in enumerate(self.net.lights)
        )
        scene = Scene(scene_token, self.net.map_name, tracks, self.graph, self.stop_lines, lights)
        info = AgentInfo(
            category_name=cat.astype(np.str_),
            height_m=height,
            z_m=height / 2 + 0.02,
            attribute=attr.astype(np.str_),
            visibility=visibility,
            num_lidar_pts=np.where(valid, lidar, 0),
            map_compliant=compliant,
            maneuver=maneuver,
        )
        n_veh = int(sum(category_from_nuscenes(str(c)).is_vehicle for c in cat[1:]))
        description = (
            f"Synthetic {self.cfg.style.value} city, {n_veh} vehicles, "
            f"{int(sum(str(c).startswith('human') for c in cat))} pedestrians"
        )
        return SyntheticScene(index, name, split, scene, info, description, index // SCENES_PER_LOG)


def iter_scenes(
    config: WorldConfig, network: RoadNetwork | None = None, progress: Callable[[int, int], None] | None = None
) -> Iterator[SyntheticScene]:
    """Generate the scenes of ``config`` one by one (memory stays flat for large worlds)."""
    net = network if network is not None else build_city(config.style, config.seed)
    sm = build_sim_map(net)
    graph = net.lane_graph()
    maker = _SceneMaker(config, net, sm, graph)
    for i, (name, split) in enumerate(scene_names(config.num_scenes)):
        yield maker.make(i, name, split)
        if progress is not None:
            progress(i + 1, config.num_scenes)


def generate_world(config: WorldConfig, progress: Callable[[int, int], None] | None = None) -> World:
    """Generate the world of ``config``: its city map and ``config.num_scenes`` scenes.

    Args:
        config: the :class:`WorldConfig`.
        progress: called with ``(done, total)`` after each scene.

    Returns:
        The :class:`World`; the same config always gives the same world.
    """
    net = build_city(config.style, config.seed)
    scenes = tuple(iter_scenes(config, net, progress))
    graph = scenes[0].scene.lanes
    logger.info("generated %d %s scenes on %s (%d lanes)", len(scenes), config.style.value, net.map_name, len(graph))
    return World(config, net, graph, scenes)
