"""Write synthetic worlds as nuScenes v1.0 datasets that nuscenes-devkit loads.

Layout written under the output directory::

    v1.0-<version>/            the 13 tables (JSON lists); sensor tables hold one LIDAR_TOP keyframe stream
    maps/<map token>.png       semantic-prior placeholder referenced by map.json
    maps/basemap/<map>.png     basemap placeholder
    maps/expansion/<map>.json  map expansion v1.3 (the other three devkit locations as empty maps, because
                               the devkit's rasterizer and OffRoadRate open all four)
    maps/prediction/prediction_scenes.json   scene name -> ["<instance>_<sample>", ...]
    synth_stats.json           generation statistics, the config and each scene's prediction split

Conventions as in nuScenes: 2 Hz keyframes, microsecond timestamps, sizes ``[width, length, height]``,
quaternions ``[w, x, y, z]``, prev/next chains per scene (samples) and per instance (annotations, skipping
keyframes where the instance is not annotated), the ego vehicle in ``ego_pose`` only (never annotated).

Everything is written into a temporary sibling directory that is renamed into place at the end, so a
half-written dataset is never visible. Scenes are generated and written one at a time (tables are streamed).
"""

from __future__ import annotations

import itertools
import json
import logging
import math
import os
import shutil
import tempfile
import zlib
from collections import Counter
from collections.abc import Callable
from pathlib import Path
from typing import IO, Any

import numpy as np

from goalnet_data.errors import GoalnetError
from goalnet_data.scene import AgentCategory
from goalnet_data.sources.synthetic.cities import build_city
from goalnet_data.sources.synthetic.network import RoadNetwork
from goalnet_data.sources.synthetic.nuscenes_map import build_map_expansion, empty_map_expansion
from goalnet_data.sources.synthetic.world import SyntheticScene, World, WorldConfig, hex_token, iter_scenes

logger = logging.getLogger(__name__)

TABLES = (
    "category", "attribute", "visibility", "instance", "sensor", "calibrated_sensor", "ego_pose", "log", "scene",
    "sample", "sample_data", "sample_annotation", "map",
)
CATEGORIES = (
    ("human.pedestrian.adult", "Adult subcategory."),
    ("human.pedestrian.child", "Child subcategory."),
    ("human.pedestrian.wheelchair", "Wheelchairs."),
    ("human.pedestrian.stroller", "Strollers."),
    ("human.pedestrian.personal_mobility", "Small electric or self-propelled vehicles."),
    ("human.pedestrian.police_officer", "Police officer."),
    ("human.pedestrian.construction_worker", "Construction worker."),
    ("animal", "All animals."),
    ("vehicle.car", "Vehicle designed primarily for personal use."),
    ("vehicle.motorcycle", "Gasoline or electric powered 2-wheeled vehicle."),
    ("vehicle.bicycle", "Human or electric powered 2-wheeled vehicle."),
    ("vehicle.bus.bendy", "Bendy bus subcategory."),
    ("vehicle.bus.rigid", "Rigid bus subcategory."),
    ("vehicle.truck", "Vehicles primarily designed to haul cargo."),
    ("vehicle.construction", "Vehicles primarily designed for construction."),
    ("vehicle.emergency.ambulance", "All types of ambulances."),
    ("vehicle.emergency.police", "All types of police vehicles."),
    ("vehicle.trailer", "Any vehicle trailer."),
    ("movable_object.barrier", "Temporary road barrier."),
    ("movable_object.trafficcone", "All types of traffic cone."),
    ("movable_object.pushable_pullable", "Objects that a pedestrian may push or pull."),
    ("movable_object.debris", "Movable object that is left on the driveable surface."),
    ("static_object.bicycle_rack", "Area or device intended to park or secure the bicycles."),
)
ATTRIBUTES = (
    "vehicle.moving", "vehicle.stopped", "vehicle.parked", "cycle.with_rider", "cycle.without_rider",
    "pedestrian.moving", "pedestrian.standing", "pedestrian.sitting_lying_down",
)
VISIBILITY = (("1", "v0-40"), ("2", "v40-60"), ("3", "v60-80"), ("4", "v80-100"))
MAP_TOKENS = {
    "singapore-onenorth": "53992ee3023e5494b90c316c183be829",
    "singapore-hollandvillage": "37819e65e09e5547b8a3ceaefba56bb2",
    "singapore-queenstown": "93406b464a165eaba6d9de76ca09f5da",
    "boston-seaport": "36092f0b03a857c6a3403e25b4b7aab3",
}
PREDICTION_CATEGORIES = frozenset(
    {AgentCategory.CAR, AgentCategory.TRUCK, AgentCategory.BUS, AgentCategory.CONSTRUCTION, AgentCategory.EMERGENCY}
)
"""Agents listed in prediction_scenes.json (the challenge has cars, buses, trucks, emergency, construction)."""
FUTURE_KEYFRAMES = 12


class OutputExistsError(GoalnetError):
    """The output directory exists and is not empty (pass ``overwrite=True`` to replace it)."""


def _png_1x1() -> bytes:
    def chunk(kind: bytes, data: bytes) -> bytes:
        body = kind + data
        return len(data).to_bytes(4, "big") + body + zlib.crc32(body).to_bytes(4, "big")

    ihdr = (1).to_bytes(4, "big") + (1).to_bytes(4, "big") + bytes([8, 0, 0, 0, 0])
    idat = chunk(b"IDAT", zlib.compress(b"\x00\x00"))
    return b"\x89PNG\r\n\x1a\n" + chunk(b"IHDR", ihdr) + idat + chunk(b"IEND", b"")


class _Table:
    """A JSON list written record by record."""

    def __init__(self, path: Path) -> None:
        self.fh: IO[str] = path.open("w", encoding="utf-8")
        self.n = 0
        self.fh.write("[")

    def add(self, rec: dict[str, Any]) -> None:
        self.fh.write(("\n" if self.n == 0 else ",\n") + json.dumps(rec, separators=(",", ":")))
        self.n += 1

    def close(self) -> None:
        self.fh.write("\n]\n" if self.n else "]\n")
        self.fh.close()


def _quat(yaw: float) -> list[float]:
    return [math.cos(yaw / 2), 0.0, 0.0, math.sin(yaw / 2)]


class _Writer:
    def __init__(self, root: Path, version: str, config: WorldConfig, net: RoadNetwork) -> None:
        self.root, self.config, self.net = root, config, net
        self.vdir = root / f"v1.0-{version}"
        self.vdir.mkdir(parents=True)
        self.t = {name: _Table(self.vdir / f"{name}.json") for name in ("instance", "ego_pose", "scene", "sample",
                                                                          "sample_data", "sample_annotation")}
        self.cat_token = {name: hex_token("category", name) for name, _ in CATEGORIES}
        self.attr_token = {name: hex_token("attribute", name) for name in ATTRIBUTES}
        self.seed = config.seed
        self.sensor_token = hex_token("sensor", "LIDAR_TOP")
        self.logs: dict[int, dict[str, Any]] = {}
        self.calib: dict[int, str] = {}
        self.prediction: dict[str, list[str]] = {}
        self.splits: dict[str, str] = {}
        self.stats: Counter[str] = Counter()
        self.categories: Counter[str] = Counter()

    def _log(self, scene: SyntheticScene) -> str:
        li = scene.log_index
        if li not in self.logs:
            ts = int(scene.scene.tracks.timestamps_us[0])
            day = 1 + (li % 28)
            tok = hex_token(self.seed, "log", li)
            vehicle = "n008" if self.net.map_name == "boston-seaport" else "n015"
            tz = "-0400" if self.net.map_name == "boston-seaport" else "+0800"
            hh, mm, ss = (ts // 3_600_000_000) % 24, (ts // 60_000_000) % 60, (ts // 1_000_000) % 60
            self.logs[li] = {
                "token": tok,
                "logfile": f"{vehicle}-2018-08-{day:02d}-{hh:02d}-{mm:02d}-{ss:02d}{tz}",
                "vehicle": vehicle,
                "date_captured": f"2018-08-{day:02d}",
                "location": self.net.map_name,
            }
            self.calib[li] = hex_token(self.seed, "calibrated_sensor", li)
        return str(self.logs[li]["token"])

    def add_scene(self, sc: SyntheticScene) -> None:
        tr, info = sc.scene.tracks, sc.info
        n_a, n_t = tr.num_agents, tr.num_frames
        log_token = self._log(sc)
        sample_tokens = [hex_token(self.seed, "sample", sc.index, k) for k in range(n_t)]
        for k in range(n_t):
            self.t["sample"].add(
                {
                    "token": sample_tokens[k],
                    "timestamp": int(tr.timestamps_us[k]),
                    "prev": sample_tokens[k - 1] if k else "",
                    "next": sample_tokens[k + 1] if k + 1 < n_t else "",
                    "scene_token": sc.scene.scene_id,
                }
            )
        self.t["scene"].add(
            {
                "token": sc.scene.scene_id,
                "log_token": log_token,
                "nbr_samples": n_t,
                "first_sample_token": sample_tokens[0],
                "last_sample_token": sample_tokens[-1],
                "name": sc.name,
                "description": sc.description,
            }
        )
        # ego: one LIDAR_TOP keyframe sample_data and ego_pose per sample
        ego = int(np.flatnonzero(tr.is_ego)[0])
        sd_tokens = [hex_token(self.seed, "sample_data", sc.index, k) for k in range(n_t)]
        for k in range(n_t):
            ep = hex_token(self.seed, "ego_pose", sc.index, k)
            ts = int(tr.timestamps_us[k])
            self.t["ego_pose"].add(
                {
                    "token": ep,
                    "timestamp": ts,
                    "rotation": _quat(float(tr.yaw[ego, k])),
                    "translation": [float(tr.x[ego, k]), float(tr.y[ego, k]), 0.0],
                }
            )
            self.t["sample_data"].add(
                {
                    "token": sd_tokens[k],
                    "sample_token": sample_tokens[k],
                    "ego_pose_token": ep,
                    "calibrated_sensor_token": self.calib[sc.log_index],
                    "timestamp": ts,
                    "fileformat": "pcd",
                    "is_key_frame": True,
                    "height": 0,
                    "width": 0,
                    "filename": f"samples/LIDAR_TOP/{sc.name}__LIDAR_TOP__{ts}.pcd.bin",
                    "prev": sd_tokens[k - 1] if k else "",
                    "next": sd_tokens[k + 1] if k + 1 < n_t else "",
                }
            )
        # annotations: tokens first (for prev/next), then records in sample order
        agents = [a for a in range(n_a) if not tr.is_ego[a] and tr.valid[a].any()]
        ann = {
            a: [hex_token(self.seed, "ann", sc.index, a, k) if tr.valid[a, k] else "" for k in range(n_t)]
            for a in agents
        }
        links: dict[int, tuple[list[str], list[str]]] = {}
        for a in agents:
            frames = np.flatnonzero(tr.valid[a])
            prev = [""] * n_t
            nxt = [""] * n_t
            for p, q in itertools.pairwise(frames):
                nxt[p] = ann[a][q]
                prev[q] = ann[a][p]
            links[a] = (prev, nxt)
        preds: list[str] = []
        for k in range(n_t):
            for a in agents:
                if not tr.valid[a, k]:
                    continue
                yaw = float(tr.yaw[a, k])
                self.t["sample_annotation"].add(
                    {
                        "token": ann[a][k],
                        "sample_token": sample_tokens[k],
                        "instance_token": str(tr.ids[a]),
                        "visibility_token": str(int(info.visibility[a, k])),
                        "attribute_tokens": [self.attr_token[str(info.attribute[a, k])]],
                        "translation": [float(tr.x[a, k]), float(tr.y[a, k]), float(info.z_m[a])],
                        "size": [float(tr.width[a, k]), float(tr.length[a, k]), float(info.height_m[a])],
                        "rotation": _quat(yaw),
                        "prev": links[a][0][k],
                        "next": links[a][1][k],
                        "num_lidar_pts": int(info.num_lidar_pts[a, k]),
                        "num_radar_pts": int(info.num_lidar_pts[a, k] // 20),
                    }
                )
                self.stats["annotations"] += 1
        for a in agents:
            frames = np.flatnonzero(tr.valid[a])
            name = str(info.category_name[a])
            self.t["instance"].add(
                {
                    "token": str(tr.ids[a]),
                    "category_token": self.cat_token[name],
                    "nbr_annotations": len(frames),
                    "first_annotation_token": ann[a][int(frames[0])],
                    "last_annotation_token": ann[a][int(frames[-1])],
                }
            )
            self.categories[name] += 1
        for k in range(n_t):
            for a in agents:
                cat = AgentCategory(int(tr.category[a]))
                if cat not in PREDICTION_CATEGORIES or tr.parked[a].any():
                    continue
                if k == 0 or k + FUTURE_KEYFRAMES >= n_t or not tr.valid[a, k - 1]:
                    continue
                if tr.valid[a, k : k + FUTURE_KEYFRAMES + 1].all():
                    preds.append(f"{tr.ids[a]}_{sample_tokens[k]}")
        self.prediction[sc.name] = preds
        self.splits[sc.name] = sc.split
        self._scene_stats(sc, agents)

    def _scene_stats(self, sc: SyntheticScene, agents: list[int]) -> None:
        tr, info = sc.scene.tracks, sc.info
        s = self.stats
        s["scenes"] += 1
        s["samples"] += tr.num_frames
        s[f"scenes_{sc.split}"] += 1
        for a in agents:
            cat = AgentCategory(int(tr.category[a]))
            if cat.is_vehicle:
                s["vehicles"] += 1
                if tr.parked[a].any():
                    s["parked_vehicles"] += 1
                else:
                    s["moving_vehicle_tracks"] += 1
                    if not info.map_compliant[a]:
                        s["non_map_compliant_tracks"] += 1
                        s[f"maneuver_{info.maneuver[a]}"] += 1
            elif cat == AgentCategory.PEDESTRIAN:
                s["pedestrians"] += 1
            elif cat == AgentCategory.BICYCLE:
                s["cyclists"] += 1

    def finish(self) -> dict[str, Any]:
        for t in self.t.values():
            t.close()
        _dump(self.vdir / "log.json", [self.logs[k] for k in sorted(self.logs)])
        _dump(self.vdir / "category.json",
              [{"token": self.cat_token[n], "name": n, "description": d} for n, d in CATEGORIES])
        _dump(self.vdir / "attribute.json",
              [{"token": self.attr_token[n], "name": n, "description": n} for n in ATTRIBUTES])
        _dump(self.vdir / "visibility.json", [
            {"token": t, "level": lvl,
             "description": f"visibility of whole object is between {lvl[1:].replace('-', ' and ')}%"}
            for t, lvl in VISIBILITY
        ])
        _dump(self.vdir / "sensor.json", [{"token": self.sensor_token, "channel": "LIDAR_TOP", "modality": "lidar"}])
        _dump(self.vdir / "calibrated_sensor.json", [
            {"token": self.calib[k], "sensor_token": self.sensor_token, "translation": [0.943713, 0.0, 1.84023],
             "rotation": [0.7077955119163518, -0.006492242056004365, 0.010646214713995808, -0.7063073142877817],
             "camera_intrinsic": []}
            for k in sorted(self.calib)
        ])
        map_token = MAP_TOKENS[self.net.map_name]
        _dump(self.vdir / "map.json", [{
            "token": map_token, "log_tokens": [self.logs[k]["token"] for k in sorted(self.logs)],
            "category": "semantic_prior", "filename": f"maps/{map_token}.png",
        }])
        maps = self.root / "maps"
        for sub in ("basemap", "expansion", "prediction"):
            (maps / sub).mkdir(parents=True, exist_ok=True)
        png = _png_1x1()
        (maps / f"{map_token}.png").write_bytes(png)
        (maps / "basemap" / f"{self.net.map_name}.png").write_bytes(png)
        _dump(maps / "expansion" / f"{self.net.map_name}.json", build_map_expansion(self.net))
        for other in sorted(MAP_TOKENS):
            if other != self.net.map_name:  # empty maps: the devkit's load_all_maps opens all four locations
                _dump(maps / "expansion" / f"{other}.json", empty_map_expansion(other))
        _dump(maps / "prediction" / "prediction_scenes.json", self.prediction)
        return self._summary()

    def _summary(self) -> dict[str, Any]:
        s = self.stats
        kinds = Counter(j.kind.value for j in self.net.junctions)
        moving = s["moving_vehicle_tracks"]
        return {
            "scenes": s["scenes"],
            "scenes_per_split": {k: s[f"scenes_{k}"] for k in ("train", "train_val", "val")},
            "samples": s["samples"],
            "annotations": s["annotations"],
            "vehicles": s["vehicles"],
            "parked_vehicles": s["parked_vehicles"],
            "pedestrians": s["pedestrians"],
            "cyclists": s["cyclists"],
            "lanes": sum(1 for lane in self.net.lanes if not lane.is_connector),
            "lane_connectors": sum(1 for lane in self.net.lanes if lane.is_connector),
            "intersection_kinds": dict(sorted(kinds.items())),
            "non_map_compliant_tracks": s["non_map_compliant_tracks"],
            "non_map_compliant_share": round(s["non_map_compliant_tracks"] / moving, 4) if moving else 0.0,
            "non_map_compliant_maneuvers": {k[9:]: v for k, v in sorted(s.items()) if k.startswith("maneuver_")},
            "prediction_entries": sum(len(v) for v in self.prediction.values()),
            "categories": dict(sorted(self.categories.items())),
            "map_name": self.net.map_name,
            "scene_splits": dict(self.splits),
        }


def _dump(path: Path, obj: Any) -> None:
    with path.open("w", encoding="utf-8") as fh:
        json.dump(obj, fh, separators=(",", ":"))
        fh.write("\n")


def write_nuscenes(
    config: WorldConfig,
    out_dir: str | os.PathLike[str],
    version: str = "trainval",
    overwrite: bool = False,
    progress: Callable[[int, int], None] | None = None,
    world: World | None = None,
) -> dict[str, Any]:
    """Generate the world of ``config`` and write it as a nuScenes dataset at ``out_dir``.

    Args:
        config: the world to generate.
        out_dir: dataset root (created; must be absent or empty unless ``overwrite``).
        version: the tables go to ``v1.0-<version>``.
        overwrite: replace an existing non-empty ``out_dir``.
        progress: called with ``(done, total)`` after each scene.
        world: an already generated world of ``config`` to write instead of generating scene by scene.

    Returns:
        The statistics (also written to ``synth_stats.json`` with the config).

    Raises:
        OutputExistsError: ``out_dir`` is a non-empty directory (or a file) and ``overwrite`` is False.
        ValueError: ``version`` is empty or contains a path separator.
    """
    if not version or "/" in version or os.sep in version:
        raise ValueError(f"write_nuscenes: invalid version name {version!r}")
    out = Path(out_dir)
    if out.exists() and not overwrite and (not out.is_dir() or any(out.iterdir())):
        raise OutputExistsError(f"output directory {out} exists and is not empty (use --overwrite to replace it)")
    out.parent.mkdir(parents=True, exist_ok=True)
    tmp = Path(tempfile.mkdtemp(prefix=f".{out.name}.partial-", dir=out.parent))
    umask = os.umask(0)
    os.umask(umask)
    tmp.chmod(0o777 & ~umask)
    try:
        if world is not None and world.config != config:
            raise ValueError("write_nuscenes: the world was generated from another config")
        net = world.network if world is not None else build_city(config.style, config.seed)
        scenes = world.scenes if world is not None else iter_scenes(config, net, progress)
        writer = _Writer(tmp, version, config, net)
        for sc in scenes:
            writer.add_scene(sc)
        stats = writer.finish()
        _dump(tmp / "synth_stats.json", {"config": config.to_dict(), "version": f"v1.0-{version}", "stats": stats})
        if out.exists():
            old = out.parent / f".{out.name}.old-{os.getpid()}"
            out.rename(old)
            tmp.rename(out)
            if old.is_dir():
                shutil.rmtree(old)
            else:
                old.unlink()
        else:
            tmp.rename(out)
    except BaseException:
        shutil.rmtree(tmp, ignore_errors=True)
        raise
    logger.info("wrote %d scenes to %s", stats["scenes"], out)
    return stats
