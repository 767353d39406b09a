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

import math

import numpy as np

from goalnet_data.geometry.arcline import ArclinePath, Pose, principal_value
from goalnet_data.map.controls import StopLineType
from goalnet_data.sources.synthetic.arcline import Piece, connect, pieces_from_arcline, straight
from goalnet_data.sources.synthetic.junctions import JunctionBuilder
from goalnet_data.sources.synthetic.layout import (
    LANE_WIDTH_M,
    PARKING_WIDTH_M,
    POCKET_LENGTH_M,
    RING_RADIUS_M,
    ROAD_RADII_M,
    Approach,
    LaneDraft,
    NodeDef,
    RoadDef,
)
from goalnet_data.sources.synthetic.network import (
    AreaRecord,
    Array,
    CityStyle,
    Junction,
    LightRecord,
    MapLane,
    Road,
    RoadNetwork,
    StopLineRecord,
    token,
)
from goalnet_data.sources.synthetic.polygons import offset_polyline, rectangle

__all__ = ["RING_RADIUS_M", "NodeDef", "RoadDef", "build_network"]


def _pieces_to_paths(pieces: list[Piece]) -> list[ArclinePath]:
    return [p.to_arcline() for p in pieces]


def _pose_on(pieces: list[Piece], s: float) -> Pose:
    for p in pieces:
        if s <= p.length_m:
            return p.to_arcline().pose_at(s)
        s -= p.length_m
    return pieces[-1].end_pose


class _Builder(JunctionBuilder):
    def __init__(self, nodes: list[NodeDef], roads: list[RoadDef], style: CityStyle, map_name: str, seed: int):
        self.nodes, self.roads, self.style, self.map_name, self.seed = nodes, roads, style, map_name, seed
        self.rng = np.random.default_rng([seed, 101])
        self.counter: dict[str, int] = {}
        self.lanes: dict[str, LaneDraft] = {}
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
        self.approaches: dict[int, list[Approach]] = {i: [] for i in range(len(nodes))}
        self.incident: dict[int, list[tuple[int, int, float]]] = {i: [] for i in range(len(nodes))}
        self.road_ids: list[str] = []
        self.mouth_crossing: dict[tuple[int, int], str] = {}

    def tok(self, kind: str) -> str:
        i = self.counter.get(kind, 0)
        self.counter[kind] = i + 1
        return token(self.seed, kind, i)

    def add_lane(self, lane: LaneDraft) -> None:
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
            angles = sorted(a for _, _, a in inc)
            gaps = [(angles[(i + 1) % len(angles)] - angles[i]) % (2 * math.pi) for i in range(len(angles))]
            hw = max(self.half_width(self.roads[ri]) for ri, _, _ in inc)
            s = hw / math.tan(min(min(gaps), math.pi / 2) / 2) + 6.0
            out.append(max(s, 14.0) if len(inc) == 2 else s)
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
                    self.add_lane(LaneDraft(a_id, [main.to_arcline()], False, -1, ri))
                    self.add_lane(LaneDraft(c_id, [cont.to_arcline()], False, -1, ri))
                    x, y, yaw = main.end_pose
                    side = (x + LANE_WIDTH_M * math.sin(yaw), y - LANE_WIDTH_M * math.cos(yaw), yaw)
                    taper = (side[0] + 15.0 * math.cos(yaw), side[1] + 15.0 * math.sin(yaw), yaw)
                    bend = connect(main.end_pose, taper)
                    rest = straight(bend.end_pose, POCKET_LENGTH_M - 15.0)
                    self.add_lane(LaneDraft(k_id, [bend, rest.to_arcline()], False, -1, ri, right_only=True))
                    self.link(a_id, c_id)
                    self.link(a_id, k_id)
                    outgoing.append(a_id)
                    incoming.append(c_id)
                    pocket_id = k_id
                else:
                    lid = self.tok("lane")
                    self.add_lane(LaneDraft(lid, _pieces_to_paths(lane_pieces), False, -1, ri))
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
            Approach(ri, direction, incoming or [], pocket, outgoing or [], angle, hw, r.arterial)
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
