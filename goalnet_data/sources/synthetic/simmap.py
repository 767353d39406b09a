"""What the traffic simulation needs to know about a map, precomputed once per world.

Lanes are indexed as in :attr:`RoadNetwork.lanes`. *Junction items* are the lanes a vehicle must reserve
before entering (junction connectors and roundabout ring pieces); two items conflict when their
centerlines come within :data:`CONFLICT_DISTANCE_M` of each other and they neither start together (a fork
from one lane, ordered by car following) nor follow one another.
"""

from __future__ import annotations

import dataclasses
import math

import numpy as np
from numpy.typing import NDArray

from goalnet_data.geometry.polyline import arc_lengths, polyline_curvature
from goalnet_data.map.controls import LightState, StopLineType
from goalnet_data.sources.synthetic import calibration as C
from goalnet_data.sources.synthetic.network import CityStyle, RoadNetwork, Turn

Array = NDArray[np.float64]

CONFLICT_DISTANCE_M = 2.2


@dataclasses.dataclass(frozen=True)
class SimMap:
    """Per-lane arrays for the simulation.

    Attributes:
        network: the map.
        centerlines: per lane (K, 2) centerline (the :meth:`MapLane.centerline`).
        cum_m: per lane (K,) arc length.
        length_m: (N,) lane lengths.
        speed_mps: per lane (K,) speed allowed by the speed limit and the curvature.
        successors: per lane successor indices.
        is_item: (N,) bool, a junction item.
        conflicts: per lane the indices of conflicting items.
        conflict_exit_m: ``(a, b)`` -> arc length on item ``a`` past which a vehicle on ``a`` no longer conflicts
            with item ``b`` (the end of their shared zone), for every conflicting pair.
        control: per lane the stop-line type governing entry (None: uncontrolled).
        light: (N,) int, index of the governing light, -1 for none.
        parallel: per lane, indices of same-direction lanes of the same road (left and right neighbours).
        opposite: per lane, index of the innermost lane of the other direction of its road, -1 for none.
        is_straight: (N,) bool, a lane made of a single straight path.
    """

    network: RoadNetwork
    centerlines: tuple[Array, ...]
    cum_m: tuple[Array, ...]
    length_m: Array
    speed_mps: tuple[Array, ...]
    successors: tuple[tuple[int, ...], ...]
    is_item: NDArray[np.bool_]
    conflicts: tuple[frozenset[int], ...]
    conflict_exit_m: dict[tuple[int, int], float]
    control: tuple[StopLineType | None, ...]
    light: NDArray[np.int64]
    parallel: tuple[tuple[int, ...], ...]
    opposite: NDArray[np.int64]
    is_straight: NDArray[np.bool_]

    def light_state(self, light: int, t_s: float) -> LightState:
        """State of light ``light`` at absolute time ``t_s`` (seconds) from its junction's cycle.

        The cycle runs the phases in order, each green, yellow, then all-red; phase ``main_phase`` (the main
        road's, when the cycle names one) is green for ``main_green_s`` instead of ``green_s``.
        """
        rec = self.network.lights[light]
        cycle = self.network.light_cycles[rec.junction]
        offset, green, yellow, all_red, n_phase = cycle[:5]
        main, main_green = (int(cycle[5]), cycle[6]) if len(cycle) >= 7 else (-1, green)
        greens = [main_green if k == main else green for k in range(int(n_phase))]
        u = (t_s + offset) % (sum(greens) + n_phase * (yellow + all_red))
        for k, g in enumerate(greens):
            slot = g + yellow + all_red
            if u < slot or k == len(greens) - 1:
                if k != rec.phase:
                    return LightState.RED
                if u < g:
                    return LightState.GREEN
                if u < g + yellow:
                    return LightState.YELLOW
                return LightState.RED
            u -= slot
        return LightState.RED

    def light_states(self, light: int, times_s: Array) -> NDArray[np.int8]:
        """(T,) int8 :class:`LightState` values of ``light`` at ``times_s``."""
        return np.array([self.light_state(light, float(t)).value for t in times_s], dtype=np.int8)


def build_sim_map(net: RoadNetwork) -> SimMap:
    """Precompute :class:`SimMap` for ``net``."""
    index = net.lane_index()
    centerlines = tuple(lane.centerline() for lane in net.lanes)
    cums = tuple(arc_lengths(c) for c in centerlines)
    length = np.array([c[-1] for c in cums])
    speeds = []
    local = C.ORGANIC_LOCAL_SPEED_MPS if net.style == CityStyle.ORGANIC else C.LOCAL_SPEED_MPS
    for lane, c in zip(net.lanes, centerlines, strict=True):
        if lane.road >= 0:
            limit = C.ARTERIAL_SPEED_MPS if net.roads[lane.road].arterial else local
        else:
            limit = C.ARTERIAL_SPEED_MPS
        kappa = np.abs(polyline_curvature(c)) if len(c) >= 3 else np.zeros(len(c))
        v = np.minimum(limit, np.sqrt(C.LATERAL_ACCEL_MPS2 / np.maximum(kappa, 1e-6)))
        speeds.append(v)
    successors = tuple(tuple(index[s] for s in lane.successors) for lane in net.lanes)
    is_item = np.array([lane.is_connector for lane in net.lanes], dtype=bool)
    conflicts: list[set[int]] = [set() for _ in net.lanes]
    exits: dict[tuple[int, int], float] = {}
    by_junction: dict[int, list[int]] = {}
    for i, lane in enumerate(net.lanes):
        if is_item[i]:
            by_junction.setdefault(lane.junction, []).append(i)
    for items in by_junction.values():
        for a_pos, a in enumerate(items):
            pa = centerlines[a]
            for b in items[a_pos + 1 :]:
                if b in successors[a] or a in successors[b]:
                    continue
                pb = centerlines[b]
                if np.hypot(*(pa[0] - pb[0])) < 0.5:
                    continue  # a fork from one lane: car following orders them
                if (pa.max(0) < pb.min(0) - 3).any() or (pb.max(0) < pa.min(0) - 3).any():
                    continue
                d = np.hypot(pa[:, None, 0] - pb[None, :, 0], pa[:, None, 1] - pb[None, :, 1])
                if d.min() < CONFLICT_DISTANCE_M:
                    conflicts[a].add(b)
                    conflicts[b].add(a)
                    close = d < CONFLICT_DISTANCE_M
                    exits[a, b] = float(cums[a][int(np.flatnonzero(close.any(axis=1))[-1])])
                    exits[b, a] = float(cums[b][int(np.flatnonzero(close.any(axis=0))[-1])])
    control = tuple(lane.stop_control for lane in net.lanes)
    light = np.array([lane.light for lane in net.lanes], dtype=np.int64)
    # parallel lanes: same road, same heading at the start, not connectors
    groups: dict[tuple[int, int], list[int]] = {}
    for i, lane in enumerate(net.lanes):
        if lane.road < 0 or lane.right_turn_only:
            continue
        yaw = lane.paths[0].start_pose[2]
        ref = net.roads[lane.road]
        d0 = ref.blocks[0][3][0] - ref.blocks[0][2][0]  # along the road's first block
        forward = math.cos(yaw) * d0[0] + math.sin(yaw) * d0[1] > 0
        groups.setdefault((lane.road, 0 if forward else 1), []).append(i)
    parallel: list[tuple[int, ...]] = [() for _ in net.lanes]
    opposite = np.full(len(net.lanes), -1, dtype=np.int64)
    for (road, direction), members in groups.items():
        for i in members:
            si = centerlines[i][0]
            near = [
                j for j in members
                if j != i and abs(float(np.hypot(*(centerlines[j][0] - si))) - net.lanes[i].width_m) < 0.3
            ]
            parallel[i] = tuple(near)
        other = groups.get((road, 1 - direction), [])
        for i in members:
            if other:
                mid = centerlines[i][len(centerlines[i]) // 2]
                dists = [float(np.min(np.hypot(*(centerlines[j] - mid).T))) for j in other]
                opposite[i] = other[int(np.argmin(dists))]
    is_straight = np.array(
        [len(lane.paths) == 1 and lane.paths[0].shape == "LSR" and lane.paths[0].segment_length[0] == 0.0
         and lane.paths[0].segment_length[2] == 0.0 for lane in net.lanes],
        dtype=bool,
    )
    return SimMap(
        network=net,
        centerlines=centerlines,
        cum_m=cums,
        length_m=length,
        speed_mps=tuple(speeds),
        successors=successors,
        is_item=is_item,
        conflicts=tuple(frozenset(c) for c in conflicts),
        conflict_exit_m=exits,
        control=control,
        light=light,
        parallel=tuple(parallel),
        opposite=opposite,
        is_straight=is_straight,
    )


def turn_weight(net: RoadNetwork, lane: int) -> float:
    """Route-choice weight of entering ``lane``: straight on is preferred."""
    t = net.lanes[lane].turn
    straight = C.ORGANIC_STRAIGHT_WEIGHT if net.style == CityStyle.ORGANIC else C.STRAIGHT_WEIGHT
    return {Turn.STRAIGHT: straight, Turn.LEFT: 1.0, Turn.RIGHT: 1.2, Turn.RING: 1.0}.get(t, 1.0)
