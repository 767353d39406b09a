"""Build a :class:`RoadNetwork` from an abstract layout: nodes (junctions) and the roads between them.

Roads are laid out as a reference curve (a straight or a gentle Dubins curve between the two junction
mouths) split into constant-curvature pieces; every lane is an exact lateral offset of those pieces, so it
stays a chain of arcline paths. Junction connectors are Dubins paths (:func:`arcline.connect`) from the end
of an incoming lane to the start of an outgoing lane, so connectivity is exact: a successor starts where its
predecessor ends, to floating-point precision.

Lane use at an approach (right-hand traffic, lanes counted from the right): right turns from the rightmost
lane, or only from a right-turn pocket where one exists; left turns from the leftmost lane; straight-ish
movements lane by lane, extra incoming lanes merging into the outermost outgoing lane.
"""

from __future__ import annotations

import dataclasses
import math

import numpy as np

from goalnet_data.map.controls import StopLineType
from goalnet_data.sources.synthetic.arcline import (
    ArclinePath,
    Piece,
    Pose,
    connect,
    pieces_from_arcline,
    principal_value,
    straight,
)
from goalnet_data.sources.synthetic.network import (
    AreaRecord,
    Array,
    CityStyle,
    Control,
    Junction,
    JunctionKind,
    LightRecord,
    MapLane,
    Road,
    RoadNetwork,
    StopLineRecord,
    Turn,
    token,
)
from goalnet_data.sources.synthetic.polygons import convex_hull, offset_polyline, rectangle, ring_polygon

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
class _Lane:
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
class _Approach:
    road: int
    direction: int  # 0: a -> b, 1: b -> a
    incoming: list[str]  # lane ids ending at the mouth, rightmost first (pocket first when present)
    pocket: str | None
    outgoing: list[str]  # lane ids starting at the mouth (the other direction), rightmost first
    angle: float  # direction of the road leaving the node
    half_width: float
    arterial: bool


def _pieces_to_paths(pieces: list[Piece]) -> list[ArclinePath]:
    return [p.to_arcline() for p in pieces]


def _pose_on(pieces: list[Piece], s: float) -> Pose:
    for p in pieces:
        if s <= p.length_m:
            return p.to_arcline().pose_at(s)
        s -= p.length_m
    return pieces[-1].end_pose


class _Builder:
    def __init__(self, nodes: list[NodeDef], roads: list[RoadDef], style: CityStyle, map_name: str, seed: int):
        self.nodes, self.roads, self.style, self.map_name, self.seed = nodes, roads, style, map_name, seed
        self.rng = np.random.default_rng([seed, 101])
        self.counter: dict[str, int] = {}
        self.lanes: dict[str, _Lane] = {}
        self.lane_order: list[str] = []
        self.junctions: list[Junction] = []
        self.junction_of_node: dict[int, int] = {}
        self.road_records: list[Road] = []
        self.stop_lines: list[StopLineRecord] = []
        self.lights: list[LightRecord] = []
        self.crossings: list[AreaRecord] = []
        self.walkways: list[AreaRecord] = []
        self.carparks: list[AreaRecord] = []
        self.cycles: list[tuple[float, ...]] = []
        self.sidewalks: list[Array] = []
        self.spots: list[tuple[float, float, float]] = []
        self.spot_in_carpark: list[bool] = []
        self.spot_road: list[int] = []
        self.approaches: dict[int, list[_Approach]] = {i: [] for i in range(len(nodes))}
        self.incident: dict[int, list[tuple[int, int, float]]] = {i: [] for i in range(len(nodes))}
        self.road_ids: list[str] = []
        self.mouth_crossing: dict[tuple[int, int], str] = {}

    def tok(self, kind: str) -> str:
        i = self.counter.get(kind, 0)
        self.counter[kind] = i + 1
        return token(self.seed, kind, i)

    def add_lane(self, lane: _Lane) -> None:
        self.lanes[lane.id] = lane
        self.lane_order.append(lane.id)

    def link(self, a: str, b: str) -> None:
        if b not in self.lanes[a].successors:
            self.lanes[a].successors.append(b)

    # ---------------------------------------------------------------- roads
    def half_width(self, r: RoadDef) -> float:
        pocket = LANE_WIDTH_M if (r.pocket_at_a or r.pocket_at_b) else 0.0
        park = PARKING_WIDTH_M if r.parking else 0.0
        return r.median_m / 2 + max(r.lanes_ab, r.lanes_ba) * LANE_WIDTH_M + max(pocket, park)

    def setbacks(self) -> list[float]:
        for ri, r in enumerate(self.roads):
            chord = math.atan2(self.nodes[r.b].y - self.nodes[r.a].y, self.nodes[r.b].x - self.nodes[r.a].x)
            self.incident[r.a].append((ri, 0, principal_value(chord + r.bend_a_rad)))
            self.incident[r.b].append((ri, 1, principal_value(chord + math.pi + r.bend_b_rad)))
        out = []
        for ni, node in enumerate(self.nodes):
            inc = self.incident[ni]
            if len(inc) <= 1:
                out.append(0.0)
                continue
            if node.roundabout:
                out.append(RING_RADIUS_M + 14.0)
                continue
            if len(inc) == 2:
                out.append(14.0)
                continue
            angles = sorted(a for _, _, a in inc)
            gaps = [(angles[(i + 1) % len(angles)] - angles[i]) % (2 * math.pi) for i in range(len(angles))]
            hw = max(self.half_width(self.roads[ri]) for ri, _, _ in inc)
            out.append(hw / math.tan(min(min(gaps), math.pi / 2) / 2) + 6.0)
        return out

    def build_road(self, ri: int, setback: list[float]) -> None:
        r = self.roads[ri]
        na, nb = self.nodes[r.a], self.nodes[r.b]
        ang_a = next(a for i, e, a in self.incident[r.a] if i == ri and e == 0)
        ang_b = next(a for i, e, a in self.incident[r.b] if i == ri and e == 1)
        start: Pose = (na.x + setback[r.a] * math.cos(ang_a), na.y + setback[r.a] * math.sin(ang_a), ang_a)
        end: Pose = (
            nb.x + setback[r.b] * math.cos(ang_b),
            nb.y + setback[r.b] * math.sin(ang_b),
            principal_value(ang_b + math.pi),
        )
        path = connect(start, end, ROAD_RADII_M)
        ref = pieces_from_arcline(path)
        length = path.length_m
        rid = self.tok("road_segment")
        self.road_ids.append(rid)
        hw = self.half_width(r)
        n_dense = 2 if len(ref) == 1 and ref[0].turn == 0 else max(int(length / 4.0), 2)
        dense = np.asarray([_pose_on(ref, s) for s in np.linspace(0.0, length, n_dense)])
        blocks = []
        dividers = []
        for direction in (0, 1):
            n = r.lanes_ab if direction == 0 else r.lanes_ba
            pieces = ref if direction == 0 else [p.reversed() for p in reversed(ref)]
            pocket = r.pocket_at_b if direction == 0 else r.pocket_at_a
            pocket_ok = pocket and len(ref) == 1 and ref[0].turn == 0 and length >= 2 * POCKET_LENGTH_M
            incoming: list[str] = []
            outgoing: list[str] = []
            pocket_id = None
            for k in range(n):
                off = -(r.median_m / 2 + LANE_WIDTH_M / 2 + k * LANE_WIDTH_M)
                lane_pieces = [p.offset(off) for p in pieces]
                if pocket_ok and k == n - 1:
                    p0 = lane_pieces[0]
                    s_f = length - POCKET_LENGTH_M
                    main = straight(p0.start_pose, s_f)
                    cont = straight(main.end_pose, POCKET_LENGTH_M)
                    a_id, c_id, k_id = self.tok("lane"), self.tok("lane"), self.tok("lane")
                    self.add_lane(_Lane(a_id, [main.to_arcline()], False, -1, ri))
                    self.add_lane(_Lane(c_id, [cont.to_arcline()], False, -1, ri))
                    x, y, yaw = main.end_pose
                    side = (x + LANE_WIDTH_M * math.sin(yaw), y - LANE_WIDTH_M * math.cos(yaw), yaw)
                    taper = (side[0] + 15.0 * math.cos(yaw), side[1] + 15.0 * math.sin(yaw), yaw)
                    bend = connect(main.end_pose, taper)
                    rest = straight(bend.end_pose, POCKET_LENGTH_M - 15.0)
                    self.add_lane(_Lane(k_id, [bend, rest.to_arcline()], False, -1, ri, right_only=True))
                    self.link(a_id, c_id)
                    self.link(a_id, k_id)
                    outgoing.append(a_id)
                    incoming.append(c_id)
                    pocket_id = k_id
                else:
                    lid = self.tok("lane")
                    self.add_lane(_Lane(lid, _pieces_to_paths(lane_pieces), False, -1, ri))
                    outgoing.append(lid)
                    incoming.append(lid)
                if k > 0:
                    line = offset_polyline(dense if direction == 0 else self._reverse(dense), off + LANE_WIDTH_M / 2)
                    dividers.append(line)
            # rightmost first
            incoming.reverse()
            outgoing.reverse()
            if pocket_id is not None:
                incoming.insert(0, pocket_id)
            node_to, node_from = (r.b, r.a) if direction == 0 else (r.a, r.b)
            ang_to = ang_b if direction == 0 else ang_a
            ang_from = ang_a if direction == 0 else ang_b
            self._approach(node_to, ri, direction, ang_to, incoming=incoming, pocket=pocket_id, hw=hw, r=r)
            self._approach(node_from, ri, 1 - direction, ang_from, outgoing=outgoing, hw=hw, r=r)
            side_dense = dense if direction == 0 else self._reverse(dense)
            inner = offset_polyline(side_dense, -r.median_m / 2)
            outer = offset_polyline(side_dense, -(r.median_m / 2 + n * LANE_WIDTH_M))
            poly = np.concatenate([inner, outer[::-1]])
            edges = (np.stack([inner[0], outer[0]]), np.stack([inner[-1], outer[-1]]))
            blocks.append((self.tok("road_block"), poly, edges[0], edges[1]))
            if r.parking:
                self._parking(ri, side_dense, -(r.median_m / 2 + n * LANE_WIDTH_M + PARKING_WIDTH_M / 2), pocket_ok)
        left = offset_polyline(dense, hw)
        right = offset_polyline(dense, -hw)
        divider = dense[:, :2] if r.median_m == 0 else offset_polyline(dense, r.median_m / 2)
        self.road_records.append(
            Road(rid, np.concatenate([left, right[::-1]]), tuple(blocks), divider, tuple(dividers), r.arterial)
        )
        for sign in (1.0, -1.0):
            inner = offset_polyline(dense, sign * (hw + 0.5))
            outer = offset_polyline(dense, sign * (hw + 3.5))
            self.walkways.append(AreaRecord(self.tok("walkway"), np.concatenate([inner, outer[::-1]]), ri))
            walk = offset_polyline(dense, sign * (hw + 2.0))
            self.sidewalks.append(walk if sign > 0 else walk[::-1])
        if r.midblock_crossing and length > 90:
            self._midblock(ri, ref, length, hw, r)
        if r.carpark and length > 60:
            x, y, yaw = _pose_on(ref, length / 2)
            c = (x + (hw + 12.0) * -math.sin(yaw), y + (hw + 12.0) * math.cos(yaw))
            poly = rectangle(c, yaw, 30.0, 16.0)
            self.carparks.append(AreaRecord(self.tok("carpark_area"), poly, ri, principal_value(yaw + math.pi / 2)))
            for row in (-4.0, 4.0):
                for j in range(-5, 6):
                    px = c[0] + j * 2.7 * math.cos(yaw) - row * math.sin(yaw)
                    py = c[1] + j * 2.7 * math.sin(yaw) + row * math.cos(yaw)
                    self.spots.append((px, py, principal_value(yaw + math.pi / 2)))
                    self.spot_in_carpark.append(True)
                    self.spot_road.append(ri)

    @staticmethod
    def _reverse(dense: Array) -> Array:
        out = dense[::-1].copy()
        out[:, 2] = np.mod(out[:, 2] + 2 * math.pi, 2 * math.pi) - math.pi
        return out

    def _approach(
        self,
        node: int,
        ri: int,
        direction: int,
        angle: float,
        *,
        incoming: list[str] | None = None,
        outgoing: list[str] | None = None,
        pocket: str | None = None,
        hw: float,
        r: RoadDef,
    ) -> None:
        for ap in self.approaches[node]:
            if ap.road == ri and ap.direction == direction:
                if incoming is not None:
                    ap.incoming, ap.pocket = incoming, pocket
                if outgoing is not None:
                    ap.outgoing = outgoing
                return
        self.approaches[node].append(
            _Approach(ri, direction, incoming or [], pocket, outgoing or [], angle, hw, r.arterial)
        )

    def _parking(self, ri: int, dense: Array, off: float, pocket: bool) -> None:
        line = offset_polyline(dense, off)
        seg = np.hypot(*np.diff(line, axis=0).T)
        cum = np.concatenate([[0.0], np.cumsum(seg)])
        end = cum[-1] - (POCKET_LENGTH_M + 5 if pocket else 12.0)
        for s in np.arange(12.0, end, 6.5):
            x, y = np.interp(s, cum, line[:, 0]), np.interp(s, cum, line[:, 1])
            k = min(int(np.searchsorted(cum, s)), len(line) - 1)
            yaw = float(dense[k, 2])
            self.spots.append((float(x), float(y), yaw))
            self.spot_in_carpark.append(False)
            self.spot_road.append(ri)

    def _midblock(self, ri: int, ref: list[Piece], length: float, hw: float, r: RoadDef) -> None:
        x, y, yaw = _pose_on(ref, length / 2)
        cw = AreaRecord(self.tok("ped_crossing"), rectangle((x, y), yaw, 3.0, 2 * hw), ri)
        self.crossings.append(cw)
        for direction in (0, 1):
            d = 1.0 if direction == 0 else -1.0
            n = r.lanes_ab if direction == 0 else r.lanes_ba
            lat = -(r.median_m / 2 + n * LANE_WIDTH_M / 2) * d
            sx = x - d * 3.0 * math.cos(yaw) - lat * math.sin(yaw)
            sy = y - d * 3.0 * math.sin(yaw) + lat * math.cos(yaw)
            lanes = tuple(
                lid
                for lid in self.lane_order
                if self.lanes[lid].road == ri and not self.lanes[lid].is_connector
                and self._lane_direction(lid, yaw) == direction
            )
            poly = rectangle((sx, sy), yaw, 0.6, n * LANE_WIDTH_M)
            self.stop_lines.append(
                StopLineRecord(
                    self.tok("stop_line"), StopLineType.PED_CROSSING, poly, lanes, (cw.id,), (), ri, direction
                )
            )

    def _lane_direction(self, lid: str, yaw: float) -> int:
        y0 = self.lanes[lid].paths[0].start_pose[2]
        return 0 if abs(principal_value(y0 - yaw)) < math.pi / 2 else 1

    # ----------------------------------------------------------- junctions
    def lane_end(self, lid: str) -> Pose:
        return self.lanes[lid].paths[-1].end_pose

    def lane_start(self, lid: str) -> Pose:
        return self.lanes[lid].paths[0].start_pose

    def build_junction(self, ni: int, setback: float) -> None:
        aps = sorted(self.approaches[ni], key=lambda a: (a.angle, a.road))
        if len(aps) <= 1:
            return
        node = self.nodes[ni]
        center = np.array([node.x, node.y])
        if node.roundabout:
            kind = JunctionKind.ROUNDABOUT
        elif len(aps) == 2:
            la = [len([x for x in a.incoming if x != a.pocket]) for a in aps]
            lo = [len(a.outgoing) for a in aps]
            kind = JunctionKind.MERGE if la[0] != lo[1] or la[1] != lo[0] else JunctionKind.BEND
        else:
            kind = {3: JunctionKind.T, 4: JunctionKind.FOUR_WAY, 5: JunctionKind.FIVE_WAY}.get(
                len(aps), JunctionKind.SIX_WAY
            )
        control = node.control
        if kind in (JunctionKind.BEND, JunctionKind.MERGE):
            control = Control.YIELD if kind == JunctionKind.MERGE else Control.NONE
        if kind == JunctionKind.ROUNDABOUT:
            control = Control.YIELD
        ji = len(self.junctions)
        jid = self.tok("road_segment")
        corners = []
        for ap in aps:
            u = np.array([math.cos(ap.angle), math.sin(ap.angle)])
            v = np.array([-u[1], u[0]])
            for s in (-1.0, 1.0):
                corners.append(center + setback * u + s * ap.half_width * v)
        if kind == JunctionKind.ROUNDABOUT:
            polygon = ring_polygon(center, setback - 4.0, 48)
            for ap in aps:
                u = np.array([math.cos(ap.angle), math.sin(ap.angle)])
                v = np.array([-u[1], u[0]])
                polygon = np.concatenate([polygon, [center + setback * u + ap.half_width * v]])
            polygon = convex_hull(np.concatenate([polygon, np.asarray(corners)]))
            hole = ring_polygon(center, RING_RADIUS_M - LANE_WIDTH_M / 2 - 0.5, 32)[::-1]
        else:
            polygon = convex_hull(np.asarray(corners))
            hole = np.zeros((0, 2))
        self.junctions.append(Junction(jid, kind, control, center, polygon, hole))
        self.junction_of_node[ni] = ji
        crossings_here = control in (Control.SIGNAL, Control.ALL_STOP, Control.MINOR_STOP)
        if crossings_here:
            for ap in aps:
                c = center + (setback - 3.0) * np.array([math.cos(ap.angle), math.sin(ap.angle)])
                poly = rectangle(c, ap.angle, 3.0, 2 * ap.half_width)
                cw = AreaRecord(self.tok("ped_crossing"), poly, ap.road, 0.0, ji)
                self.crossings.append(cw)
                self.mouth_crossing[(ni, ap.road)] = cw.id
        if kind == JunctionKind.ROUNDABOUT:
            self._roundabout(ji, center, aps)
            return
        phases = self._phases(aps) if control == Control.SIGNAL else {}
        if control == Control.MINOR_STOP and not any(ap.arterial for ap in aps):
            # no main road: the axis of the first approach has priority
            for ap in aps:
                ap.arterial = abs(math.sin(ap.angle - aps[0].angle)) < 0.5
        if control == Control.SIGNAL:
            n_ph = max(phases.values()) + 1
            green = float(self.rng.uniform(15.0, 28.0))
            self.cycles.append((float(self.rng.uniform(0.0, 60.0)), green, 3.0, 1.5, float(n_ph)))
        else:
            self.cycles.append(())
        for ap in aps:
            if not ap.incoming:
                continue
            made = self._movements(ji, ap, [b for b in aps if b is not ap])
            stype = self._stop_type(control, ap)
            light = -1
            if control == Control.SIGNAL:
                x, y, yaw = self.lane_end(ap.incoming[0])
                light = len(self.lights)
                pos = np.array([x + 2.5 * math.sin(yaw), y - 2.5 * math.cos(yaw)])
                self.lights.append(
                    LightRecord(self.tok("traffic_light"), ji, phases[ap.road, ap.direction], pos,
                                principal_value(yaw + math.pi), tuple(made), ap.road, ap.direction)
                )
            for cid in made:
                self.lanes[cid].control = stype
                self.lanes[cid].light = light
            if stype is not None:
                self._stop_line(ni, ap, stype, tuple(made), light)
            if control == Control.SIGNAL:
                for cid in made:
                    if self.lanes[cid].turn == Turn.RIGHT:
                        self._turn_stop(ni, cid, aps)

    def _stop_type(self, control: Control, ap: _Approach) -> StopLineType | None:
        if control == Control.SIGNAL:
            return StopLineType.TRAFFIC_LIGHT
        if control == Control.ALL_STOP:
            return StopLineType.STOP_SIGN
        if control == Control.MINOR_STOP:
            return None if ap.arterial else StopLineType.STOP_SIGN
        if control == Control.YIELD:
            return StopLineType.YIELD
        return None

    def _phases(self, aps: list[_Approach]) -> dict[tuple[int, int], int]:
        phase: dict[tuple[int, int], int] = {}
        n = 0
        for i, a in enumerate(aps):
            key = (a.road, a.direction)
            if key in phase:
                continue
            phase[key] = n
            for b in aps[i + 1 :]:
                kb = (b.road, b.direction)
                if kb not in phase and abs(principal_value(a.angle - b.angle - math.pi)) < 0.6:
                    phase[kb] = n
                    break
            n += 1
        return phase

    def _movements(self, ji: int, ap: _Approach, others: list[_Approach]) -> list[str]:
        """Connectors from ``ap``'s incoming lanes; returns their ids."""
        through = [lid for lid in ap.incoming if lid != ap.pocket]
        arrive = self.lane_end(through[0])[2]
        targets = []
        for b in others:
            if not b.outgoing:
                continue
            depart = self.lane_start(b.outgoing[0])[2]
            delta = principal_value(depart - arrive)
            if abs(delta) > 2.3:
                continue
            targets.append((delta, b))
        targets.sort(key=lambda t: t[0])
        made: list[str] = []
        if not targets:
            return made
        for idx, (delta, b) in enumerate(targets):
            if delta < -0.5 and idx == 0:
                src = ap.pocket or through[0]
                made.append(self._connector(ji, src, b.outgoing[0], Turn.RIGHT))
            elif delta > 0.5 and idx == len(targets) - 1 and len(targets) > 1:
                made.append(self._connector(ji, through[-1], b.outgoing[-1], Turn.LEFT))
            else:
                turn = Turn.STRAIGHT if abs(delta) <= 0.5 else (Turn.RIGHT if delta < 0 else Turn.LEFT)
                n_in, n_out = len(through), len(b.outgoing)
                for i, src in enumerate(through):
                    made.append(self._connector(ji, src, b.outgoing[min(i, n_out - 1)], turn))
                for j in range(n_in, n_out):
                    made.append(self._connector(ji, through[-1], b.outgoing[j], turn))
        return made

    def _connector(self, ji: int, src: str, dst: str, turn: Turn) -> str:
        for cid in self.lanes[src].successors:
            if dst in self.lanes[cid].successors:
                return cid
        path = connect(self.lane_end(src), self.lane_start(dst))
        cid = self.tok("lane_connector")
        self.add_lane(_Lane(cid, [path], True, ji, -1, turn))
        self.link(src, cid)
        self.link(cid, dst)
        return cid

    def _stop_line(self, ni: int, ap: _Approach, stype: StopLineType, lanes: tuple[str, ...], light: int) -> None:
        ends = [self.lane_end(lid) for lid in ap.incoming]
        x = float(np.mean([e[0] for e in ends]))
        y = float(np.mean([e[1] for e in ends]))
        yaw = ends[0][2]
        c = (x - 0.5 * math.cos(yaw), y - 0.5 * math.sin(yaw))
        poly = rectangle(c, yaw, 1.0, len(ends) * LANE_WIDTH_M)
        cw = self.mouth_crossing.get((ni, ap.road))
        self.stop_lines.append(
            StopLineRecord(
                self.tok("stop_line"), stype, poly, lanes, (cw,) if cw else (),
                (self.lights[light].id,) if light >= 0 else (), ap.road, ap.direction,
            )
        )

    def _turn_stop(self, ni: int, cid: str, aps: list[_Approach]) -> None:
        lane = self.lanes[cid]
        dst = lane.successors[0]
        exit_ap = next((a for a in aps if dst in a.outgoing), None)
        cw = self.mouth_crossing.get((ni, exit_ap.road)) if exit_ap else None
        if cw is None:
            return
        path = lane.paths[0]
        x, y, yaw = path.pose_at(max(path.length_m - 5.0, path.length_m * 0.5))
        poly = rectangle((x, y), yaw, 1.0, LANE_WIDTH_M)
        self.stop_lines.append(StopLineRecord(self.tok("stop_line"), StopLineType.TURN_STOP, poly, (cid,), (cw,)))

    def _roundabout(self, ji: int, center: Array, aps: list[_Approach]) -> None:
        gaps = [(aps[(i + 1) % len(aps)].angle - aps[i].angle) % (2 * math.pi) for i in range(len(aps))]
        delta = min(0.5, 0.4 * min(gaps))
        marks: list[tuple[float, str, _Approach]] = []
        for ap in aps:
            marks.append((ap.angle - delta, "exit", ap))
            marks.append((ap.angle + delta, "entry", ap))
        marks.sort(key=lambda m: m[0])
        ring_ids = [self.tok("lane_connector") for _ in marks]
        for i, (a0, _, _) in enumerate(marks):
            a1 = marks[(i + 1) % len(marks)][0]
            span = (a1 - a0) % (2 * math.pi)
            start = (
                float(center[0] + RING_RADIUS_M * math.cos(a0)),
                float(center[1] + RING_RADIUS_M * math.sin(a0)),
                principal_value(a0 + math.pi / 2),
            )
            self.add_lane(_Lane(ring_ids[i], [Piece(start, 1, RING_RADIUS_M, RING_RADIUS_M * span).to_arcline()],
                                True, ji, -1, Turn.RING))
        for i in range(len(marks)):
            self.link(ring_ids[i - 1], ring_ids[i])
        for i, (_, what, ap) in enumerate(marks):
            ring_pose = self.lane_start(ring_ids[i])
            if what == "entry":
                made = []
                for src in ap.incoming:
                    cid = self.tok("lane_connector")
                    self.add_lane(_Lane(cid, [connect(self.lane_end(src), ring_pose)], True, ji, -1, Turn.RIGHT,
                                        control=StopLineType.YIELD))
                    self.link(src, cid)
                    self.link(cid, ring_ids[i])
                    made.append(cid)
                if made:
                    self._stop_line(-1, ap, StopLineType.YIELD, tuple(made), -1)
            elif ap.outgoing:
                cid = self.tok("lane_connector")
                self.add_lane(_Lane(cid, [connect(ring_pose, self.lane_start(ap.outgoing[0]))], True, ji, -1,
                                    Turn.RIGHT))
                self.link(ring_ids[i - 1], cid)
                self.link(cid, ap.outgoing[0])
        self.cycles.append(())

    # --------------------------------------------------------------- result
    def build(self) -> RoadNetwork:
        setback = self.setbacks()
        for ri in range(len(self.roads)):
            self.build_road(ri, setback)
        for ni in range(len(self.nodes)):
            self.build_junction(ni, setback[ni])
        lanes = []
        for lid in self.lane_order:
            lane = self.lanes[lid]
            lanes.append(
                MapLane(
                    id=lane.id,
                    paths=tuple(lane.paths),
                    successors=tuple(lane.successors),
                    is_connector=lane.is_connector,
                    junction=lane.junction,
                    road=lane.road,
                    width_m=LANE_WIDTH_M,
                    turn=lane.turn,
                    right_turn_only=lane.right_only,
                    stop_control=lane.control,
                    light=lane.light,
                )
            )
        spots = np.asarray(self.spots, dtype=np.float64).reshape(-1, 3)
        return RoadNetwork(
            map_name=self.map_name,
            style=self.style,
            seed=self.seed,
            lanes=tuple(lanes),
            junctions=tuple(self.junctions),
            roads=tuple(self.road_records),
            stop_lines=tuple(self.stop_lines),
            lights=tuple(self.lights),
            crossings=tuple(self.crossings),
            walkways=tuple(self.walkways),
            carparks=tuple(self.carparks),
            light_cycles=tuple(self.cycles),
            sidewalks=tuple(self.sidewalks),
            parking_spots=spots,
            parking_in_carpark=np.asarray(self.spot_in_carpark, dtype=bool),
            parking_road=np.asarray(self.spot_road, dtype=np.int64),
        )


def build_network(
    nodes: list[NodeDef], roads: list[RoadDef], style: CityStyle, map_name: str, seed: int
) -> RoadNetwork:
    """Lay out lanes, junction connectors, controls and areas for a node/road layout.

    Args:
        nodes: layout nodes; a node with one road is a dead end at the map border.
        roads: layout roads between nodes.
        style: the city style (recorded).
        map_name: the location name to write under.
        seed: seed of the map tokens and of the signal timings.

    Returns:
        The :class:`RoadNetwork`.
    """
    return _Builder(nodes, roads, style, map_name, seed).build()
