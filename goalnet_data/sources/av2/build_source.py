"""``goalnet-data build --source av2``: Argoverse 2 motion-forecasting scenarios as a scene source.

Layout: ``<dataroot>/<split>/<scenario_id>/scenario_<scenario_id>.parquet`` and
``log_map_archive_<scenario_id>.json``. ``--dataroot`` may also be one split folder (its scenario folders are
directly inside; the split is the folder's name); ``--split`` picks one split folder. One scenario is one scene:
``scene_id`` = the scenario id, ``actor_id`` = the AV2 ``track_id`` (the ego is ``AV``), ``timestamp_us`` =
AV2 nanoseconds / 1000, sample ids ``<scenario_id>@<timestamp_us>``.

Timing: the 10 Hz steps are taken every ``step_stride`` (5: 2 Hz, the pipeline's sample cadence), on the phase
of ``anchor``: ``"current"`` puts a frame on the scenario's last observed step (AV2: 49, so the focal track's
row there has its 6 s future at steps 54..109), ``"first"`` starts at step 0 (the frames an MCAP copy of the
scenario gives). The pipeline samples the 2 s history and 6 s future from those frames.

Rows (``targets``): ``all`` = the App. B.1 selection (vehicles, not the ego, not parked) at every frame;
``scored`` = the focal and scored tracks (AV2 ``SCORED_TRACK`` / ``FOCAL_TRACK``) at every frame they are
valid; ``focal`` = the focal track only. Which tracks are focal and scored is in each scene's ingest report.
"""

from __future__ import annotations

import dataclasses
import logging
from pathlib import Path
from typing import Any

import numpy as np

from goalnet_data.errors import SourceFormatError
from goalnet_data.geometry.transforms import wrap_angle
from goalnet_data.map.lane_graph import LaneGraph
from goalnet_data.pipeline.source import SourceScene, default_targets
from goalnet_data.scene.categories import AgentCategory
from goalnet_data.scene.scene import Scene
from goalnet_data.scene.tracks import AgentTracks
from goalnet_data.sources.av2.categories import BOX_SIZE_M, EGO_TRACK_ID, OBJECT_TYPES, PARKED_TYPES
from goalnet_data.sources.av2.map_archive import load_map_archive, parse_crossings, parse_drivable_areas, parse_lanes
from goalnet_data.sources.av2.scenario import ScenarioLimits, read_scenario
from goalnet_data.sources.registry import input_fingerprint

log = logging.getLogger(__name__)

SOURCE_VERSION = "1.1.0"  # 1.1.0: crosswalk and drivable-area polygons in the Scene
TARGETS = ("all", "scored", "focal")
ANCHORS = ("current", "first")


@dataclasses.dataclass(frozen=True)
class Av2Config:
    """How scenarios are read (part of the build fingerprint).

    Attributes:
        targets: which rows to build (see the module docstring).
        anchor: phase of the 2 Hz frames: "current" or "first".
        step_stride: 10 Hz steps per frame.
        include_parked: with ``targets="all"``, parked vehicles too.
        limits: size bounds of a scenario file.
    """

    targets: str = "all"
    anchor: str = "current"
    step_stride: int = 5
    include_parked: bool = False
    limits: ScenarioLimits = dataclasses.field(default_factory=ScenarioLimits)

    def __post_init__(self) -> None:
        """Check values."""
        if self.targets not in TARGETS:
            raise ValueError(f"targets must be one of {', '.join(TARGETS)}, got {self.targets!r}")
        if self.anchor not in ANCHORS:
            raise ValueError(f"anchor must be one of {', '.join(ANCHORS)}, got {self.anchor!r}")
        if self.step_stride < 1:
            raise ValueError(f"step_stride must be >= 1, got {self.step_stride}")

    def to_dict(self) -> dict[str, Any]:
        """JSON-ready."""
        return dataclasses.asdict(self)


@dataclasses.dataclass(frozen=True)
class ScenarioEntry:
    """One scenario folder: id, split, its two files."""

    scenario_id: str
    split: str
    parquet: Path
    map_json: Path


def _entry(folder: Path, split: str) -> ScenarioEntry:
    sid = folder.name
    return ScenarioEntry(sid, split, folder / f"scenario_{sid}.parquet", folder / f"log_map_archive_{sid}.json")


def _is_scenario_folder(p: Path) -> bool:
    """A folder holding either file of a scenario (the other one missing is reported when it loads)."""
    return p.is_dir() and (any(p.glob("scenario_*.parquet")) or any(p.glob("log_map_archive_*.json")))


def discover(dataroot: Path, split: str | None) -> list[ScenarioEntry]:
    """Scenario folders under the dataroot (see the module docstring), sorted by split, then id.

    Raises:
        ValueError: no such dataroot or split folder, or no scenario folder at all.
    """
    if not dataroot.is_dir():
        raise ValueError(f"{dataroot}: no such directory (--dataroot)")
    if split is not None:
        if not split or "/" in split or split in (".", ".."):
            raise ValueError(f"--split {split!r}: expected the name of one folder in {dataroot}")
        roots = [dataroot / split]
        if not roots[0].is_dir():
            present = sorted(q.name for q in dataroot.iterdir() if q.is_dir())
            raise ValueError(f"{roots[0]}: no such split folder; folders here: {', '.join(present) or 'none'}")
    elif any(_is_scenario_folder(q) for q in dataroot.iterdir()):
        roots = [dataroot]
    else:
        roots = sorted(q for q in dataroot.iterdir() if q.is_dir())
    out = [_entry(q, root.name) for root in roots for q in sorted(root.iterdir()) if _is_scenario_folder(q)]
    if not out:
        raise ValueError(
            f"{dataroot}: no AV2 scenario folders (<split>/<scenario_id>/scenario_<scenario_id>.parquet)"
        )
    return out


class Av2Source:
    """AV2 scenarios as a scene source (see the module docstring)."""

    name = "av2"

    def __init__(self, dataroot: str | Path, split: str | None = None, config: Av2Config | None = None) -> None:
        """Find the scenario folders (files are read in :meth:`load`)."""
        self.dataroot = Path(dataroot)
        self.split = split
        self.config = config or Av2Config()
        found = discover(self.dataroot, split)
        self.entries = {e.scenario_id: e for e in found}
        if len(self.entries) != len(found):
            raise ValueError(f"{self.dataroot}: one scenario id in two split folders")

    def scene_keys(self) -> list[str]:
        """Scenario ids, by split then id."""
        return list(self.entries)

    def input_files(self) -> list[tuple[str, Path]]:
        """Both files of every scenario that has them (a missing file is reported when that scenario loads)."""
        out = []
        for e in self.entries.values():
            for f in (e.parquet, e.map_json):
                if f.is_file():
                    out.append((str(f.relative_to(self.dataroot)), f))
        return out

    def describe(self) -> dict[str, Any]:
        """Kind, adapter version, config, splits, scenario count and the input fingerprint."""
        return {
            "kind": self.name,
            "version": SOURCE_VERSION,
            "dataroot": str(self.dataroot),
            "split": self.split or "all",
            "splits": sorted({e.split for e in self.entries.values()}),
            "scenarios": len(self.entries),
            "config": self.config.to_dict(),
            "box_sizes_m": {c.name: list(v) for c, v in BOX_SIZE_M.items()},
            "inputs_sha256": input_fingerprint(self.input_files()),
        }

    def load(self, key: str) -> SourceScene:
        """Read one scenario and its map.

        Raises:
            SourceFormatError: a missing or bad file (names file, record, field).
            KeyError: unknown key.
        """
        e = self.entries[key]
        cfg = self.config
        if not e.parquet.is_file():
            raise SourceFormatError(str(e.parquet), "file", "-", "scenario parquet missing")
        sc = read_scenario(e.parquet, cfg.limits)
        if sc.scenario_id != e.scenario_id:
            raise SourceFormatError(
                str(e.parquet), "row 0", "scenario_id", f"{sc.scenario_id!r} is not the folder's id {e.scenario_id!r}"
            )
        data, _ = load_map_archive(e.map_json)
        specs, computed = parse_lanes(str(e.map_json), data)
        crossings = parse_crossings(str(e.map_json), data)
        drivable = parse_drivable_areas(str(e.map_json), data)
        try:
            lanes = LaneGraph.from_specs(specs)
        except ValueError as exc:
            raise SourceFormatError(str(e.map_json), "lane_segments", "-", str(exc)) from None

        n_t = len(sc.timestamps_ns)
        stride = cfg.step_stride
        phase = (sc.current_step % stride) if cfg.anchor == "current" and sc.current_step >= 0 else 0
        steps = np.arange(phase, n_t, stride)
        cats = np.array([OBJECT_TYPES.get(t, AgentCategory.OTHER).value for t in sc.object_types], dtype=np.int8)
        parked_track = np.array([t in PARKED_TYPES for t in sc.object_types], dtype=bool)
        size = np.array([BOX_SIZE_M.get(AgentCategory(int(c)), BOX_SIZE_M[AgentCategory.OTHER]) for c in cats])
        size = size.reshape(-1, 2)
        valid = sc.valid[:, steps]
        n_a = len(sc.track_ids)
        tracks = AgentTracks(
            ids=np.array(sc.track_ids, dtype=np.str_),
            category=cats,
            timestamps_us=np.round(sc.timestamps_ns[steps] / 1000).astype(np.int64),
            x=sc.x[:, steps],
            y=sc.y[:, steps],
            yaw=wrap_angle(sc.heading[:, steps]),
            length=np.repeat(size[:, :1], len(steps), axis=1),
            width=np.repeat(size[:, 1:], len(steps), axis=1),
            valid=valid,
            parked=np.repeat(parked_track[:, None], len(steps), axis=1) & valid,
            is_ego=np.array([t == EGO_TRACK_ID for t in sc.track_ids], dtype=bool).reshape(n_a),
        )
        crosswalks = tuple(c.polygon for c in crossings)
        scene = Scene(e.scenario_id, sc.city or "av2", tracks, lanes, tuple(crossings), (), crosswalks, tuple(drivable))
        scored = sc.track_category >= 2
        focal = np.array([t == sc.focal_track_id for t in sc.track_ids], dtype=bool)
        if cfg.targets == "all":
            targets = default_targets(scene, cfg.include_parked)
        else:
            chosen = scored | focal if cfg.targets == "scored" else focal
            targets = (valid & chosen[:, None]).T.copy()
        sample_ids = tuple(f"{e.scenario_id}@{int(t)}" for t in tracks.timestamps_us)
        report = {
            "scenario": e.scenario_id,
            "split": e.split,
            "city": sc.city,
            "steps_10hz": n_t,
            "observations_10hz": int(sc.valid.sum()),
            "frames": len(steps),
            "first_frame_step": int(phase),
            "current_step": sc.current_step,
            "focal_track_id": sc.focal_track_id,
            "scored_track_ids": [t for t, s in zip(sc.track_ids, scored, strict=True) if s],
            "tracks": n_a,
            "lanes": len(lanes),
            "centerlines_computed": computed,
            "dangling_successors": lanes.repairs.unknown_successors,
            "pedestrian_crossings": len(crossings),
            "drivable_areas": len(drivable),
            "target_rows": int(targets.sum()),
        }
        return SourceScene(scene, sample_ids, targets, e.split, report)
