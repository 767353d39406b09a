"""Junction construction: connectors by lane use, controls (stop lines, signals, crossings), roundabouts.

A mixin of the network builder (:mod:`.builder`): it works on the builder's lane drafts and approach lists.
"""

from __future__ import annotations

import math

import numpy as np

from goalnet_data.geometry.arcline import Pose, principal_value
from goalnet_data.map.controls import StopLineType
from goalnet_data.sources.synthetic import calibration as C
from goalnet_data.sources.synthetic.arcline import Piece, connect
from goalnet_data.sources.synthetic.layout import LANE_WIDTH_M, RING_RADIUS_M, Approach, LaneDraft, NodeDef
from goalnet_data.sources.synthetic.network import (
    AreaRecord,
    Array,
    Control,
    Junction,
    JunctionKind,
    LightRecord,
    StopLineRecord,
    Turn,
)
from goalnet_data.sources.synthetic.polygons import convex_hull, rectangle, ring_polygon


class JunctionBuilder:
    """Junction methods of the network builder; the attributes below are the builder's."""

    nodes: list[NodeDef]
    rng: np.random.Generator
    lanes: dict[str, LaneDraft]
    junctions: list[Junction]
    junction_of_node: dict[int, int]
    stop_lines: list[StopLineRecord]
    lights: list[LightRecord]
    crossings: list[AreaRecord]
    cycles: list[tuple[float, ...]]
    approaches: dict[int, list[Approach]]
    mouth_crossing: dict[tuple[int, int], str]

    def tok(self, kind: str) -> str:
        """A fresh map token of ``kind`` (provided by the builder)."""
        raise NotImplementedError

    def add_lane(self, lane: LaneDraft) -> None:
        """Register a lane draft (provided by the builder)."""
        raise NotImplementedError

    def link(self, a: str, b: str) -> None:
        """Make ``b`` a successor of ``a`` (provided by the builder)."""
        raise NotImplementedError

    def lane_end(self, lid: str) -> Pose:
        """End pose of lane ``lid``."""
        return self.lanes[lid].paths[-1].end_pose

    def lane_start(self, lid: str) -> Pose:
        """Start pose of lane ``lid``."""
        return self.lanes[lid].paths[0].start_pose

    def build_junction(self, ni: int, setback: float) -> None:
        """Connectors, controls, crossings and outline of the junction at node ``ni``."""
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
        priority_yield = control == Control.YIELD and kind not in (JunctionKind.MERGE, JunctionKind.ROUNDABOUT)
        if (control == Control.MINOR_STOP or priority_yield) and not any(ap.arterial for ap in aps):
            # no main road: the axis of the first approach has priority
            for ap in aps:
                ap.arterial = abs(math.sin(ap.angle - aps[0].angle)) < 0.5
        if control == Control.SIGNAL:
            n_ph = max(phases.values()) + 1
            green_s = C.GREEN_TWO_PHASE_S if n_ph <= 2 else C.GREEN_MULTI_PHASE_S
            green = float(self.rng.uniform(*green_s))
            cycle: tuple[float, ...] = (float(self.rng.uniform(0.0, 60.0)), green, C.YELLOW_S, C.ALL_RED_S, float(n_ph))
            main = {phases[ap.road, ap.direction] for ap in aps if ap.arterial and (ap.road, ap.direction) in phases}
            if len(main) == 1 and any(not ap.arterial for ap in aps):
                # a main road crossing minor ones: its phase gets the longer green
                cycle += (float(main.pop()), float(self.rng.uniform(*C.MAIN_GREEN_S)))
            self.cycles.append(cycle)
        else:
            self.cycles.append(())
        for ap in aps:
            if not ap.incoming:
                continue
            made = self._movements(ji, ap, [b for b in aps if b is not ap])
            stype = self._stop_type(control, ap)
            if priority_yield and ap.arterial:
                stype = None  # a yield junction has a priority road: only the minor road yields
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

    def _stop_type(self, control: Control, ap: Approach) -> StopLineType | None:
        if control == Control.SIGNAL:
            return StopLineType.TRAFFIC_LIGHT
        if control == Control.ALL_STOP:
            return StopLineType.STOP_SIGN
        if control == Control.MINOR_STOP:
            return None if ap.arterial else StopLineType.STOP_SIGN
        if control == Control.YIELD:
            return StopLineType.YIELD
        return None

    def _phases(self, aps: list[Approach]) -> dict[tuple[int, int], int]:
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

    def _movements(self, ji: int, ap: Approach, others: list[Approach]) -> list[str]:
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
        self.add_lane(LaneDraft(cid, [path], True, ji, -1, turn))
        self.link(src, cid)
        self.link(cid, dst)
        return cid

    def _stop_line(self, ni: int, ap: Approach, stype: StopLineType, lanes: tuple[str, ...], light: int) -> None:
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

    def _turn_stop(self, ni: int, cid: str, aps: list[Approach]) -> None:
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

    def _roundabout(self, ji: int, center: Array, aps: list[Approach]) -> None:
        gaps = [(aps[(i + 1) % len(aps)].angle - aps[i].angle) % (2 * math.pi) for i in range(len(aps))]
        delta = min(0.5, 0.4 * min(gaps))
        marks: list[tuple[float, str, Approach]] = []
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
            self.add_lane(LaneDraft(ring_ids[i], [Piece(start, 1, RING_RADIUS_M, RING_RADIUS_M * span).to_arcline()],
                                True, ji, -1, Turn.RING))
        for i in range(len(marks)):
            self.link(ring_ids[i - 1], ring_ids[i])
        for i, (_, what, ap) in enumerate(marks):
            ring_pose = self.lane_start(ring_ids[i])
            if what == "entry":
                made = []
                for src in ap.incoming:
                    cid = self.tok("lane_connector")
                    self.add_lane(LaneDraft(cid, [connect(self.lane_end(src), ring_pose)], True, ji, -1, Turn.RIGHT,
                                        control=StopLineType.YIELD))
                    self.link(src, cid)
                    self.link(cid, ring_ids[i])
                    made.append(cid)
                if made:
                    self._stop_line(-1, ap, StopLineType.YIELD, tuple(made), -1)
            elif ap.outgoing:
                cid = self.tok("lane_connector")
                self.add_lane(LaneDraft(cid, [connect(ring_pose, self.lane_start(ap.outgoing[0]))], True, ji, -1,
                                    Turn.RIGHT))
                self.link(ring_ids[i - 1], cid)
                self.link(cid, ap.outgoing[0])
        self.cycles.append(())

