"""A hand-made nuScenes dataroot on a map with a ladder of crossovers and a small roundabout (bench_build.py).

Built on the hand-made dataroot of ``tests/sources/nuscenes/nuscenes_handmade.py`` (its fixed tables, token
scheme and map-expansion layout); only the map's lanes and the scene's cars are replaced:

- a ladder: two parallel lanes 3.5 m apart in ``SECTIONS`` sections of ``SECTION_M`` metres, with a crossover in
  each direction over every section, so an 80 m goal path makes 3 or 4 binary choices (8 or 16 lane sequences
  per starting lane; near a section's end the crossovers are starting lanes too);
- a roundabout: a 62.8 m ring (r = 10 m) of four quarter arcs, an entry and a tangential exit at each quarter.

Cars drive along the ladder rails and around the ring at 8-12 m/s in ``SCENES`` scenes of ``FRAMES`` keyframes.
"""

from __future__ import annotations

import json
import math
import sys
from pathlib import Path
from typing import Any

ROOT = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(ROOT / "tests" / "sources" / "nuscenes"))

import nuscenes_handmade as hm  # noqa: E402

SECTIONS = 12
SECTION_M = 20.0
LANE_W = 3.5
RING_C = (320.0, 60.0)
RING_R = 10.0
SCENES = 4
FRAMES = 20
CARS_PER_SCENE = 24


def _straight(x0: float, y0: float, x1: float, y1: float) -> list[dict[str, Any]]:
    yaw = math.atan2(y1 - y0, x1 - x0)
    length = math.hypot(x1 - x0, y1 - y0)
    return [{"start_pose": [x0, y0, yaw], "end_pose": [x1, y1, yaw], "shape": "LSR", "radius": 999.999,
             "segment_length": [0.0, length, 0.0]}]  # fmt: skip


def _quarter(k: int) -> list[dict[str, Any]]:
    cx, cy = RING_C
    a0, a1 = k * math.pi / 2, (k + 1) * math.pi / 2
    start = [cx + RING_R * math.cos(a0), cy + RING_R * math.sin(a0), a0 + math.pi / 2]
    end = [cx + RING_R * math.cos(a1), cy + RING_R * math.sin(a1), a1 + math.pi / 2]
    return [{"start_pose": start, "end_pose": end, "shape": "LSL", "radius": RING_R,
             "segment_length": [RING_R * math.pi / 2, 0.0, 0.0]}]  # fmt: skip


def ladder_map() -> dict[str, Any]:
    """The map expansion JSON (version 1.3) of the ladder and the roundabout."""
    m = hm._map()
    arclines: dict[str, list[dict[str, Any]]] = {}
    outgoing: dict[str, list[str]] = {}
    for i in range(SECTIONS):
        x0, x1 = i * SECTION_M, (i + 1) * SECTION_M
        arclines[f"a{i}"] = _straight(x0, 0.0, x1, 0.0)
        arclines[f"b{i}"] = _straight(x0, LANE_W, x1, LANE_W)
        arclines[f"ab{i}"] = _straight(x0, 0.0, x1, LANE_W)
        arclines[f"ba{i}"] = _straight(x0, LANE_W, x1, 0.0)
        nxt_a = [f"a{i + 1}", f"ab{i + 1}"] if i + 1 < SECTIONS else []
        nxt_b = [f"b{i + 1}", f"ba{i + 1}"] if i + 1 < SECTIONS else []
        outgoing.update({f"a{i}": nxt_a, f"ba{i}": nxt_a, f"b{i}": nxt_b, f"ab{i}": nxt_b})
    cx, cy = RING_C
    for k in range(4):
        arclines[f"ring{k}"] = _quarter(k)
        a1 = (k + 1) * math.pi / 2
        ex, ey, yaw = cx + RING_R * math.cos(a1), cy + RING_R * math.sin(a1), a1 + math.pi / 2
        arclines[f"exit{k}"] = _straight(ex, ey, ex + 40.0 * math.cos(yaw), ey + 40.0 * math.sin(yaw))
        outgoing[f"ring{k}"] = [f"ring{(k + 1) % 4}", f"exit{k}"]
        outgoing[f"exit{k}"] = []
    arclines["entry"] = _straight(cx + RING_R, cy - 50.0, cx + RING_R, cy)
    outgoing["entry"] = ["ring0"]
    incoming: dict[str, list[str]] = {t: [] for t in arclines}
    for a, outs in outgoing.items():
        for b in outs:
            incoming[b].append(a)
    lane_fields = {"lane_type": "CAR", "from_edge_line_token": "", "to_edge_line_token": "",
                   "left_lane_divider_segments": [], "right_lane_divider_segments": []}  # fmt: skip
    nodes: list[dict[str, Any]] = []
    polygons: list[dict[str, Any]] = []
    lanes, connectors = [], []
    for t, arc in arclines.items():
        x0, y0 = arc[0]["start_pose"][:2]
        x1, y1 = arc[-1]["end_pose"][:2]
        box = [(min(x0, x1) - 2, min(y0, y1) - 2), (max(x0, x1) + 2, min(y0, y1) - 2),
               (max(x0, x1) + 2, max(y0, y1) + 2), (min(x0, x1) - 2, max(y0, y1) + 2)]  # fmt: skip
        ntoks = []
        for j, (x, y) in enumerate(box):
            ntoks.append(f"node-{t}-{j}")
            nodes.append({"token": ntoks[-1], "x": x, "y": y})
        polygons.append({"token": f"poly-{t}", "exterior_node_tokens": ntoks, "holes": []})
        if t.startswith(("ab", "ba", "ring")):
            connectors.append({"token": t, "polygon_token": f"poly-{t}"})
        else:
            lanes.append({"token": t, "polygon_token": f"poly-{t}", **lane_fields})
    m.update({
        "lane": lanes, "lane_connector": connectors, "arcline_path_3": arclines,
        "connectivity": {t: {"incoming": incoming[t], "outgoing": outgoing[t]} for t in arclines},
        "stop_line": [], "traffic_light": [], "road_segment": [], "line": [],
        "node": m["node"] + nodes, "polygon": m["polygon"] + polygons,
    })  # fmt: skip
    return m


def _car_pose(kind: int, s: float) -> tuple[float, float, float]:
    """Pose of a car ``s`` metres along route ``kind`` (0: rail a, 1: rail b, 2: the ring)."""
    if kind < 2:
        return s, kind * LANE_W, 0.0
    th = s / RING_R
    cx, cy = RING_C
    return cx + RING_R * math.cos(th), cy + RING_R * math.sin(th), th + math.pi / 2


def write_ladder_dataroot(root: Path, version: str = "v1.0-trainval") -> int:
    """Write the dataroot; returns the number of car annotations."""
    h = hm.make_dataroot(root, version)
    tables = {name: h.read(name) for name in ("scene", "sample", "instance", "sample_annotation", "sample_data",
                                              "ego_pose", "category", "attribute")}  # fmt: skip
    for name in ("scene", "sample", "instance", "sample_annotation", "sample_data", "ego_pose"):
        tables[name] = []
    car, moving = hm.tok("vehicle.car"), hm.tok("vehicle.moving")
    names = ["scene-0061", "scene-0553", "scene-0655", "scene-0757", "scene-0796", "scene-1077"][:SCENES]
    split: dict[str, list[str]] = {}
    n_ann = 0
    for si, name in enumerate(names):
        stoks = [hm.tok(f"{name}-s{k}") for k in range(FRAMES)]
        tables["scene"].append({"token": hm.tok(name), "name": name, "description": "ladder and roundabout",
                                "log_token": hm.tok("log"), "nbr_samples": FRAMES, "first_sample_token": stoks[0],
                                "last_sample_token": stoks[-1]})  # fmt: skip
        for k, st in enumerate(stoks):
            ts = hm.T0_US + si * 100_000_000 + k * 500_000
            tables["sample"].append({"token": st, "timestamp": ts, "scene_token": hm.tok(name),
                                     "prev": stoks[k - 1] if k else "",
                                     "next": stoks[k + 1] if k + 1 < FRAMES else ""})  # fmt: skip
            sd, ep = hm.tok(f"{st}-LIDAR_TOP"), hm.tok(f"{st}-LIDAR_TOP-pose")
            tables["sample_data"].append({"token": sd, "sample_token": st, "ego_pose_token": ep,
                                          "calibrated_sensor_token": hm.tok("cs-lidar"),
                                          "filename": f"samples/LIDAR_TOP/{sd}", "fileformat": "pcd", "width": 0,
                                          "height": 0, "timestamp": ts, "is_key_frame": True, "prev": "",
                                          "next": ""})  # fmt: skip
            tables["ego_pose"].append({"token": ep, "timestamp": ts, "rotation": hm.quat(0.0),
                                       "translation": [-30.0, -20.0, 0.0]})  # fmt: skip
        tokens: list[str] = []
        for c in range(CARS_PER_SCENE):
            inst = f"{name}-car{c}"
            kind = c % 3
            speed = 8.0 + (c * 7 % 5)
            s0 = (c * 37.0) % (SECTIONS * SECTION_M - 120.0) if kind < 2 else c * 9.0
            atoks = [hm.tok(f"{inst}-a{k}") for k in range(FRAMES)]
            tables["instance"].append({"token": hm.tok(inst), "category_token": car, "nbr_annotations": FRAMES,
                                       "first_annotation_token": atoks[0],
                                       "last_annotation_token": atoks[-1]})  # fmt: skip
            for k in range(FRAMES):
                x, y, yaw = _car_pose(kind, s0 + speed * 0.5 * k)
                tables["sample_annotation"].append({
                    "token": atoks[k], "sample_token": stoks[k], "instance_token": hm.tok(inst),
                    "visibility_token": "4", "attribute_tokens": [moving], "translation": [x, y, 0.9],
                    "size": [1.9, 4.5, 1.6], "rotation": hm.quat(yaw), "num_lidar_pts": 10, "num_radar_pts": 1,
                    "prev": atoks[k - 1] if k else "", "next": atoks[k + 1] if k + 1 < FRAMES else "",
                })  # fmt: skip
                n_ann += 1
            tokens += [f"{hm.tok(inst)}_{stoks[k]}" for k in range(4, FRAMES - 12)]
        split[name] = tokens
    for name, rows in tables.items():
        h.write(name, rows)
    h.write_map(ladder_map())
    (root / "maps" / "prediction" / "prediction_scenes.json").write_text(json.dumps(split))
    return n_ann


if __name__ == "__main__":
    print(write_ladder_dataroot(Path(sys.argv[1])))
