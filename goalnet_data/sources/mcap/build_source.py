"""``goalnet-data build --source mcap``: MCAP logs as a :class:`~goalnet_data.pipeline.source.SceneSource`.

One log is one scene (``scene_id`` = the file stem), unless it is longer than ``McapConfig.max_scene_s``:
then it is cut into windows of that length (keys ``<stem>#<k>``), each read with a context margin before
and after so that the samples of its core have full history and future, and only frames inside the core
get samples (an indexed log reads only the chunks of each window; a log without an index is read linearly
once per window). Sample ids are ``<stem>@<timestamp_us>``. The rules that turn snapshots into frames and tracks
(:mod:`.tracks`) and their parameters are part of :meth:`McapSource.describe`, hence of the build
fingerprint, as are the sha256 of every input file and the contract version.

The source holds paths, hashes and probes (channel lists) only: it is cheap to send to worker processes, and
each :meth:`McapSource.load` opens and streams its file itself. A log without a tracked-object channel or a
lane map source fails with a one-line message saying what the log has instead; when no input at all is
usable, :meth:`McapSource.from_inputs` raises that message instead of building an empty dataset.
"""

from __future__ import annotations

import dataclasses
import logging
import math
from collections.abc import Sequence
from pathlib import Path
from typing import Any

from goalnet_data.errors import InputLimitError, SourceFormatError
from goalnet_data.limits import DEFAULT_LIMITS, check_at_most
from goalnet_data.pipeline.source import SourceScene, default_targets
from goalnet_data.scene.scene import Scene
from goalnet_data.scene.screen import screen_tracks
from goalnet_data.shards.io import sha256_file
from goalnet_data.sources.inputs import expand_inputs as expand_files
from goalnet_data.sources.mcap import contract as C
from goalnet_data.sources.mcap.lanemap import locate_nuscenes_map, resolve_map
from goalnet_data.sources.mcap.probe import LogProbe, Role, channel_role, probe_log
from goalnet_data.sources.mcap.reader import TimeWindow, objects_time_range, read_log
from goalnet_data.sources.mcap.tracks import TrackConfig, build_tracks
from goalnet_data.sources.registry import input_fingerprint

logger = logging.getLogger(__name__)

SOURCE_VERSION = "1.0.0"
"""Version of this adapter's rules (bumped when the same log would give other scenes)."""


@dataclasses.dataclass(frozen=True)
class McapConfig:
    """How logs are read.

    Attributes:
        objects_topic: the tracked-object topic.
        map_root: nuScenes maps folder (or dataroot) for nuscenes2mcap logs; None: not available.
        split: split name written into the rows.
        include_parked: build rows for parked vehicles too.
        tracks: :class:`~goalnet_data.sources.mcap.tracks.TrackConfig`.
        max_scene_s: logs longer than this are cut into windows of this length (a scene's rows are built and
            held in memory together: 30 s keeps a dense log's scene near a nuScenes scene's size).
        context_before_s: snapshots read before a window's core (history and velocity of its first samples).
        context_after_s: snapshots read after it (future of its last samples).
    """

    objects_topic: str = C.DEFAULT_OBJECTS_TOPIC
    map_root: str | None = None
    split: str = "train"
    include_parked: bool = False
    tracks: TrackConfig = dataclasses.field(default_factory=TrackConfig)
    max_scene_s: float = 30.0
    context_before_s: float = 4.0
    context_after_s: float = 8.0

    def __post_init__(self) -> None:
        """Check ranges."""
        if not self.objects_topic:
            raise ValueError("McapConfig.objects_topic must not be empty")
        if not self.max_scene_s > 0 or self.context_before_s < 0 or self.context_after_s < 0:
            raise ValueError("McapConfig needs max_scene_s > 0 and context margins >= 0")

    def to_dict(self) -> dict[str, Any]:
        """JSON-ready (``map_root`` as given)."""
        d = dataclasses.asdict(self)
        d["tracks"] = self.tracks.to_dict()
        return d


@dataclasses.dataclass(frozen=True)
class LogEntry:
    """One input log.

    Attributes:
        name: the file stem (scene id and sample-id prefix).
        path: the file.
        sha256: its content hash.
        bytes: its size.
        probe: its channels and metadata (None when it could not be read).
        problem: why it cannot be built ("" when it can); the error is raised again on load.
        windows: ``(start_ns, end_ns)`` cores; one ``(None, None)`` for a log that is one scene.
        over_limit: the problem is an :class:`~goalnet_data.errors.InputLimitError` (raised as one again).
    """

    name: str
    path: str
    sha256: str
    bytes: int
    probe: LogProbe | None
    problem: tuple[str, str, str, str] | None
    windows: tuple[tuple[int | None, int | None], ...]
    over_limit: bool = False


def expand_inputs(inputs: Sequence[str | Path]) -> list[Path]:
    """Files given, and ``*.mcap`` files under directories given (sorted), without repeats.

    Raises:
        ValueError: an input does not exist, or a directory holds no such file.
    """
    return expand_files(inputs, lambda q: q.suffix == ".mcap", ".mcap files")


def check_usable(probe: LogProbe, config: McapConfig) -> None:
    """Raise the one-line error of a log that has no tracked-object channel or no lane-map source."""
    reasons = [channel_role(ch, config.objects_topic) for ch in probe.channels]
    roles = [r for r, _ in reasons]
    if Role.OBJECTS not in roles:
        found = "; ".join(ch.label() for ch in probe.channels) or "no channels"
        others = [ch.topic for ch in probe.channels if ch.schema_name == C.SCENE_UPDATE_SCHEMA]
        if others:
            found = f"{C.SCENE_UPDATE_SCHEMA} on {', '.join(others)} (pass --objects-topic); all channels: {found}"
        raise SourceFormatError(
            probe.path, "log", "tracked objects",
            f"no tracked-object channel ({C.SCENE_UPDATE_SCHEMA}, protobuf, on {config.objects_topic}); "
            f"found instead: {found}",
        )  # fmt: skip
    if Role.LANE_MAP in roles:
        return
    info = probe.metadata_record(C.SCENE_INFO_METADATA) or {}
    found = "; ".join(
        f"{ch.label()}: {why}" for ch, (role, why) in zip(probe.channels, reasons, strict=True) if role is None
    )
    locate_nuscenes_map(probe.path, info.get("location", ""), config.map_root, found or "nothing else")


def _windows(probe: LogProbe, config: McapConfig) -> tuple[tuple[int | None, int | None], ...]:
    """Window cores over the objects channel's time range (one unbounded window for a short log)."""
    if (probe.end_ns - probe.start_ns) / 1e9 <= config.max_scene_s:
        return ((None, None),)
    start, end = objects_time_range(probe, config.objects_topic)  # other channels may lie far outside it
    if (end - start) / 1e9 <= config.max_scene_s:
        return ((None, None),)
    length = round(config.max_scene_s * 1e9)
    n = math.ceil((end - start + 1) / length)
    lim = DEFAULT_LIMITS.max_log_windows
    check_at_most(n, lim, probe.path, f"messages on {config.objects_topic}", "log_time", "time windows of the log")
    return tuple((start + k * length, start + (k + 1) * length) for k in range(n))


class McapSource:
    """MCAP logs as a scene source (see the module docstring)."""

    name = "mcap"

    def __init__(self, entries: Sequence[LogEntry], config: McapConfig) -> None:
        """Use :meth:`from_inputs`."""
        self.entries = tuple(entries)
        self.config = config
        self._keys: dict[str, tuple[int, int]] = {}
        for i, e in enumerate(self.entries):
            for k in range(len(e.windows)):
                self._keys[e.name if len(e.windows) == 1 else f"{e.name}#{k}"] = (i, k)

    @classmethod
    def from_inputs(cls, inputs: Sequence[str | Path], config: McapConfig | None = None) -> McapSource:
        """Probe every input log.

        Raises:
            ValueError: bad inputs, or two logs with one file stem.
            SourceFormatError: no input is usable (the message of the first).
        """
        cfg = config or McapConfig()
        files = expand_inputs(inputs)
        if not files:
            raise ValueError("--source mcap needs at least one --input FILE_OR_DIR")
        entries: list[LogEntry] = []
        names: dict[str, Path] = {}
        errors: list[SourceFormatError] = []
        for f in files:
            if f.stem in names:
                raise ValueError(f"two inputs named {f.stem!r}: {names[f.stem]} and {f} (scene ids must be unique)")
            names[f.stem] = f
            probe: LogProbe | None = None
            problem = None
            windows: tuple[tuple[int | None, int | None], ...] = ((None, None),)
            try:
                probe = probe_log(f)
                check_usable(probe, cfg)
                windows = _windows(probe, cfg)
            except SourceFormatError as exc:
                errors.append(exc)
                problem = (exc.path, exc.record, exc.field, exc.problem)
            try:
                digest, size = sha256_file(f), f.stat().st_size
            except OSError as exc:  # unreadable: recorded like any other unusable log
                digest, size = "", 0
                if problem is None:
                    err = SourceFormatError(str(f), "file", "path", f"cannot read: {exc.strerror or exc}")
                    errors.append(err)
                    problem = (err.path, err.record, err.field, err.problem)
            over = bool(errors) and problem is not None and isinstance(errors[-1], InputLimitError)
            entries.append(LogEntry(f.stem, str(f), digest, size, probe, problem, windows, over))
        if len(errors) == len(entries):
            if len(errors) == 1:
                raise errors[0]
            e = errors[0]
            raise SourceFormatError(e.path, e.record, e.field, f"{e.problem} (and {len(errors) - 1} more unusable)")
        for e in errors:
            logger.warning("skipping %s", e)
        return cls(entries, cfg)

    def describe(self) -> dict[str, Any]:
        """Source kind, adapter and contract versions, config (the resampling rules), inputs and hashes."""
        return {
            "kind": self.name,
            "version": SOURCE_VERSION,
            "contract": C.contract_summary(),
            "config": self.config.to_dict(),
            "resampling": (
                "frames = snapshots picked on a sample_step_s cadence (select_tolerance_s early allowed); object "
                "poses at frames as recorded (no interpolation); ego from /tf interpolated (linear position, "
                "nlerp rotation) between transforms at most tf_max_gap_s apart; history/future sampled by the "
                "pipeline (TimingConfig)"
            ),
            "inputs": [{"name": e.name, "sha256": e.sha256, "bytes": e.bytes} for e in self.entries],
            "map_files": self._map_files(),
            "inputs_sha256": input_fingerprint(self.input_files()),
        }

    def input_files(self) -> list[tuple[str, Path]]:
        """``(name, path)`` of every input log and of the nuScenes map files the logs without a lane map use."""
        out = [(f"{e.name}.mcap", Path(e.path)) for e in self.entries]
        for location in self._map_files():
            entry = next(e for e in self.entries if e.probe is not None)
            root = locate_nuscenes_map(entry.path, location, self.config.map_root, "")
            out.append((f"maps/expansion/{location}.json", root / "maps" / "expansion" / f"{location}.json"))
        return out

    def _map_files(self) -> dict[str, str]:
        """sha256 of the nuScenes map expansion files the logs without a lane map use (location -> hash)."""
        out: dict[str, str] = {}
        for e in self.entries:
            if e.probe is None or e.problem is not None or self.config.map_root is None:
                continue
            if any(channel_role(ch, self.config.objects_topic)[0] == Role.LANE_MAP for ch in e.probe.channels):
                continue
            location = (e.probe.metadata_record(C.SCENE_INFO_METADATA) or {}).get("location", "")
            if location and location not in out:
                root = locate_nuscenes_map(e.path, location, self.config.map_root, "")
                out[location] = sha256_file(root / "maps" / "expansion" / f"{location}.json")
        return out

    def scene_keys(self) -> list[str]:
        """One key per log (``<stem>``) or per window (``<stem>#<k>``), in input order."""
        return list(self._keys)

    def load(self, key: str) -> SourceScene:
        """Read and convert one log or window.

        Raises:
            SourceFormatError: the log cannot be read or has no usable tracks or lane map.
            KeyError: unknown key.
        """
        i, k = self._keys[key]
        entry = self.entries[i]
        if entry.problem is not None or entry.probe is None:
            problem = entry.problem or (entry.path, "log", "file", "unreadable")
            raise (InputLimitError if entry.over_limit else SourceFormatError)(*problem)
        cfg = self.config
        core = entry.windows[k]
        lo, hi = core
        gap = round(cfg.tracks.tf_max_gap_s * 1e9)
        objects = (
            None if lo is None else lo - round(cfg.context_before_s * 1e9),
            None if hi is None else hi + round(cfg.context_after_s * 1e9),
        )
        tf_range = (None if objects[0] is None else objects[0] - gap, None if objects[1] is None else objects[1] + gap)
        contents = read_log(entry.path, cfg.objects_topic, TimeWindow(objects, tf_range), entry.probe)
        if contents.snapshots.num_entities == 0:
            where = "log" if lo is None else f"window [{lo}, {hi}) ns"
            raise SourceFormatError(
                entry.path, where, "tracked objects",
                f"{contents.counters.get('snapshots', 0)} snapshot(s) on {cfg.objects_topic} but no entity with a cube",
            )  # fmt: skip
        core_us = (None if lo is None else lo // 1000, None if hi is None else hi // 1000)
        result, sample_frames = build_tracks(contents.snapshots, contents.transforms, cfg.tracks, core_us, entry.path)
        smap = resolve_map(
            entry.path,
            contents.lane_map,
            contents.lane_map_topic,
            contents.light_states,
            entry.probe.metadata_record(C.SCENE_INFO_METADATA),
            cfg.map_root,
            contents.skipped,
        )
        screened = screen_tracks(result.tracks, bad_quaternion=result.bad_quaternion)
        tracks = screened.tracks
        scene = Scene(key, smap.map_name, tracks, smap.lanes, smap.stop_lines, smap.traffic_lights)
        sample_ids = tuple(f"{entry.name}@{int(t)}" for t in tracks.timestamps_us)
        targets = default_targets(scene, cfg.include_parked) & sample_frames[:, None]
        report = {
            "log": entry.name,
            "file": entry.path,
            "window_ns": None if lo is None else [lo, hi],
            "writer": entry.probe.library,
            "indexed": entry.probe.has_index,
            "channels_used": [{"role": role, **ch.to_dict()} for role, chs in contents.used.items() for ch in chs],
            "channels_skipped": [{**ch.to_dict(), "reason": why} for ch, why in contents.skipped],
            "messages": contents.counters,
            "tracks": result.report,
            "map": smap.report,
            "agents": tracks.num_agents,
            **screened.report(),
            "target_rows": int(targets.sum()),
        }
        logger.info(
            "%s: %d frames, %d agents, %d target rows, %d id collision snapshots",
            key, tracks.num_frames, tracks.num_agents, int(targets.sum()),
            result.report["id_collisions"]["snapshots_with_collisions"],
        )  # fmt: skip
        return SourceScene(scene, sample_ids, targets, cfg.split, report)


def source_from_options(
    inputs: Sequence[str] | None, objects_topic: str | None, map_root: str | None, split: str | None
) -> McapSource:
    """The source for ``goalnet-data build --source mcap --input ... [--map-root DIR] [--objects-topic T]``.

    Raises:
        ValueError: no ``--input``, or inputs that do not exist.
        SourceFormatError: no input log is usable.
    """
    if not inputs:
        raise ValueError("--source mcap needs --input FILE_OR_DIR ...")
    config = McapConfig(
        objects_topic=objects_topic or C.DEFAULT_OBJECTS_TOPIC,
        map_root=map_root,
        split=split or "train",
    )
    return McapSource.from_inputs(inputs, config)
