"""``goalnet-data build --source womd``: Waymo Open Motion Scenario TFRecords as a scene source.

``--input`` takes TFRecord files and directories (every file under them whose name contains ``.tfrecord``).
Each record is one scene: key ``<file name>#<record index>``, ``scene_id`` = the scenario id, ``actor_id`` =
the track id as text, ``timestamp_us`` = ``timestamps_seconds`` x 1e6 (relative to the scenario), sample ids
``<scenario_id>@<timestamp_us>``. The framing of every file is walked when the source is made (headers only);
each record's data CRC is checked when it is loaded. A file whose framing breaks keeps the records before the
break, and the broken record is one skipped scene with the reason.

Timing: the 10 Hz steps are taken every ``step_stride`` (5: 2 Hz) on the phase of ``current_time_index``
(WOMD: 10, so frames are steps 0, 5, 10, ..., 90). Rows (``targets``): ``all`` = the App. B.1 selection at
every frame; ``predict`` = the ``tracks_to_predict`` at every frame they are valid; ``interest`` = the
``objects_of_interest``. The ingest report of each scene lists both.
"""

from __future__ import annotations

import dataclasses
import logging
from collections.abc import Sequence
from pathlib import Path
from typing import Any

import numpy as np

from goalnet_data.errors import SourceFormatError
from goalnet_data.geometry.transforms import wrap_angle
from goalnet_data.pipeline.source import SourceScene, default_targets
from goalnet_data.scene.scene import Scene
from goalnet_data.scene.tracks import AgentTracks
from goalnet_data.sources.inputs import expand_inputs as expand_files
from goalnet_data.sources.registry import input_fingerprint
from goalnet_data.sources.womd.crc32c import implementation
from goalnet_data.sources.womd.scenario import ScenarioLimits, parse_scenario
from goalnet_data.sources.womd.tfrecord import DEFAULT_MAX_RECORD_BYTES, RecordRef, index_file, read_record

log = logging.getLogger(__name__)

SOURCE_VERSION = "1.1.0"  # 1.1.0: crosswalk and drivable-area polygons in the Scene
TARGETS = ("all", "predict", "interest")


@dataclasses.dataclass(frozen=True)
class WomdConfig:
    """How records are read (part of the build fingerprint).

    Attributes:
        targets: which rows to build (see the module docstring).
        split: split name written into the rows.
        step_stride: 10 Hz steps per frame.
        max_record_bytes: largest record accepted.
        limits: bounds on a scenario's contents.
    """

    targets: str = "all"
    split: str = "train"
    step_stride: int = 5
    max_record_bytes: int = DEFAULT_MAX_RECORD_BYTES
    limits: ScenarioLimits = dataclasses.field(default_factory=ScenarioLimits)

    def __post_init__(self) -> None:
        """Check values."""
        if self.targets not in TARGETS:
            raise ValueError(f"targets must be one of {', '.join(TARGETS)}, got {self.targets!r}")
        if self.step_stride < 1 or self.max_record_bytes < 1:
            raise ValueError("step_stride and max_record_bytes must be >= 1")

    def to_dict(self) -> dict[str, Any]:
        """JSON-ready."""
        return dataclasses.asdict(self)


def expand_inputs(inputs: Sequence[str | Path]) -> list[Path]:
    """Files given, and files under directories given whose name contains ``.tfrecord`` (sorted), no repeats.

    Raises:
        ValueError: an input does not exist, or a directory holds no such file.
    """
    return expand_files(inputs, lambda q: ".tfrecord" in q.name, "*.tfrecord* files")


@dataclasses.dataclass(frozen=True)
class _Key:
    path: str
    ref: RecordRef | None
    problem: tuple[str, str, str, str] | None


class WomdSource:
    """WOMD TFRecords as a scene source (see the module docstring)."""

    name = "womd"

    def __init__(self, inputs: Sequence[str | Path], config: WomdConfig | None = None) -> None:
        """Index the framing of every input.

        Raises:
            ValueError: no inputs, missing inputs, or two inputs with one file name.
        """
        self.config = config or WomdConfig()
        files = expand_inputs(inputs)
        if not files:
            raise ValueError("--source womd needs --input FILE_OR_DIR ...")
        names: dict[str, Path] = {}
        self.files = files
        self._keys: dict[str, _Key] = {}
        log.info("indexing %d TFRecord file(s), CRC-32C: %s", len(files), implementation())
        for f in files:
            if f.name in names:
                raise ValueError(f"two inputs named {f.name!r}: {names[f.name]} and {f} (keys must be unique)")
            names[f.name] = f
            idx = index_file(f, self.config.max_record_bytes)
            for ref in idx.records:
                self._keys[f"{f.name}#{ref.index}"] = _Key(str(f), ref, None)
            if idx.problem is not None:
                e = idx.problem
                self._keys[f"{f.name}#{len(idx.records)}"] = _Key(str(f), None, (e.path, e.record, e.field, e.problem))

    def scene_keys(self) -> list[str]:
        """``<file name>#<record index>``, in input order."""
        return list(self._keys)

    def input_files(self) -> list[tuple[str, Path]]:
        """Every input file."""
        return [(f.name, f) for f in self.files]

    def describe(self) -> dict[str, Any]:
        """Kind, adapter version, config, files, records and the input fingerprint.

        The CRC implementation is left out: it does not change what is built, so it is not in the fingerprint.
        """
        return {
            "kind": self.name,
            "version": SOURCE_VERSION,
            "config": self.config.to_dict(),
            "files": [f.name for f in self.files],
            "records": sum(k.ref is not None for k in self._keys.values()),
            "framing_problems": sum(k.problem is not None for k in self._keys.values()),
            "inputs_sha256": input_fingerprint(self.input_files()),
        }

    def load(self, key: str) -> SourceScene:
        """Read, check and convert one record.

        Raises:
            SourceFormatError: bad framing, CRC, message or field (names file, record, field).
            KeyError: unknown key.
        """
        k = self._keys[key]
        if k.ref is None:
            assert k.problem is not None
            raise SourceFormatError(*k.problem)
        cfg = self.config
        data = read_record(k.path, k.ref)
        ws = parse_scenario(k.path, k.ref.index, data, cfg.limits)
        full = ws.tracks
        n_t = full.num_frames
        steps = np.arange(ws.current_step % cfg.step_stride, n_t, cfg.step_stride)
        tracks = AgentTracks(
            ids=full.ids,
            category=full.category,
            timestamps_us=full.timestamps_us[steps],
            x=full.x[:, steps],
            y=full.y[:, steps],
            yaw=wrap_angle(full.yaw[:, steps]),
            length=full.length[:, steps],
            width=full.width[:, steps],
            valid=full.valid[:, steps],
            parked=full.parked[:, steps],
            is_ego=full.is_ego,
        )
        scene = Scene(
            ws.scenario_id, f"womd-{ws.scenario_id}", tracks, ws.lanes, ws.stop_lines, ws.lights, ws.crosswalks
        )
        if cfg.targets == "all":
            targets = default_targets(scene)
        else:
            chosen = ws.to_predict if cfg.targets == "predict" else ws.of_interest
            targets = (tracks.valid & chosen[:, None]).T.copy()
        sample_ids = tuple(f"{ws.scenario_id}@{int(t)}" for t in tracks.timestamps_us)
        report = {
            "file": k.path,
            "record": k.ref.index,
            **ws.report,
            "frames": len(steps),
            "observations_10hz": int(full.valid.sum()),
            "target_rows": int(targets.sum()),
        }
        return SourceScene(scene, sample_ids, targets, cfg.split, report)
