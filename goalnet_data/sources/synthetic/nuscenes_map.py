"""A :class:`RoadNetwork` as a nuScenes map expansion v1.3 JSON document (all 19 top-level keys).

Geometry layers (``node``, ``line``, ``polygon``) are shared by the semantic layers; nodes with identical
(millimetre-rounded) coordinates are shared. Lanes and lane connectors carry their exact
``arcline_path_3`` records (full float precision) and ``connectivity`` lists the true successors and
predecessors, so the devkit's ``discretize_lanes`` and ``get_outgoing_lane_ids`` reproduce the generator's
lane graph.
"""

from __future__ import annotations

import math
from typing import Any

import numpy as np

from goalnet_data.geometry.arcline import STRAIGHT_RADIUS_M, ArclinePath
from goalnet_data.sources.synthetic.arcline import poses_array
from goalnet_data.sources.synthetic.network import CANVAS_EDGE_M, JunctionKind, MapLane, RoadNetwork, token
from goalnet_data.sources.synthetic.polygons import lane_polygon

MAP_VERSION = "1.3"
LAYERS = (
    "polygon", "line", "node", "drivable_area", "road_segment", "road_block", "lane", "ped_crossing", "walkway",
    "stop_line", "carpark_area", "road_divider", "lane_divider", "traffic_light", "lane_connector",
)


def _outline_poses(paths: tuple[ArclinePath, ...]) -> np.ndarray[Any, np.dtype[np.float64]]:
    """Poses along a lane for its outline: about 5 cm chord error on arcs, end points only on straights."""
    out = []
    for p in paths:
        straight = p.radius == STRAIGHT_RADIUS_M and p.segment_length[0] == 0.0 and p.segment_length[2] == 0.0
        out.extend(p.discretize(p.length_m if straight else min(max(math.sqrt(0.4 * p.radius), 1.0), 8.0)))
    return poses_array(out)


class _Doc:
    def __init__(self, net: RoadNetwork) -> None:
        self.net = net
        self.seed = net.seed
        self.d: dict[str, Any] = {k: [] for k in LAYERS}
        self.node_of: dict[tuple[float, float], str] = {}
        self.count: dict[str, int] = {}

    def tok(self, kind: str) -> str:
        i = self.count.get(kind, 0)
        self.count[kind] = i + 1
        return token(self.seed, "mx-" + kind, i)

    def node(self, x: float, y: float) -> str:
        key = (round(float(x), 3), round(float(y), 3))
        t = self.node_of.get(key)
        if t is None:
            t = self.tok("node")
            self.node_of[key] = t
            self.d["node"].append({"token": t, "x": key[0], "y": key[1]})
        return t

    def nodes(self, pts: Any) -> list[str]:
        out: list[str] = []
        for x, y in np.asarray(pts, dtype=np.float64).reshape(-1, 2):
            t = self.node(x, y)
            if not out or out[-1] != t:
                out.append(t)
        if len(out) > 1 and out[0] == out[-1]:
            out.pop()
        return out

    def polygon(self, exterior: Any, holes: tuple[Any, ...] = ()) -> str:
        t = self.tok("polygon")
        self.d["polygon"].append(
            {
                "token": t,
                "exterior_node_tokens": self.nodes(exterior),
                "holes": [{"node_tokens": self.nodes(h)} for h in holes if len(h)],
            }
        )
        return t

    def line(self, pts: Any) -> str:
        t = self.tok("line")
        self.d["line"].append({"token": t, "node_tokens": self.nodes(pts)})
        return t


def _edge_line(doc: _Doc, pose: tuple[float, float, float], width: float) -> str:
    x, y, yaw = pose
    nx, ny = -math.sin(yaw) * width / 2, math.cos(yaw) * width / 2
    return doc.line([[x + nx, y + ny], [x - nx, y - ny]])


def build_map_expansion(net: RoadNetwork) -> dict[str, Any]:
    """The map expansion document of ``net`` (ready for ``json.dump``)."""
    doc = _Doc(net)
    d = doc.d
    da_token = doc.tok("drivable_area")
    da_polys: list[str] = []
    road_seg: list[str] = []
    block_tokens: list[list[str]] = []
    for road in net.roads:
        p = doc.polygon(road.polygon)
        da_polys.append(p)
        d["road_segment"].append(
            {"token": road.id, "polygon_token": p, "is_intersection": False, "drivable_area_token": da_token}
        )
        road_seg.append(road.id)
        mine = []
        for btok, poly, from_edge, to_edge in road.blocks:
            d["road_block"].append(
                {
                    "token": btok,
                    "polygon_token": doc.polygon(poly),
                    "from_edge_line_token": doc.line(from_edge),
                    "to_edge_line_token": doc.line(to_edge),
                    "road_segment_token": road.id,
                }
            )
            mine.append(btok)
        block_tokens.append(mine)
        if len(road.divider) >= 2:
            d["road_divider"].append({"token": doc.tok("road_divider"), "line_token": doc.line(road.divider),
                                      "road_segment_token": road.id})
        for div in road.lane_dividers:
            lt = doc.line(div[:: max(len(div) // 12, 1)] if len(div) > 24 else div)
            nodes = d["line"][-1]["node_tokens"]
            d["lane_divider"].append(
                {
                    "token": doc.tok("lane_divider"),
                    "line_token": lt,
                    "lane_divider_segments": [{"node_token": n, "segment_type": "DOUBLE_DASHED_WHITE"} for n in nodes],
                }
            )
    for j in net.junctions:
        p = doc.polygon(j.polygon, (j.hole,) if len(j.hole) else ())
        da_polys.append(p)
        d["road_segment"].append(
            {
                "token": j.id,
                "polygon_token": p,
                "is_intersection": j.kind not in (JunctionKind.MERGE, JunctionKind.BEND),
                "drivable_area_token": da_token,
            }
        )
    d["drivable_area"].append({"token": da_token, "polygon_tokens": da_polys})
    arclines: dict[str, list[dict[str, Any]]] = {}
    connectivity: dict[str, dict[str, list[str]]] = {}
    incoming: dict[str, list[str]] = {lane.id: [] for lane in net.lanes}
    for lane in net.lanes:
        for s in lane.successors:
            incoming[s].append(lane.id)
    for lane in net.lanes:
        _lane_record(doc, lane)
        arclines[lane.id] = [p.to_record() for p in lane.paths]
        connectivity[lane.id] = {"incoming": incoming[lane.id], "outgoing": list(lane.successors)}
    for c in net.crossings:
        if c.junction >= 0:
            seg = net.junctions[c.junction].id
        else:
            seg = road_seg[c.road] if c.road >= 0 else ""
        d["ped_crossing"].append({"token": c.id, "polygon_token": doc.polygon(c.polygon), "road_segment_token": seg})
    for w in net.walkways:
        d["walkway"].append({"token": w.id, "polygon_token": doc.polygon(w.polygon)})
    for cp in net.carparks:
        d["carpark_area"].append(
            {
                "token": cp.id,
                "polygon_token": doc.polygon(cp.polygon),
                "orientation": cp.orientation_rad,
                "road_block_token": block_tokens[cp.road][0] if cp.road >= 0 else "",
            }
        )
    for li in net.lights:
        yaw = li.yaw_rad
        x, y = float(li.position[0]), float(li.position[1])
        dx, dy = 0.4 * math.sin(yaw), 0.4 * math.cos(yaw)
        line = doc.line([[x - dx, y + dy], [x + dx, y - dy]])
        items = [
            {
                "color": color,
                "shape": "CIRCLE",
                "rel_pos": {"tx": 0.0, "ty": 0.0, "tz": 0.3 * (2 - k), "rx": 0.0, "ry": 0.0, "rz": 0.0},
                "to_road_block_tokens": [],
            }
            for k, color in enumerate(("RED", "YELLOW", "GREEN"))
        ]
        d["traffic_light"].append(
            {
                "token": li.id,
                "line_token": line,
                "traffic_light_type": "VERTICAL",
                "from_road_block_token": block_tokens[li.road][li.direction],
                "items": items,
                "pose": {"tx": x, "ty": y, "tz": 2.4, "rx": 0.0, "ry": 0.0, "rz": yaw},
            }
        )
    for sl in net.stop_lines:
        d["stop_line"].append(
            {
                "token": sl.id,
                "polygon_token": doc.polygon(sl.polygon),
                "stop_line_type": sl.type.name,
                "ped_crossing_tokens": list(sl.crossing_ids),
                "traffic_light_tokens": list(sl.light_ids),
                "road_block_token": block_tokens[sl.road][sl.direction] if sl.road >= 0 else "",
            }
        )
    out: dict[str, Any] = {"version": MAP_VERSION, "canvas_edge": list(CANVAS_EDGE_M[net.map_name])}
    for k in ("node", "line", "polygon"):
        out[k] = d[k]
    for k in LAYERS[3:]:
        out[k] = d[k]
    out["arcline_path_3"] = arclines
    out["connectivity"] = connectivity
    return out


def _lane_record(doc: _Doc, lane: MapLane) -> None:
    poses = _outline_poses(lane.paths)
    poly = doc.polygon(lane_polygon(poses, lane.width_m))
    if lane.is_connector:
        doc.d["lane_connector"].append({"token": lane.id, "polygon_token": poly})
        return
    left = np.stack([poses[:, 0] - lane.width_m / 2 * np.sin(poses[:, 2]),
                     poses[:, 1] + lane.width_m / 2 * np.cos(poses[:, 2])], axis=-1)
    right = np.stack([poses[:, 0] + lane.width_m / 2 * np.sin(poses[:, 2]),
                      poses[:, 1] - lane.width_m / 2 * np.cos(poses[:, 2])], axis=-1)
    doc.d["lane"].append(
        {
            "token": lane.id,
            "polygon_token": poly,
            "lane_type": "CAR",
            "from_edge_line_token": _edge_line(doc, lane.paths[0].start_pose, lane.width_m),
            "to_edge_line_token": _edge_line(doc, lane.paths[-1].end_pose, lane.width_m),
            "left_lane_divider_segments": [
                {"node_token": n, "segment_type": "DOUBLE_DASHED_WHITE"} for n in doc.nodes(left)
            ],
            "right_lane_divider_segments": [
                {"node_token": n, "segment_type": "SINGLE_SOLID_WHITE"} for n in doc.nodes(right)
            ],
        }
    )


def empty_map_expansion(map_name: str) -> dict[str, Any]:
    """A valid map expansion document with every layer empty (for locations a dataset does not use)."""
    out: dict[str, Any] = {"version": MAP_VERSION, "canvas_edge": list(CANVAS_EDGE_M[map_name])}
    for k in ("node", "line", "polygon", *LAYERS[3:]):
        out[k] = []
    out["arcline_path_3"] = {}
    out["connectivity"] = {}
    return out
