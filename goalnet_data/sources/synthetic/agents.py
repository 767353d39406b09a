"""Agent kinds: vehicle classes with sizes and driving styles, pedestrians on sidewalks, parked vehicles.

Every kind carries its nuScenes category name; the goalnet :class:`AgentCategory` follows from it through
:func:`goalnet_data.sources.nuscenes.categories.category_from_nuscenes`.
"""

from __future__ import annotations

import dataclasses
import math
from collections.abc import Callable

import numpy as np
from numpy.typing import NDArray

from goalnet_data.sources.synthetic import calibration as C
from goalnet_data.sources.synthetic.network import RoadNetwork

Array = NDArray[np.float64]


@dataclasses.dataclass(frozen=True)
class VehicleClass:
    """A vehicle class.

    Attributes:
        category: nuScenes category name.
        share: sampling weight among moving vehicles.
        length_m, width_m, height_m: size ranges (uniform).
        speed_factor: range of the driver's speed preference.
        accel_mps2: IDM a range.
        max_speed_mps: top speed.
    """

    category: str
    share: float
    length_m: tuple[float, float]
    width_m: tuple[float, float]
    height_m: tuple[float, float]
    speed_factor: tuple[float, float]
    accel_mps2: tuple[float, float]
    max_speed_mps: float


VEHICLE_CLASSES: tuple[VehicleClass, ...] = (
    VehicleClass(
        "vehicle.car", 0.80, (4.2, 5.0), (1.75, 2.0), (1.45, 1.85), C.CAR_SPEED_FACTOR, C.CAR_ACCEL_MPS2, 40.0
    ),
    VehicleClass("vehicle.truck", 0.07, (6.0, 9.5), (2.3, 2.6), (2.6, 3.6), (0.8, 1.0), (0.9, 1.3), 30.0),
    VehicleClass("vehicle.bus.rigid", 0.035, (10.5, 12.5), (2.5, 2.7), (3.0, 3.4), (0.8, 0.95), (0.8, 1.1), 25.0),
    VehicleClass("vehicle.construction", 0.01, (5.5, 8.0), (2.4, 2.8), (2.8, 3.4), (0.7, 0.85), (0.8, 1.0), 20.0),
    VehicleClass("vehicle.emergency.police", 0.005, (4.6, 5.1), (1.9, 2.0), (1.5, 1.7), (1.0, 1.2), (2.0, 2.6), 40.0),
    VehicleClass("vehicle.motorcycle", 0.02, (2.0, 2.3), (0.7, 0.9), (1.3, 1.6), (0.9, 1.15), (2.0, 3.0), 40.0),
    VehicleClass("vehicle.bicycle", 0.06, (1.6, 1.9), (0.5, 0.7), (1.2, 1.8), (0.3, 0.5), (0.8, 1.2), 6.5),
)


@dataclasses.dataclass(frozen=True)
class SampledVehicles:
    """Sampled vehicles, struct-of-arrays (A,).

    Attributes:
        category: nuScenes category names.
        length_m, width_m, height_m: sizes.
        speed_factor, accel_mps2, max_speed_mps: driving style.
    """

    category: NDArray[np.str_]
    length_m: Array
    width_m: Array
    height_m: Array
    speed_factor: Array
    accel_mps2: Array
    max_speed_mps: Array


def sample_vehicles(
    rng: np.random.Generator, n: int, ego: bool = False, ego_size_m: tuple[float, float] | None = None
) -> SampledVehicles:
    """``n`` vehicles drawn from :data:`VEHICLE_CLASSES`.

    Args:
        rng: random source.
        n: how many.
        ego: vehicle 0 is the ego, always a car ...
        ego_size_m: ... of this ``(length, width)`` when given.
    """
    w = np.array([c.share for c in VEHICLE_CLASSES])
    kinds = rng.choice(len(VEHICLE_CLASSES), size=n, p=w / w.sum())
    if ego and n:
        kinds[0] = 0
    cls = [VEHICLE_CLASSES[int(k)] for k in kinds]

    def draw(attr: str) -> Array:
        lo = np.array([getattr(c, attr)[0] for c in cls])
        hi = np.array([getattr(c, attr)[1] for c in cls])
        out: Array = lo + (hi - lo) * rng.random(n)
        return out

    length, width = draw("length_m"), draw("width_m")
    if ego and n and ego_size_m is not None:
        length[0], width[0] = ego_size_m
    return SampledVehicles(
        category=np.array([c.category for c in cls], dtype=np.str_),
        length_m=length,
        width_m=width,
        height_m=draw("height_m"),
        speed_factor=draw("speed_factor"),
        accel_mps2=draw("accel_mps2"),
        max_speed_mps=np.array([c.max_speed_mps for c in cls]),
    )


@dataclasses.dataclass(frozen=True)
class StaticAgents:
    """Agents placed without the traffic simulation (A,) / (A, T).

    Attributes:
        category: nuScenes category names.
        x, y, yaw: (A, T) poses at the keyframes.
        length_m, width_m, height_m: (A,) sizes.
        moving: (A, T) bool, moving at that keyframe.
        parked: (A,) bool, a parked vehicle.
    """

    category: NDArray[np.str_]
    x: Array
    y: Array
    yaw: Array
    length_m: Array
    width_m: Array
    height_m: Array
    moving: NDArray[np.bool_]
    parked: NDArray[np.bool_]


def _empty(n_t: int) -> StaticAgents:
    z = np.zeros((0, n_t))
    return StaticAgents(np.zeros(0, dtype=np.str_), z, z, z, np.zeros(0), np.zeros(0), np.zeros(0),
                        z.astype(bool), np.zeros(0, dtype=bool))


def _concat(parts: list[StaticAgents], n_t: int) -> StaticAgents:
    parts = [p for p in parts if len(p.category)]
    if not parts:
        return _empty(n_t)
    fields = dataclasses.fields(StaticAgents)
    return StaticAgents(*[np.concatenate([getattr(p, f.name) for p in parts]) for f in fields])


def parked_vehicles(
    rng: np.random.Generator, net: RoadNetwork, center: Array, radius_m: float, occupancy: float, n_t: int
) -> StaticAgents:
    """Parked vehicles on the parking spots within ``radius_m`` of ``center``."""
    spots = net.parking_spots
    if not len(spots):
        return _empty(n_t)
    near = np.flatnonzero(np.hypot(*(spots[:, :2] - center).T) < radius_m)
    take = near[rng.random(len(near)) < occupancy]
    n = len(take)
    if n == 0:
        return _empty(n_t)
    truck = rng.random(n) < 0.08
    length = np.where(truck, rng.uniform(5.5, 7.0, n), rng.uniform(4.1, 4.9, n))
    width = np.where(truck, rng.uniform(2.1, 2.4, n), rng.uniform(1.7, 1.95, n))
    height = np.where(truck, rng.uniform(2.2, 2.8, n), rng.uniform(1.4, 1.8, n))
    flip = net.parking_in_carpark[take] & (rng.random(n) < 0.5)
    yaw = spots[take, 2] + np.where(flip, math.pi, 0.0) + rng.normal(0, 0.03, n)
    x = spots[take, 0] + rng.normal(0, 0.15, n)
    y = spots[take, 1] + rng.normal(0, 0.15, n)
    rep = np.ones((1, n_t))
    return StaticAgents(
        category=np.where(truck, "vehicle.truck", "vehicle.car").astype(np.str_),
        x=x[:, None] * rep,
        y=y[:, None] * rep,
        yaw=np.mod(yaw + math.pi, 2 * math.pi)[:, None] * rep - math.pi,
        length_m=length,
        width_m=width,
        height_m=height,
        moving=np.zeros((n, n_t), dtype=bool),
        parked=np.ones(n, dtype=bool),
    )


def pedestrians(
    rng: np.random.Generator, net: RoadNetwork, center: Array, radius_m: float, count: int, times_s: Array
) -> StaticAgents:
    """``count`` pedestrians walking (or standing) on sidewalks near ``center`` at ``times_s`` (T,)."""
    n_t = len(times_s)
    walks = [w for w in net.sidewalks if len(w) >= 2 and np.hypot(*(w - center).T).min() < radius_m]
    if not walks or count <= 0:
        return _empty(n_t)
    parts = []
    for _ in range(count):
        w = walks[int(rng.integers(len(walks)))]
        cum = np.concatenate([[0.0], np.cumsum(np.hypot(*np.diff(w, axis=0).T))])
        near = np.flatnonzero(np.hypot(*(w - center).T) < radius_m)
        s0 = float(cum[int(rng.choice(near))]) if len(near) else float(rng.uniform(0, cum[-1]))
        standing = rng.random() < 0.2
        speed = 0.0 if standing else float(rng.uniform(0.9, 1.7))
        direction = 1.0 if rng.random() < 0.5 else -1.0
        # pauses: a walker stops for a while with probability 0.3
        pause_at = float(rng.uniform(0, times_s[-1])) if rng.random() < 0.3 else np.inf
        pause_len = float(rng.uniform(2.0, 8.0))
        t_eff = np.minimum(times_s, pause_at) + np.maximum(times_s - pause_at - pause_len, 0.0)
        s = np.clip(s0 + direction * speed * t_eff, 0.0, cum[-1])
        moving = np.concatenate([[False], np.abs(np.diff(s)) > 0.05])
        moving[0] = moving[1] if n_t > 1 else False
        x = np.interp(s, cum, w[:, 0])
        y = np.interp(s, cum, w[:, 1])
        k = np.clip(np.searchsorted(cum, s), 1, len(w) - 1)
        d = w[k] - w[k - 1]
        yaw = np.arctan2(d[:, 1], d[:, 0]) + (0.0 if direction > 0 else math.pi)
        if standing:
            yaw = np.full(n_t, float(rng.uniform(-math.pi, math.pi)))
        lateral = float(rng.uniform(-1.0, 1.0))
        x = x - lateral * np.sin(yaw)
        y = y + lateral * np.cos(yaw)
        child = rng.random() < 0.08
        parts.append(
            StaticAgents(
                category=np.array(["human.pedestrian.child" if child else "human.pedestrian.adult"], dtype=np.str_),
                x=x[None],
                y=y[None],
                yaw=(np.mod(yaw + math.pi, 2 * math.pi) - math.pi)[None],
                length_m=np.array([rng.uniform(0.5, 0.9)]),
                width_m=np.array([rng.uniform(0.5, 0.8)]),
                height_m=np.array([rng.uniform(1.1, 1.4) if child else rng.uniform(1.5, 1.95)]),
                moving=moving[None],
                parked=np.zeros(1, dtype=bool),
            )
        )
    return _concat(parts, n_t)


def merge_static(parts: list[StaticAgents], n_t: int) -> StaticAgents:
    """Concatenate groups of static agents."""
    return _concat(parts, n_t)


@dataclasses.dataclass(frozen=True)
class Crossers:
    """Pedestrians crossing the road on ped crossings, struct-of-arrays (C,).

    A crosser waits at the kerb, walks straight across from ``start_xy`` to ``end_xy`` from ``start_s`` on at
    ``speed_mps`` and then stands on the far side. At signalised junctions it crosses while the traffic of the
    crossed approach has red; elsewhere vehicles yield to it.

    Attributes:
        crossing: index into :attr:`RoadNetwork.crossings`.
        start_xy, end_xy: (C, 2) kerb points.
        start_s: simulation time at which it steps onto the road.
        speed_mps: walking speed.
        length_m, width_m, height_m: sizes.
    """

    crossing: NDArray[np.int64]
    start_xy: Array
    end_xy: Array
    start_s: Array
    speed_mps: Array
    length_m: Array
    width_m: Array
    height_m: Array

    @property
    def end_s(self) -> Array:
        """Time at which each crosser reaches the far kerb."""
        out: Array = self.start_s + np.hypot(*(self.end_xy - self.start_xy).T) / self.speed_mps
        return out

    def busy(self, num_crossings: int, times_s: Array, lead_s: float = 1.0) -> NDArray[np.bool_]:
        """(num_crossings, T) bool: someone is on (or about to step onto) the crossing at ``times_s``."""
        out = np.zeros((num_crossings, len(times_s)), dtype=bool)
        for c, t0, t1 in zip(self.crossing, self.start_s, self.end_s, strict=True):
            out[int(c)] |= (times_s >= t0 - lead_s) & (times_s <= t1)
        return out

    def at(self, times_s: Array) -> StaticAgents:
        """Their boxes at ``times_s`` (T,) as :class:`StaticAgents` (never parked)."""
        n = len(self.crossing)
        dist = np.hypot(*(self.end_xy - self.start_xy).T)
        u = np.clip((times_s[None, :] - self.start_s[:, None]) * self.speed_mps[:, None] / dist[:, None], 0.0, 1.0)
        d = self.end_xy - self.start_xy
        x = self.start_xy[:, 0:1] + u * d[:, 0:1]
        y = self.start_xy[:, 1:2] + u * d[:, 1:2]
        yaw = np.repeat(np.arctan2(d[:, 1], d[:, 0])[:, None], len(times_s), axis=1)
        moving = (u > 0.0) & (u < 1.0)
        return StaticAgents(
            category=np.full(n, "human.pedestrian.adult").astype(np.str_),
            x=x,
            y=y,
            yaw=yaw,
            length_m=self.length_m,
            width_m=self.width_m,
            height_m=self.height_m,
            moving=moving,
            parked=np.zeros(n, dtype=bool),
        )


def crossing_pedestrians(
    rng: np.random.Generator,
    net: RoadNetwork,
    center: Array,
    radius_m: float,
    count: int,
    duration_s: float,
    red_for: Callable[[int, float, float], bool],
) -> Crossers:
    """Up to ``count`` pedestrians crossing on ped crossings within ``radius_m`` of ``center``.

    Args:
        rng: random source.
        net: the map.
        center: (2,) where the scene is.
        radius_m: how far from ``center`` crossings are used.
        count: how many crossers to try to place.
        duration_s: the simulated time span (crossings start within it).
        red_for: ``red_for(crossing, t0_s, t1_s)``: whether the traffic crossing that crossing has red for
            the whole of ``[t0_s, t1_s]`` (always True where there is no signal).
    """
    centers = np.array([c.polygon.mean(axis=0) for c in net.crossings]).reshape(-1, 2)
    near = np.flatnonzero(np.hypot(*(centers - center).T) < radius_m) if len(centers) else np.zeros(0, np.int64)
    rows: list[tuple[int, Array, Array, float, float]] = []
    for _ in range(count if len(near) else 0):
        c = int(near[int(rng.integers(len(near)))])
        poly = net.crossings[c].polygon
        across = poly[3] - poly[0]
        width = float(np.hypot(*across))
        direction = across / width
        along = (poly[1] - poly[0]) / float(np.hypot(*(poly[1] - poly[0])))
        mid = centers[c] + float(rng.uniform(-0.8, 0.8)) * along
        start = mid - (width / 2 + 0.8) * direction
        end = mid + (width / 2 + 0.8) * direction
        if rng.random() < 0.5:
            start, end = end, start
        speed = float(rng.uniform(1.1, 1.6))
        span = (width + 1.6) / speed
        for _ in range(12):
            t0 = float(rng.uniform(2.0, max(duration_s - 4.0, 2.5)))
            if red_for(c, t0 - 1.0, t0 + span):
                rows.append((c, start, end, t0, speed))
                break
    k = len(rows)
    return Crossers(
        crossing=np.array([r[0] for r in rows], dtype=np.int64),
        start_xy=np.array([r[1] for r in rows], dtype=np.float64).reshape(k, 2),
        end_xy=np.array([r[2] for r in rows], dtype=np.float64).reshape(k, 2),
        start_s=np.array([r[3] for r in rows], dtype=np.float64),
        speed_mps=np.array([r[4] for r in rows], dtype=np.float64),
        length_m=rng.uniform(0.5, 0.9, k),
        width_m=rng.uniform(0.5, 0.8, k),
        height_m=rng.uniform(1.5, 1.95, k),
    )
