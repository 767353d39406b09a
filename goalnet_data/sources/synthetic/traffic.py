"""Vehicle traffic: IDM car following along routes, with junction reservations, stop signs and signals.

Each vehicle drives along its :class:`Route`; its state is the arc length ``s`` along the route and the
speed ``v``. At every step (``dt``):

- the *leader* is the closest vehicle ahead whose current lane lies on this vehicle's route (so following
  works across lane boundaries and after merges);
- the desired speed looks ahead along the route: the vehicle slows before curves so that it can reach the
  curve's speed with comfortable braking;
- before entering a *junction item* (a connector or roundabout ring piece) a vehicle must reserve it. It
  asks once within a braking-dependent distance of the item: a red light (or a yellow it can stop for)
  refuses, a stop sign refuses until the vehicle has stood at the line for a second, any conflicting
  item reserved by someone else refuses (yielding), and a lower-priority vehicle (``priority_ranks``) is refused
  while it could not clear the conflict zone :data:`calibration.GAP_MARGIN_S` before a higher-priority vehicle
  approaching a conflicting item gets there (gap acceptance). A refused item is a stopped obstacle at its entry;
  a reservation is released once the vehicle has left the item. Vehicles refused for longer than
  :data:`calibration.DEADLOCK_S` by conflicts alone are let through;
- IDM gives the acceleration from the free-road term and the closest obstacle (leader, refused item,
  or the route end of a vehicle that parks there).
"""

from __future__ import annotations

import dataclasses

import numpy as np
from numpy.typing import NDArray

from goalnet_data.map.controls import LightState, StopLineType
from goalnet_data.sources.synthetic import calibration as C
from goalnet_data.sources.synthetic.network import Turn
from goalnet_data.sources.synthetic.routes import ROUTE_STEP_M, Route
from goalnet_data.sources.synthetic.simmap import SimMap

Array = NDArray[np.float64]

LOOKAHEAD_POINTS = 170


@dataclasses.dataclass(frozen=True)
class Drivers:
    """Per-vehicle IDM parameters, shape (A,) each.

    Attributes:
        length_m: vehicle length.
        speed_factor: multiplies the allowed speed (driver's preference).
        accel_mps2: IDM maximum acceleration a.
        decel_mps2: IDM comfortable deceleration b.
        headway_s: IDM time headway T.
        min_gap_m: IDM jam distance s0.
        max_speed_mps: the vehicle's own top speed (cyclists).
        keeps_right: rides at the right edge of the lane (cyclists): others pass it instead of following it.
    """

    length_m: Array
    speed_factor: Array
    accel_mps2: Array
    decel_mps2: Array
    headway_s: Array
    min_gap_m: Array
    max_speed_mps: Array
    keeps_right: NDArray[np.bool_] | None = None


@dataclasses.dataclass(frozen=True)
class TrafficResult:
    """Simulated longitudinal states.

    Attributes:
        times_s: (S,) simulation times (seconds from the scene's simulation start).
        s_m: (A, S) arc length along each route.
        v_mps: (A, S) speed.
        active: (A, S) bool, the vehicle is on the map (it leaves at the end of an open route).
    """

    times_s: Array
    s_m: Array
    v_mps: Array
    active: NDArray[np.bool_]


def priority_ranks(sm: SimMap) -> NDArray[np.int8]:
    """(K,) right of way of each lane as a junction item: a reservation of a lower rank gives way to a higher one.

    0: entered from a stop sign or yield line; 1: a left turn under a signal or from an uncontrolled road (it
    yields to oncoming traffic); 2: everything else (uncontrolled main-road straight and right movements, ring
    lanes, straight or right under a signal). Equal ranks are served in reservation order.
    """
    out = np.full(len(sm.length_m), 2, dtype=np.int8)
    for k, lane in enumerate(sm.network.lanes):
        if sm.control[k] in (StopLineType.STOP_SIGN, StopLineType.YIELD):
            out[k] = 0
        elif lane.turn == Turn.LEFT:
            out[k] = 1
    return out


def _pad(rows: list[Array], fill: float) -> Array:
    n = max(len(r) for r in rows)
    out = np.full((len(rows), n), fill, dtype=np.float64)
    for i, r in enumerate(rows):
        out[i, : len(r)] = r
        out[i, len(r) :] = r[-1] if fill != fill else fill
    return out


def simulate(
    sm: SimMap,
    routes: list[Route],
    start_s: Array,
    start_v: Array,
    drivers: Drivers,
    t0_abs_s: float,
    duration_s: float,
    dt_s: float = 0.25,
    crossing_gates: list[list[tuple[float, float, int]]] | None = None,
    crossing_busy: NDArray[np.bool_] | None = None,
) -> TrafficResult:
    """Simulate vehicles along ``routes``.

    Args:
        sm: the precomputed map.
        routes: (A) routes.
        start_s: (A,) initial arc lengths along the routes.
        start_v: (A,) initial speeds.
        drivers: IDM parameters.
        t0_abs_s: absolute time of the simulation start (traffic-light cycles run on absolute time).
        duration_s: simulated time.
        dt_s: step.
        crossing_gates: per vehicle, ``(s_enter, s_leave, crossing)`` for the ped crossings on its route,
            in route order.
        crossing_busy: (num_crossings, S) bool at the simulation steps: a pedestrian is on the crossing; a
            vehicle that can still stop waits in front of a busy crossing (yielding to pedestrians).

    Returns:
        :class:`TrafficResult` sampled every ``dt_s``.
    """
    n_agents = len(routes)
    n_steps = round(duration_s / dt_s)
    times: Array = np.arange(n_steps + 1, dtype=np.float64) * dt_s
    if n_agents == 0:
        z = np.zeros((0, n_steps + 1))
        return TrafficResult(times, z, z, z.astype(bool))
    lane_r = _pad([r.lane.astype(np.float64) for r in routes], float("nan")).astype(np.int64)
    sin_r = _pad([r.s_in_lane for r in routes], float("nan"))
    speed_r = _pad([r.speed_mps for r in routes], float("nan"))
    n_pts = lane_r.shape[1]
    route_len = np.array([r.length_m for r in routes])
    stop_end = np.array([r.stop_at_end for r in routes])
    n_lanes = len(sm.length_m)
    entry = np.full((n_agents, n_lanes + 1), np.nan)  # column n_lanes: off-map (-1)
    items: list[list[tuple[float, int, float]]] = []
    for i, r in enumerate(routes):
        mine = []
        for lane, e in zip(r.lanes, r.entry_s, strict=True):
            if np.isnan(entry[i, lane]):
                entry[i, lane] = e
            if sm.is_item[lane]:
                mine.append((e, lane, e + float(sm.length_m[lane])))
        items.append(mine)
    ptr = np.zeros(n_agents, dtype=np.int64)
    holders: dict[int, set[int]] = {}
    held: list[set[int]] = [set() for _ in range(n_agents)]
    stop_timer = np.zeros(n_agents)
    wait_timer = np.zeros(n_agents)
    s = start_s.astype(np.float64).copy()
    v = start_v.astype(np.float64).copy()
    active = np.ones(n_agents, dtype=bool)
    half = drivers.length_m / 2
    # items the vehicles already are on are theirs
    for i in range(n_agents):
        for e, lane, end in items[i]:
            if e <= s[i] + half[i] and end >= s[i] - half[i]:
                holders.setdefault(lane, set()).add(i)
                held[i].add(lane)
    s_hist = np.zeros((n_agents, n_steps + 1))
    v_hist = np.zeros((n_agents, n_steps + 1))
    a_hist = np.zeros((n_agents, n_steps + 1), dtype=bool)
    s_hist[:, 0], v_hist[:, 0], a_hist[:, 0] = s, v, active
    rows = np.arange(n_agents)
    with_crossings = [i for i in range(n_agents) if crossing_gates and crossing_gates[i]]
    cptr = np.zeros(n_agents, dtype=np.int64)
    look = np.arange(LOOKAHEAD_POINTS)
    sqrt_ab = 2.0 * np.sqrt(drivers.accel_mps2 * drivers.decel_mps2)
    rank = priority_ranks(sm)

    def cleared(j: int, item: int, other: int) -> bool:
        """Vehicle j's rear has left the zone of ``item`` it shares with ``other``."""
        return bool(s[j] - half[j] > float(entry[j, item]) + sm.conflict_exit_m[item, other] + C.CLEAR_MARGIN_M)

    def committed(j: int, item: int) -> bool:
        """Vehicle j is on ``item`` or too close to stop before it."""
        to_go = float(entry[j, item]) - (s[j] + half[j])
        return bool(to_go < v[j] * v[j] / (2 * C.COMMIT_DECEL_MPS2) + 1.0)

    def gap_free(i: int, lane: int, d: float, arriving: dict[int, list[int]]) -> bool:
        """Gap acceptance: vehicle i (``d`` before ``lane``) can clear each conflict zone in time.

        Each higher-priority vehicle arriving on a conflicting item must reach it at least
        :data:`calibration.GAP_MARGIN_S` after vehicle i has cleared the zone (from its speed, at its IDM acceleration).
        """
        a_i = float(drivers.accel_mps2[i])
        for c in sm.conflicts[lane]:
            if rank[c] <= rank[lane] or c not in arriving:
                continue
            dist = max(d, 0.0) + sm.conflict_exit_m[lane, c] + 2 * half[i] + C.CLEAR_MARGIN_M
            t_clear = (-v[i] + np.sqrt(v[i] * v[i] + 2 * a_i * dist)) / a_i
            for j in arriving[c]:
                if j != i and (float(entry[j, c]) - (s[j] + half[j])) / v[j] < t_clear + C.GAP_MARGIN_S:
                    return False
        return True

    for step in range(1, n_steps + 1):
        t_abs = t0_abs_s + times[step - 1]
        idx = np.clip((s / ROUTE_STEP_M).astype(np.int64), 0, n_pts - 1)
        lane_now = lane_r[rows, idx]
        sin_now = sin_r[rows, idx]
        # ---- leaders
        col = np.where(lane_now >= 0, lane_now, n_lanes)
        e_ij = entry[:, col]  # (A, A): entry of j's lane in i's route
        centre_gap = e_ij + sin_now[None, :] - s[:, None]
        ok = np.isfinite(centre_gap) & (centre_gap > 0) & active[None, :] & (lane_now >= 0)[None, :]
        if drivers.keeps_right is not None:
            ok &= ~(drivers.keeps_right[None, :] & ~drivers.keeps_right[:, None])
        np.fill_diagonal(ok, False)
        gap = np.where(ok, centre_gap - half[:, None] - half[None, :], np.inf)
        lead = np.argmin(gap, axis=1)
        lead_gap = gap[rows, lead]
        lead_v = np.where(np.isfinite(lead_gap), v[lead], 0.0)
        # ---- gates (junction reservations)
        gate_gap = np.full(n_agents, np.inf)
        # vehicles approaching their next junction item without a reservation yet: lower-priority drivers only
        # go into a gap (gap acceptance), not in front of a higher-priority vehicle arriving soon
        arriving: dict[int, list[int]] = {}
        for i in range(n_agents):
            if active[i] and ptr[i] < len(items[i]) and v[i] > C.GAP_MIN_SPEED_MPS:
                e_next, lane_next, _ = items[i][ptr[i]]
                if lane_next not in held[i] and e_next - (s[i] + half[i]) < v[i] * C.GAP_HORIZON_S:
                    arriving.setdefault(lane_next, []).append(i)
        order = np.argsort(
            [items[i][ptr[i]][0] - s[i] if ptr[i] < len(items[i]) else np.inf for i in range(n_agents)],
            kind="stable",
        )
        for i in order:
            if not active[i]:
                continue
            mine = items[i]
            while ptr[i] < len(mine) and mine[ptr[i]][2] < s[i] - half[i]:
                lane = mine[ptr[i]][1]
                holders.get(lane, set()).discard(i)
                held[i].discard(lane)
                ptr[i] += 1
                stop_timer[i] = 0.0
                wait_timer[i] = 0.0
            for lane in list(held[i]):
                # also release items left behind by rerouting
                if not any(it[1] == lane for it in mine[ptr[i] :]):
                    holders.get(lane, set()).discard(i)
                    held[i].discard(lane)
            if ptr[i] >= len(mine):
                continue
            e, lane, _ = mine[ptr[i]]
            if lane in held[i]:
                # already reserved: try to reserve the next item too when it follows directly
                continue
            d = e - (s[i] + half[i])
            request = max(v[i] * v[i] / C.REQUEST_DECEL_X2_MPS2 + C.REQUEST_MIN_M, C.REQUEST_FLOOR_M)
            if d > request:
                # red lights and stop signs are seen from afar: drivers brake for them smoothly (no reservation)
                if d < C.CONTROL_SEEN_M:
                    if sm.light[lane] >= 0:
                        state = sm.light_state(int(sm.light[lane]), t_abs)
                        if state == LightState.RED or (state == LightState.YELLOW and d > v[i] * v[i] / 7.0 + 1.0):
                            gate_gap[i] = d - 0.5
                    elif sm.control[lane] == StopLineType.STOP_SIGN and stop_timer[i] < C.STOP_SIGN_DWELL_S:
                        gate_gap[i] = d - 0.5
                continue
            if lead_gap[i] < d:
                gate_gap[i] = d - 0.5
                continue
            # don't block the box: enter only if there is room behind a slow leader beyond the item
            room = d + float(sm.length_m[lane]) + 2 * half[i] + 1.0
            if lead_gap[i] < room and lead_v[i] < 2.0:
                gate_gap[i] = d - 0.5
                continue
            closed = False
            ctrl = sm.control[lane]
            if sm.light[lane] >= 0:
                state = sm.light_state(int(sm.light[lane]), t_abs)
                if state == LightState.RED or (state == LightState.YELLOW and d > v[i] * v[i] / 7.0 + 1.0):
                    closed = True
            elif ctrl == StopLineType.STOP_SIGN:
                if d < 4.0 and v[i] < C.STOP_SIGN_SPEED_MPS:
                    stop_timer[i] += dt_s
                if stop_timer[i] < C.STOP_SIGN_DWELL_S:
                    closed = True
            yielding: list[tuple[int, int]] = []
            if not closed:
                blocked = False
                for c in sm.conflicts[lane]:
                    for j in holders.get(c, ()):
                        if j == i or cleared(j, c, lane):
                            continue
                        if rank[c] >= rank[lane] or committed(j, c):
                            blocked = True
                        else:
                            yielding.append((j, c))
                if blocked and wait_timer[i] < C.DEADLOCK_S:
                    closed = True
                    if v[i] < 0.5:
                        wait_timer[i] += dt_s
                if not closed and not gap_free(i, lane, d, arriving):
                    closed = True
            if closed:
                gate_gap[i] = d - 0.5
            else:
                holders.setdefault(lane, set()).add(i)
                held[i].add(lane)
                for j, c in yielding:  # lower-priority reservations not yet used give way
                    holders[c].discard(j)
                    held[j].discard(c)
        # ---- ped crossings
        if crossing_gates is not None and crossing_busy is not None:
            for i in with_crossings:
                if not active[i]:
                    continue
                gates = crossing_gates[i]
                while cptr[i] < len(gates) and gates[cptr[i]][1] < s[i] - half[i]:
                    cptr[i] += 1
                if cptr[i] >= len(gates):
                    continue
                s_in, _, c = gates[cptr[i]]
                d = s_in - (s[i] + half[i])
                if -0.5 < d < 30.0 and crossing_busy[c, step - 1] and d > v[i] * v[i] / 12.0 - 0.5:
                    gate_gap[i] = min(gate_gap[i], d - 1.0)
        # ---- route end
        end_gap = np.where(stop_end, route_len - s - half, np.inf)
        # ---- IDM
        ahead = np.clip(idx[:, None] + look[None, :], 0, n_pts - 1)
        lim = speed_r[rows[:, None], ahead] * drivers.speed_factor[:, None]
        dist = np.maximum(look[None, :] * ROUTE_STEP_M - half[:, None], 0.0)
        v0 = np.min(np.sqrt(lim * lim + 2 * C.CURVE_DECEL_MPS2 * dist), axis=1)
        v0 = np.maximum(np.minimum(v0, drivers.max_speed_mps), 0.5)
        obs_gap = np.minimum(np.minimum(lead_gap, gate_gap), end_gap)
        obs_v = np.where(lead_gap <= np.minimum(gate_gap, end_gap), lead_v, 0.0)
        dv = v - obs_v
        s_star = drivers.min_gap_m + np.maximum(0.0, v * drivers.headway_s + v * dv / sqrt_ab)
        inter = np.where(np.isfinite(obs_gap), (s_star / np.maximum(obs_gap, 0.2)) ** 2, 0.0)
        acc = drivers.accel_mps2 * (1 - (v / v0) ** 4 - inter)
        acc = np.maximum(acc, -9.0)
        v_new = np.maximum(v + acc * dt_s, 0.0)
        ds = 0.5 * (v + v_new) * dt_s
        ds = np.minimum(ds, np.maximum(obs_gap - 0.3, 0.0))
        v_new = np.where(ds <= 0.0, 0.0, v_new)
        s = np.where(active, s + ds, s)
        v = np.where(active, v_new, 0.0)
        leaving = active & ~stop_end & (s >= route_len - 0.5)
        for gone in np.flatnonzero(leaving).tolist():
            for lane in held[gone]:
                holders.get(lane, set()).discard(gone)
            held[gone].clear()
        active = active & ~leaving
        s = np.minimum(s, route_len)
        s_hist[:, step], v_hist[:, step], a_hist[:, step] = s, v, active
    return TrafficResult(times, s_hist, v_hist, a_hist)
