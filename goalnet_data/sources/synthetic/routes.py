"""Vehicle routes: lane sequences over the lane graph (with lane changes) turned into dense polylines.

A route is sampled every :data:`ROUTE_STEP_M` metres. Each sample carries the lane it lies on and its
arc length in that lane (``-1`` where the route leaves the map: pulling onto the shoulder, U-turns,
entering a car park), and the speed the road allows there.
"""

from __future__ import annotations

import dataclasses
import math

import numpy as np
from numpy.typing import NDArray

from goalnet_data.geometry.polygon import points_in_polygon
from goalnet_data.sources.synthetic.arcline import connect, poses_array
from goalnet_data.sources.synthetic.layout import LANE_WIDTH_M
from goalnet_data.sources.synthetic.network import RoadNetwork
from goalnet_data.sources.synthetic.simmap import SimMap, turn_weight

Array = NDArray[np.float64]
IntArray = NDArray[np.int64]

ROUTE_STEP_M = 0.5
LANE_CHANGE_M = 30.0


@dataclasses.dataclass(frozen=True)
class Route:
    """A dense route.

    Attributes:
        xy: (P, 2) points every :data:`ROUTE_STEP_M` metres.
        lane: (P,) lane index of each point, -1 off the lane graph.
        s_in_lane: (P,) arc length within that lane.
        speed_mps: (P,) allowed speed.
        lanes: lane indices in driving order.
        entry_s: route arc length at which each of ``lanes`` starts (virtual start for lane changes).
        stop_at_end: the vehicle stops at the end of the route (it parks there) rather than leaving the map.
        compliant: the route follows the lane graph throughout.
        maneuver: "" or the non-compliant manoeuvre ("shoulder", "u_turn", "car_park").
    """

    xy: Array
    lane: IntArray
    s_in_lane: Array
    speed_mps: Array
    lanes: tuple[int, ...]
    entry_s: tuple[float, ...]
    stop_at_end: bool = False
    compliant: bool = True
    maneuver: str = ""

    @property
    def length_m(self) -> float:
        """Route length."""
        return (len(self.xy) - 1) * ROUTE_STEP_M


def _smoothstep(u: Array) -> Array:
    u = np.clip(u, 0.0, 1.0)
    out: Array = u * u * (3 - 2 * u)
    return out


def _lane_points(sm: SimMap, lane: int, s0: float, s1: float) -> tuple[Array, Array]:
    """Points of ``lane`` between arc lengths s0 and s1 (inclusive ends interpolated) and their arc lengths."""
    c, cum = sm.centerlines[lane], sm.cum_m[lane]
    inner = (cum > s0) & (cum < s1)
    s = np.concatenate([[s0], cum[inner], [s1]])
    xy = np.stack([np.interp(s, cum, c[:, 0]), np.interp(s, cum, c[:, 1])], axis=-1)
    return xy, s


def build_route(
    sm: SimMap,
    rng: np.random.Generator,
    start_lane: int,
    start_s: float,
    length_m: float,
    p_lane_change: float = 0.15,
) -> Route:
    """A compliant route from ``(start_lane, start_s)`` over about ``length_m`` metres.

    With probability ``p_lane_change`` the vehicle changes once to a parallel lane of the same road
    (a smooth blend over :data:`LANE_CHANGE_M`); at every lane end it picks a successor at random,
    preferring straight on.
    """
    pts: list[Array] = []
    lab: list[IntArray] = []
    sl: list[Array] = []
    lane, s_begin, total = start_lane, start_s, 0.0
    want_change = rng.random() < p_lane_change
    for _ in range(200):
        length = float(sm.length_m[lane])
        if want_change and not sm.is_item[lane] and sm.parallel[lane] and length - s_begin > LANE_CHANGE_M + 12:
            cand = [j for j in sm.parallel[lane] if sm.successors[j]]
            if cand:
                want_change = False
                alt = int(cand[int(rng.integers(len(cand)))])
                s_c = s_begin + float(rng.uniform(2.0, length - s_begin - LANE_CHANGE_M - 8.0))
                ratio = float(sm.length_m[alt]) / length
                xy, s = _lane_points(sm, lane, s_begin, s_c)
                pts.append(xy)
                lab.append(np.full(len(s), lane, dtype=np.int64))
                sl.append(s)
                sb = np.linspace(s_c, s_c + LANE_CHANGE_M, 31)
                pa = np.stack([np.interp(sb, sm.cum_m[lane], sm.centerlines[lane][:, c]) for c in (0, 1)], axis=-1)
                pb = np.stack(
                    [np.interp(sb * ratio, sm.cum_m[alt], sm.centerlines[alt][:, c]) for c in (0, 1)], axis=-1
                )
                w = _smoothstep((sb - s_c) / LANE_CHANGE_M)[:, None]
                half = sb - s_c >= LANE_CHANGE_M / 2
                pts.append((1 - w) * pa + w * pb)
                lab.append(np.where(half, alt, lane).astype(np.int64))
                sl.append(np.where(half, sb * ratio, sb))
                total += s_c + LANE_CHANGE_M - s_begin
                lane, s_begin, length = alt, (s_c + LANE_CHANGE_M) * ratio, float(sm.length_m[alt])
        xy, s = _lane_points(sm, lane, s_begin, length)
        pts.append(xy)
        lab.append(np.full(len(s), lane, dtype=np.int64))
        sl.append(s)
        total += length - s_begin
        succ = sm.successors[lane]
        if total >= length_m or not succ:
            break
        w8 = np.array([turn_weight(sm.network, x) for x in succ])
        lane, s_begin = int(succ[int(rng.choice(len(succ), p=w8 / w8.sum()))]), 0.0
    return _densify(sm, np.concatenate(pts), np.concatenate(lab), np.concatenate(sl))


def _densify(
    sm: SimMap, xy: Array, lab: IntArray, sl: Array, stop_at_end: bool = False, compliant: bool = True,
    maneuver: str = "",
) -> Route:
    step = np.hypot(*np.diff(xy, axis=0).T)
    keep = np.concatenate([[True], step > 1e-6])
    xy, lab, sl = xy[keep], lab[keep], sl[keep]
    cum = np.concatenate([[0.0], np.cumsum(np.hypot(*np.diff(xy, axis=0).T))])
    n = max(int(cum[-1] / ROUTE_STEP_M) + 1, 2)
    s = np.minimum(np.arange(n) * ROUTE_STEP_M, cum[-1])
    dense = np.stack([np.interp(s, cum, xy[:, 0]), np.interp(s, cum, xy[:, 1])], axis=-1)
    k = np.clip(np.searchsorted(cum, s, side="right") - 1, 0, len(cum) - 1)
    lane = lab[k]
    s_in = np.where(lane >= 0, sl[k] + (s - cum[k]), 0.0)
    speed = np.full(n, 4.0)
    order: list[int] = []
    entry: list[float] = []
    change = np.flatnonzero(np.concatenate([[True], lane[1:] != lane[:-1]]))
    for idx in change:
        li = int(lane[idx])
        if li < 0 or li in order:
            continue
        order.append(li)
        entry.append(float(s[idx] - s_in[idx]))
    for li in order:
        m = lane == li
        speed[m] = np.interp(s_in[m], sm.cum_m[li], sm.speed_mps[li])
    return Route(
        dense, lane.astype(np.int64), s_in, speed, tuple(order), tuple(entry), stop_at_end, compliant, maneuver
    )


def _lanes_to_the_right(sm: SimMap, lane: int, p0: Array, yaw: float) -> int:
    """How many parallel lanes of the same direction lie right of ``lane`` at ``p0`` (heading ``yaw``)."""
    count, cur, seen = 0, lane, {lane}
    while True:
        right = None
        for j in sm.parallel[cur]:
            c = sm.centerlines[j]
            q = c[int(np.argmin(np.hypot(*(c - p0).T)))]
            if j not in seen and (q[0] - p0[0]) * math.sin(yaw) - (q[1] - p0[1]) * math.cos(yaw) > 0.5:
                right = j
                break
        if right is None:
            return count
        count, cur = count + 1, right
        seen.add(right)


def make_noncompliant(sm: SimMap, rng: np.random.Generator, route: Route, at_m: float) -> Route:
    """Replace the route after ``at_m`` with a non-compliant manoeuvre (shoulder stop, U-turn or car park)."""
    i = min(int(at_m / ROUTE_STEP_M), len(route.xy) - 3)
    # start the manoeuvre on a road lane with room left (not inside a junction)
    while i < len(route.xy) - 3:
        ln = int(route.lane[i])
        if ln >= 0 and not sm.is_item[ln] and sm.length_m[ln] - route.s_in_lane[i] > 25.0:
            break
        i += 4
    if i >= len(route.xy) - 3:
        return route
    lane = int(route.lane[i])
    p0, p1 = route.xy[i], route.xy[i + 1]
    yaw = math.atan2(p1[1] - p0[1], p1[0] - p0[0])
    start = (float(p0[0]), float(p0[1]), yaw)
    target = None
    road = sm.network.lanes[lane].road
    mine = sm.network.parking_in_carpark & (sm.network.parking_road == road)
    spots = sm.network.parking_spots[mine]
    if len(spots) and road >= 0:
        d = np.hypot(*(spots[:, :2] - p0).T)
        ahead = (spots[:, 0] - p0[0]) * math.cos(yaw) + (spots[:, 1] - p0[1]) * math.sin(yaw)
        d = np.where(ahead > 8.0, d, np.inf)
        j = int(np.argmin(d))
        if 12.0 < d[j] < 50.0:
            target = (float(spots[j, 0]), float(spots[j, 1]), float(spots[j, 2]))
    if target is not None:
        kind = ["car_park", "u_turn", "shoulder"][int(rng.choice(3, p=[0.6, 0.15, 0.25]))]
    else:
        kind = ["u_turn", "shoulder"][int(rng.choice(2, p=[0.35, 0.65]))]
    if kind != "car_park":
        target = None
    if kind == "u_turn":
        opp = int(sm.opposite[lane]) if lane >= 0 else -1
        if opp < 0 or sm.is_item[lane]:
            kind = "shoulder"
        else:
            c, cum = sm.centerlines[opp], sm.cum_m[opp]
            d = np.hypot(*(c - p0).T)
            j = int(np.argmin(d))
            s_t = float(cum[j]) - 5.0
            if s_t < 1.0 or s_t > float(cum[-1]) - 15.0:
                kind = "shoulder"
            else:
                x = float(np.interp(s_t, cum, c[:, 0]))
                y = float(np.interp(s_t, cum, c[:, 1]))
                k = min(int(np.searchsorted(cum, s_t)), len(c) - 1)
                dd = c[k] - c[k - 1]
                target = (x, y, math.atan2(dd[1], dd[0]))
    if kind == "shoulder":
        off = 3.4 + _lanes_to_the_right(sm, lane, p0, yaw) * LANE_WIDTH_M  # beyond the road's rightmost lane
        ahead = 18.0
        target = (
            p0[0] + ahead * math.cos(yaw) + off * math.sin(yaw),
            p0[1] + ahead * math.sin(yaw) - off * math.cos(yaw),
            yaw,
        )
    if target is None:
        return route
    radii = (6.0, 5.0, 4.5, 4.0, 3.5, 3.0) if kind == "u_turn" else (30.0, 20.0, 14.0, 10.0, 7.0, 5.0)
    path = connect(start, target, radii)
    poses = poses_array(path.discretize(0.5))
    xy = np.concatenate([route.xy[: i + 1], poses[1:, :2]])
    lab = np.concatenate([route.lane[: i + 1], np.full(len(poses) - 1, -1, dtype=np.int64)])
    sl = np.concatenate([route.s_in_lane[: i + 1], np.zeros(len(poses) - 1)])
    stop = True
    if kind == "u_turn":
        opp = int(sm.opposite[lane])
        c, cum = sm.centerlines[opp], sm.cum_m[opp]
        j = int(np.argmin(np.hypot(*(c - np.array(target[:2])).T)))
        s_t = float(cum[j])
        if s_t + 1.0 < float(cum[-1]):
            nxt_lane, s_from = opp, s_t + 0.5
            for _ in range(8):
                lxy, ls = _lane_points(sm, nxt_lane, s_from, float(sm.length_m[nxt_lane]))
                xy = np.concatenate([xy, lxy])
                lab = np.concatenate([lab, np.full(len(ls), nxt_lane, dtype=np.int64)])
                sl = np.concatenate([sl, ls])
                succ = sm.successors[nxt_lane]
                if not succ:
                    break
                nxt_lane, s_from = int(succ[int(rng.integers(len(succ)))]), 0.0
            stop = False
    return _densify(sm, xy, lab, sl, stop_at_end=stop, compliant=False, maneuver=kind)


def crossing_gates(net: RoadNetwork, routes: list[Route], crossings: list[int]) -> list[list[tuple[float, float, int]]]:
    """Where each route runs over the given ped crossings.

    Returns:
        Per route, ``(s_enter, s_leave, crossing)`` (route arc lengths) in route order.
    """
    out: list[list[tuple[float, float, int]]] = [[] for _ in routes]
    for c in crossings:
        poly = net.crossings[c].polygon
        lo, hi = poly.min(axis=0) - 0.5, poly.max(axis=0) + 0.5
        for i, r in enumerate(routes):
            box = np.flatnonzero(((r.xy >= lo) & (r.xy <= hi)).all(axis=1))
            if not len(box):
                continue
            inside = box[points_in_polygon(r.xy[box], poly)]
            if len(inside):
                out[i].append((float(inside[0]) * ROUTE_STEP_M, float(inside[-1]) * ROUTE_STEP_M, c))
    for g in out:
        g.sort()
    return out
