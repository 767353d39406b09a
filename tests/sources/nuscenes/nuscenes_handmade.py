"""A tiny hand-made nuScenes dataroot (all 13 v1.0 tables, map expansion v1.3, prediction split).

Scene "scene-0061" (a mini_train name) has 6 keyframes on map singapore-onenorth:
- car A is annotated at frames 0, 1, 3, 4, 5 (a gap at 2: its prev/next links skip it), parked at frame 0;
- pedestrian P at frames 1, 2;
Scene "scene-0103" (mini_val) has 3 keyframes with car B at all of them.
Keyframe times: 0.5 s apart except frame 5 of scene-0061, 0.66 s after frame 4 (past the 0.15 s buffer).
The sensor tables give a LIDAR_TOP key frame (and a non-key CAM_FRONT row) per sample, so there is an ego.

The map is notes §3.5's: lane L1 straight 'LSR' r=999.999 [0, 50, 0] from (0, 0) east; connector C1 'LSL'
r=10 [5 pi, 0, 0] (a 90-degree left turn to (60, 10)); lane L2 'RSL' [0, 40, 0] north from (60, 10). An
intersection road segment covers C1, a TRAFFIC_LIGHT stop line at the end of L1 lists light TL1.
"""

from __future__ import annotations

import dataclasses
import hashlib
import json
import math
from pathlib import Path
from typing import Any

MAP_NAME = "singapore-onenorth"
T0_US = 1_532_402_927_647_951


def tok(name: str) -> str:
    """A 32-hex token (no '_': the prediction split joins tokens with '_')."""
    return hashlib.md5(name.encode()).hexdigest()


@dataclasses.dataclass
class HandMade:
    """Paths and the token names of the hand-made dataroot."""

    root: Path
    version: str

    @property
    def vdir(self) -> Path:
        return self.root / self.version

    def table_path(self, table: str) -> Path:
        return self.vdir / f"{table}.json"

    def read(self, table: str) -> Any:
        return json.loads(self.table_path(table).read_text())

    def write(self, table: str, data: Any) -> None:
        self.table_path(table).write_text(json.dumps(data, indent=1))

    @property
    def map_path(self) -> Path:
        return self.root / "maps" / "expansion" / f"{MAP_NAME}.json"

    def read_map(self) -> Any:
        return json.loads(self.map_path.read_text())

    def write_map(self, data: Any) -> None:
        self.map_path.write_text(json.dumps(data))


def quat(yaw: float) -> list[float]:
    return [math.cos(yaw / 2), 0.0, 0.0, math.sin(yaw / 2)]


def _tables() -> dict[str, list[dict[str, Any]]]:
    cats = ["vehicle.car", "human.pedestrian.adult"]
    attrs = ["vehicle.moving", "vehicle.parked", "pedestrian.moving"]
    t: dict[str, list[dict[str, Any]]] = {
        "category": [{"token": tok(c), "name": c, "description": c} for c in cats],
        "attribute": [{"token": tok(a), "name": a, "description": a} for a in attrs],
        "visibility": [{"token": "4", "level": "v80-100", "description": "full"}],
        "log": [{"token": tok("log"), "logfile": "n015-test", "vehicle": "n015", "date_captured": "2018-07-24",
                 "location": MAP_NAME}],
        "map": [{"token": tok("map"), "log_tokens": [tok("log")], "category": "semantic_prior",
                 "filename": f"maps/{tok('map')}.png"}],
        "sensor": [{"token": tok("lidar"), "channel": "LIDAR_TOP", "modality": "lidar"},
                   {"token": tok("cam"), "channel": "CAM_FRONT", "modality": "camera"}],
        "calibrated_sensor": [
            {"token": tok("cs-lidar"), "sensor_token": tok("lidar"), "translation": [0.0, 0.0, 1.8],
             "rotation": [1.0, 0.0, 0.0, 0.0], "camera_intrinsic": []},
            {"token": tok("cs-cam"), "sensor_token": tok("cam"), "translation": [1.0, 0.0, 1.5],
             "rotation": [1.0, 0.0, 0.0, 0.0], "camera_intrinsic": []},
        ],
        "scene": [], "sample": [], "instance": [], "sample_annotation": [], "sample_data": [], "ego_pose": [],
    }  # fmt: skip
    scenes = {
        "scene-0061": [0.0, 0.5, 1.0, 1.5, 2.0, 2.66],
        "scene-0103": [100.0, 100.5, 101.0],
    }
    for name, times in scenes.items():
        stoks = [tok(f"{name}-s{k}") for k in range(len(times))]
        t["scene"].append({"token": tok(name), "name": name, "description": f"hand-made {name}",
                           "log_token": tok("log"), "nbr_samples": len(times), "first_sample_token": stoks[0],
                           "last_sample_token": stoks[-1]})  # fmt: skip
        for k, (st, sec) in enumerate(zip(stoks, times, strict=True)):
            ts = T0_US + round(sec * 1e6)
            nxt = stoks[k + 1] if k + 1 < len(stoks) else ""
            t["sample"].append({"token": st, "timestamp": ts, "scene_token": tok(name),
                                "prev": stoks[k - 1] if k else "", "next": nxt})  # fmt: skip
            for ch, cs in (("LIDAR_TOP", "cs-lidar"), ("CAM_FRONT", "cs-cam")):
                sd, ep = tok(f"{st}-{ch}"), tok(f"{st}-{ch}-pose")
                t["sample_data"].append({"token": sd, "sample_token": st, "ego_pose_token": ep,
                                         "calibrated_sensor_token": tok(cs), "filename": f"samples/{ch}/{sd}",
                                         "fileformat": "pcd", "width": 0, "height": 0, "timestamp": ts,
                                         "is_key_frame": ch == "LIDAR_TOP", "prev": "", "next": ""})  # fmt: skip
                t["ego_pose"].append({"token": ep, "timestamp": ts, "rotation": quat(0.1 * k),
                                      "translation": [10.0 + 5 * k + (ch == "CAM_FRONT"), -2.0, 0.0]})  # fmt: skip
    agents = [  # instance name, category, scene, frames, parked frames
        ("car-A", "vehicle.car", "scene-0061", [0, 1, 3, 4, 5], [0]),
        ("ped-P", "human.pedestrian.adult", "scene-0061", [1, 2], []),
        ("car-B", "vehicle.car", "scene-0103", [0, 1, 2], []),
    ]
    for inst, cat, scene, frames, parked in agents:
        atoks = [tok(f"{inst}-a{f}") for f in frames]
        t["instance"].append({"token": tok(inst), "category_token": tok(cat), "nbr_annotations": len(frames),
                              "first_annotation_token": atoks[0], "last_annotation_token": atoks[-1]})  # fmt: skip
        for k, f in enumerate(frames):
            attr = (
                "vehicle.parked"
                if f in parked
                else ("vehicle.moving" if cat.startswith("vehicle") else "pedestrian.moving")
            )
            t["sample_annotation"].append({
                "token": atoks[k], "sample_token": tok(f"{scene}-s{f}"), "instance_token": tok(inst),
                "visibility_token": "4", "attribute_tokens": [tok(attr)],
                "translation": [2.0 * f + (0.25 if inst == "ped-P" else 0.0), 1.0 + 0.5 * f, 0.9],
                "size": [1.9, 4.5, 1.6] if cat.startswith("vehicle") else [0.6, 0.7, 1.7],
                "rotation": quat(0.05 * f), "num_lidar_pts": 10, "num_radar_pts": 1,
                "prev": atoks[k - 1] if k else "", "next": atoks[k + 1] if k + 1 < len(atoks) else "",
            })  # fmt: skip
    return t


def _map() -> dict[str, Any]:
    nodes: list[dict[str, Any]] = []
    polygons: list[dict[str, Any]] = []

    def polygon(name: str, pts: list[tuple[float, float]]) -> str:
        ntoks = []
        for k, (x, y) in enumerate(pts):
            ntoks.append(f"node-{name}-{k}")
            nodes.append({"token": ntoks[-1], "x": x, "y": y})
        polygons.append({"token": f"poly-{name}", "exterior_node_tokens": ntoks, "holes": []})
        return f"poly-{name}"

    def line_node(x: float, y: float, k: int) -> str:
        nodes.append({"token": f"node-line-{k}", "x": x, "y": y})
        return f"node-line-{k}"

    def rect(name: str, x0: float, y0: float, x1: float, y1: float) -> str:
        return polygon(name, [(x0, y0), (x1, y0), (x1, y1), (x0, y1)])

    arclines = {
        "L1": [{"start_pose": [0.0, 0.0, 0.0], "end_pose": [50.0, 0.0, 0.0], "shape": "LSR", "radius": 999.999,
                "segment_length": [0.0, 50.0, 0.0]}],
        "C1": [{"start_pose": [50.0, 0.0, 0.0], "end_pose": [60.0, 10.0, math.pi / 2], "shape": "LSL",
                "radius": 10.0, "segment_length": [math.pi * 5, 0.0, 0.0]}],
        "L2": [{"start_pose": [60.0, 10.0, math.pi / 2], "end_pose": [60.0, 50.0, math.pi / 2], "shape": "RSL",
                "radius": 999.999, "segment_length": [0.0, 40.0, 0.0]}],
    }  # fmt: skip
    lane_fields = {"lane_type": "CAR", "from_edge_line_token": "", "to_edge_line_token": "",
                   "left_lane_divider_segments": [], "right_lane_divider_segments": []}  # fmt: skip
    return {
        "version": "1.3",
        "canvas_edge": [200.0, 200.0],
        "line": [{"token": "line-TL1", "node_tokens": [line_node(52.0, -4.0, 0), line_node(52.5, -4.0, 1)]}],
        "drivable_area": [{"token": "da", "polygon_tokens": [rect("da", -10, -10, 70, 60)]}],
        "road_segment": [
            {"token": "rs-int", "polygon_token": rect("rs-int", 48, -3, 63, 12), "is_intersection": True,
             "drivable_area_token": "da"},
            {"token": "rs-road", "polygon_token": rect("rs-road", -5, -3, 48, 3), "is_intersection": False,
             "drivable_area_token": "da"},
        ],
        "road_block": [],
        "lane": [
            {"token": "L1", "polygon_token": rect("L1", 0, -2, 50, 2), **lane_fields},
            {"token": "L2", "polygon_token": rect("L2", 58, 10, 62, 50), **lane_fields},
        ],
        "lane_connector": [{"token": "C1", "polygon_token": rect("C1", 50, -2, 62, 10)}],
        "ped_crossing": [],
        "walkway": [],
        "stop_line": [
            {"token": "SL1", "polygon_token": rect("SL1", 48.5, -2, 50.5, 2), "stop_line_type": "TRAFFIC_LIGHT",
             "ped_crossing_tokens": [], "traffic_light_tokens": ["TL1"], "road_block_token": ""},
            {"token": "SL2", "polygon_token": rect("SL2", 58, 20, 62, 21), "stop_line_type": "STOP_SIGN",
             "ped_crossing_tokens": [], "traffic_light_tokens": [], "road_block_token": ""},
        ],
        "carpark_area": [],
        "road_divider": [],
        "lane_divider": [],
        "traffic_light": [
            {"token": "TL1", "line_token": "line-TL1", "traffic_light_type": "VERTICAL", "from_road_block_token": "",
             "items": [], "pose": {"tx": 52.0, "ty": -4.0, "tz": 2.4, "rx": 0.0, "ry": 0.0, "rz": 0.0}},
        ],
        "arcline_path_3": arclines,
        "connectivity": {
            "L1": {"incoming": [], "outgoing": ["C1"]},
            "C1": {"incoming": ["L1"], "outgoing": ["L2"]},
            "L2": {"incoming": ["C1"], "outgoing": []},
        },
        "node": nodes,
        "polygon": polygons,
    }  # fmt: skip


def make_dataroot(root: Path, version: str = "v1.0-mini") -> HandMade:
    """Write the hand-made dataroot under ``root`` and return its handle."""
    hm = HandMade(root, version)
    hm.vdir.mkdir(parents=True, exist_ok=True)
    for name, rows in _tables().items():
        hm.write(name, rows)
    (root / "maps" / "expansion").mkdir(parents=True, exist_ok=True)
    (root / "maps" / "prediction").mkdir(parents=True, exist_ok=True)
    (root / "maps" / f"{tok('map')}.png").write_bytes(b"")
    hm.write_map(_map())
    split = {
        "scene-0061": [f"{tok('car-A')}_{tok(f'scene-0061-s{f}')}" for f in (1, 3)],
        "scene-0103": [f"{tok('car-B')}_{tok('scene-0103-s1')}"],
        "scene-0001": [f"{tok('nobody')}_{tok('nowhere')}"],  # a train scene this version lacks
    }
    (root / "maps" / "prediction" / "prediction_scenes.json").write_text(json.dumps(split))
    return hm
