"""The build: scenes -> per-actor features -> shards -> manifest.

Scenes are processed in a process pool (``workers``); results come back in scene order and are grouped into
shards sequentially, so the shards are byte-identical for any worker count. Writing is
:class:`~goalnet_data.shards.writer.DatasetWriter`'s: each shard atomically, then its sidecar in ``_build/``,
the dataset card, and the manifest last. A lock (``_build/lock``, fcntl) keeps a second build out of the same
``out_dir``; a lock left by a killed build is taken over.

Re-running a build:

- same build fingerprint and a manifest present: nothing to do;
- same fingerprint, no manifest (a crashed build, a full disk): shards whose sidecar and hash check out are kept
  and the build resumes after the last of them;
- another fingerprint: refused unless ``overwrite``; then the old manifest is removed first (the dataset stops
  existing), then the files the old build recorded as its own, then the build starts over.

Files the build did not write (not in its journal or the old manifest's ``files``) are never deleted or
overwritten: when any is where the build writes, it is refused, ``overwrite`` or not. A build of 0 rows is an
error unless ``allow_empty``.
"""

from __future__ import annotations

import logging
import os
import time
from collections.abc import Iterator
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import numpy as np
import pyarrow as pa

import goalnet_data
from goalnet_data.errors import GoalnetError
from goalnet_data.features import compute_features
from goalnet_data.goals import GoalStats
from goalnet_data.pipeline.config import PipelineConfig
from goalnet_data.pipeline.engine import Engine, LocalEngine
from goalnet_data.pipeline.physical import check_rows, dropped_counts
from goalnet_data.pipeline.progress import Progress
from goalnet_data.pipeline.rows import concat, feature_rows
from goalnet_data.pipeline.source import SceneSource, SourceScene
from goalnet_data.pipeline.stats import BuildStats
from goalnet_data.raster import SceneControls
from goalnet_data.shards import schema as S
from goalnet_data.shards.manifest import MANIFEST_NAME, Manifest, ManifestError, read_manifest
from goalnet_data.shards.ownership import BuildLock, owned, refuse_foreign, remove_owned
from goalnet_data.shards.publish import default_stage, publish, remote_manifest
from goalnet_data.shards.storage import DatasetLocation
from goalnet_data.shards.writer import DatasetWriteError, DatasetWriter, OpenShard, shard_rel, sidecar_rel

log = logging.getLogger(__name__)


class BuildRefusedError(GoalnetError):
    """The output directory holds another build and overwriting was not asked for, or is not a directory."""


class EmptyDatasetError(GoalnetError):
    """The build produced no rows (``allow_empty`` accepts that)."""


@dataclass(frozen=True)
class BuildResult:
    """What a build did."""

    out_dir: Path | str  # a str for a URI output
    build_fingerprint: str
    up_to_date: bool
    rows: int
    shards: int
    skipped: list[dict[str, str]]
    statistics: dict[str, Any]
    seconds: float
    resumed_shards: int


ROWS_PER_CALL = 384
"""Rows computed together (across frames): large enough to amortize numpy call overheads, small enough to
bound the memory of the batched projections."""


def scene_table(source_scene: SourceScene, pipeline: PipelineConfig) -> tuple[pa.Table, BuildStats]:
    """All rows of one scene (frame order, then agent order), and its statistics."""
    scene = source_scene.scene
    feats = pipeline.features
    controls = SceneControls.build(scene.lanes, scene.stop_lines, scene.traffic_lights)
    frames, agents = np.nonzero(source_scene.targets)  # row-major: sorted by frame, then agent
    batches = []
    goal_stats = GoalStats()
    for lo in range(0, len(frames), ROWS_PER_CALL):
        fr, ag = frames[lo : lo + ROWS_PER_CALL], agents[lo : lo + ROWS_PER_CALL]
        f = compute_features(scene, fr, ag, feats, controls)
        goal_stats.add(f.goal_stats)
        ids = [source_scene.sample_ids[i] for i in fr.tolist()]
        batches.append(feature_rows(scene, f, ids, source_scene.split, scene.tracks.parked[ag, fr]))
    table = concat(batches)
    check_rows(table)  # only physical values reach a shard: PhysicalValueError skips and records the scene
    stats = BuildStats(
        truncated_actors=goal_stats.truncated_actors,
        cycle_stops=goal_stats.cycle_stops,
        duplicates_removed=goal_stats.duplicates_removed,
        **dropped_counts(source_scene.report),
    )
    stats.add_rows(table)
    return table, stats


# --- worker side ------------------------------------------------------------------------------------------


def _serialize(table: pa.Table) -> bytes:
    sink = pa.BufferOutputStream()
    with pa.ipc.new_stream(sink, table.schema) as w:
        w.write_table(table)
    out: bytes = sink.getvalue().to_pybytes()
    return out


def _deserialize(data: bytes) -> pa.Table:
    return pa.ipc.open_stream(pa.py_buffer(data)).read_all()


def process_scene(
    source: SceneSource, pipeline: PipelineConfig, key: str
) -> tuple[str, bytes | None, dict[str, int], str, dict[str, Any] | None]:
    """Worker: (key, Arrow stream bytes or None, stats counters, error message, ingest report)."""
    key, table, counters, error, report = process_scene_table(source, pipeline, key)
    return key, None if table is None else _serialize(table), counters, error, report


def process_scene_table(
    source: SceneSource, pipeline: PipelineConfig, key: str
) -> tuple[str, pa.Table | None, dict[str, int], str, dict[str, Any] | None]:
    """:func:`process_scene` with the table itself: for the build's own process (no IPC round trip)."""
    try:
        loaded = source.load(key)
        table, stats = scene_table(loaded, pipeline)
    except (GoalnetError, ValueError) as exc:
        return key, None, {}, f"{type(exc).__name__}: {exc}", None
    return key, table, stats.to_dict(), "", loaded.report


def _results(
    keys: list[str], source: SceneSource, pipeline: PipelineConfig, workers: int, engine: Engine | None
) -> Iterator[Any]:
    """Scene results in key order, from ``engine`` (default: the local pool of ``workers``).

    In this process (the local engine with one worker) the tables come back as they are; from other
    processes as Arrow IPC bytes. The shards are the same bytes either way (the writer re-chunks the rows).
    """
    eng = engine or LocalEngine(workers)
    fn = process_scene_table if _in_process(workers, engine) else process_scene
    return eng.map_scenes(fn, keys, source, pipeline)


def _in_process(workers: int, engine: Engine | None) -> bool:
    """Whether the scenes are computed in this process (the local engine with one worker: no fork, no IPC)."""
    eng = engine or LocalEngine(workers)
    return isinstance(eng, LocalEngine) and eng.workers <= 1


# --- parent side ------------------------------------------------------------------------------------------


def build_fingerprint(description: dict[str, Any], pipeline: PipelineConfig) -> str:
    """sha256 over the schema fingerprint, pipeline hash, source description and code version."""
    return Manifest.compute_build_fingerprint(
        S.fingerprint(), pipeline.config_hash(), description, goalnet_data.__version__
    )


def _result(out: Path | str, m: Manifest, up_to_date: bool, seconds: float, resumed: int) -> BuildResult:
    skipped = [s.to_dict() for s in m.skipped]
    return BuildResult(
        out, m.build_fingerprint, up_to_date, m.rows, len(m.shards), skipped, dict(m.statistics), seconds, resumed
    )


def _empty_reasons(skipped: list[dict[str, str]], inputs: int) -> str:
    if not inputs:
        return "the source has no inputs"
    counts: dict[str, int] = {}
    for s in skipped:
        text = s["reason"]
        reason = (text[text.index("field ") :] if "field " in text else text.rsplit(": ", 1)[-1])[:100]
        counts[reason] = counts.get(reason, 0) + 1
    if not counts:
        return f"none of the {inputs} input(s) has a target actor"
    top = sorted(counts.items(), key=lambda kv: -kv[1])[:3]
    return f"{len(skipped)} of {inputs} input(s) skipped: " + "; ".join(f"{n} x {r}" for r, n in top)


def build_dataset(
    source: SceneSource,
    out_dir: str | Path,
    pipeline: PipelineConfig,
    workers: int = 1,
    overwrite: bool = False,
    strict: bool = False,
    progress: bool = False,
    allow_empty: bool = False,
    stage_dir: str | Path | None = None,
    engine: Engine | None = None,
) -> BuildResult:
    """Build a dataset directory from ``source``.

    Args:
        source: the scene source.
        out_dir: output directory (created), or a pyarrow filesystem URI (``s3://bucket/prefix``): then the build
            is staged in ``stage_dir`` and uploaded, manifest last (:mod:`goalnet_data.shards.publish`).
        pipeline: the pipeline config.
        workers: worker processes (1: in this process).
        overwrite: replace a dataset built with another fingerprint (only files it recorded as its own).
        strict: a broken scene stops the build instead of being skipped and recorded.
        progress: print a progress line on stderr.
        allow_empty: write a dataset even when no row was built.
        stage_dir: local staging directory for a URI ``out_dir`` (default: under the system temp directory).
        engine: where scenes are computed (:mod:`goalnet_data.pipeline.engine`); default: a local pool of
            ``workers``. Shards are byte-identical for every engine.

    Returns:
        :class:`BuildResult`.

    Raises:
        BuildRefusedError: another build is in ``out_dir`` and ``overwrite`` is False, or it is not a directory.
        BuildLockedError: another build is writing into ``out_dir``.
        ForeignFilesError: files goalnet did not write are where the build writes.
        EmptyDatasetError: 0 rows and not ``allow_empty``.
        DatasetWriteError: a write failed (e.g. a full disk); the next build resumes.
        PublishError: the upload to a URI failed (nothing is visible there; run the build again).
        GoalnetError: a broken scene with ``strict``.
    """
    start = time.perf_counter()
    if "://" in str(out_dir):
        return _build_to_uri(source, str(out_dir), pipeline, workers, overwrite, strict, progress, allow_empty,
                             stage_dir, start, engine)  # fmt: skip
    out = Path(out_dir)
    if out.exists() and not out.is_dir():
        raise BuildRefusedError(f"{out}: exists and is not a directory; --out must be a directory")
    description = source.describe()
    fingerprint = build_fingerprint(description, pipeline)
    try:
        out.mkdir(parents=True, exist_ok=True)
        with BuildLock(out):
            return _build_locked(source, out, pipeline, description, fingerprint, workers, overwrite, strict,
                                 progress, allow_empty, start, engine)  # fmt: skip
    except OSError as exc:
        raise DatasetWriteError(
            f"{out}: the build stopped: {exc.strerror or exc} ({exc.filename or out}); nothing was published; "
            "the next build resumes from the shards already written"
        ) from None


def _build_to_uri(
    source: SceneSource,
    uri: str,
    pipeline: PipelineConfig,
    workers: int,
    overwrite: bool,
    strict: bool,
    progress: bool,
    allow_empty: bool,
    stage_dir: str | Path | None,
    start: float,
    engine: Engine | None,
) -> BuildResult:
    location = DatasetLocation.from_uri(uri)
    fingerprint = build_fingerprint(source.describe(), pipeline)
    try:
        existing = remote_manifest(location)
    except ManifestError as exc:
        if not overwrite:
            raise BuildRefusedError(f"{exc}; pass --overwrite to replace it") from None
        existing = None
    if existing is not None and existing.build_fingerprint == fingerprint:
        return _result(uri, existing, True, time.perf_counter() - start, 0)
    if existing is not None and not overwrite:
        raise BuildRefusedError(
            f"{uri}: holds a dataset built with another config or input (build "
            f"{existing.build_fingerprint[:19]}, this one {fingerprint[:19]}); pass --overwrite to replace it"
        )
    stage = Path(stage_dir) if stage_dir is not None else default_stage(uri)
    local = build_dataset(source, stage, pipeline, workers, True, strict, progress, allow_empty, engine=engine)
    manifest = publish(stage, location, overwrite)
    return _result(uri, manifest, False, time.perf_counter() - start, local.resumed_shards)


def _build_locked(
    source: SceneSource,
    out: Path,
    pipeline: PipelineConfig,
    description: dict[str, Any],
    fingerprint: str,
    workers: int,
    overwrite: bool,
    strict: bool,
    progress: bool,
    allow_empty: bool,
    start: float,
    engine: Engine | None,
) -> BuildResult:
    existing: Manifest | None = None
    if (out / MANIFEST_NAME).exists():
        try:
            existing = read_manifest(out)
        except ManifestError as exc:
            if not overwrite:
                raise BuildRefusedError(f"{exc}; pass --overwrite to replace it") from None
    if existing is not None and existing.build_fingerprint == fingerprint:
        log.info("%s is up to date (build %s)", out, fingerprint[:19])
        return _result(out, existing, True, time.perf_counter() - start, 0)
    if existing is not None and not overwrite:
        raise BuildRefusedError(
            f"{out}: holds a dataset built with another config or input (build "
            f"{existing.build_fingerprint[:19]}, this one {fingerprint[:19]}); pass --overwrite to replace it"
        )
    mine = owned(out, existing.files if existing is not None else ())
    refuse_foreign(out, mine)
    writer = DatasetWriter(out, fingerprint, pipeline, description)
    writer.background_writes = _in_process(workers, engine)  # a pool forks: no writer thread beside it
    if existing is not None or overwrite:
        remove_owned(out, mine)
        writer.journal.clear()
    kept = writer.resumable()
    keep = {shard_rel(i) for i in range(len(kept))} | {sidecar_rel(i) for i in range(len(kept))}
    remove_owned(out, mine, keep)  # leftovers of an unfinished build after its resumable prefix
    writer.records = list(kept)
    if kept:
        log.info("resuming: %d shard(s) of an unfinished build are kept", len(kept))
    done_keys = {k for r in kept for k in r.covered}
    keys = source.scene_keys()
    remaining = [k for k in keys if k not in done_keys]
    bar = Progress(len(keys), enabled=progress, done=len(keys) - len(remaining))
    current: OpenShard | None = None
    try:
        for key, data, counters, error, report in _results(remaining, source, pipeline, workers, engine):
            if current is None:
                current = writer.open_shard()
            current.covered.append(key)
            if report is not None:
                current.reports[key] = report
            if data is None:
                if strict:
                    raise GoalnetError(f"scene {key}: {error}")
                log.warning("skipping scene %s: %s", key, error)
                current.skipped.append({"input": key, "reason": error})
                bar.update(0)
                continue
            table = data if isinstance(data, pa.Table) else _deserialize(data)
            current.add(key, table, BuildStats.from_dict(counters))
            bar.update(table.num_rows)
            if current.rows >= pipeline.build.shard_max_rows:
                writer.publish(current)
                current = None
        if current is not None and current.rows:
            writer.publish(current)
        elif current is not None:  # only skipped scenes since the last shard: the manifest records them
            current.writer.abort()
            writer.trailing = current
        current = None
    finally:
        if current is not None:
            current.writer.abort()
    bar.close()
    if sum(r.info.rows for r in writer.records) == 0 and not allow_empty:
        _, skipped, _ = writer.totals()
        raise EmptyDatasetError(
            f"{out}: the build produced 0 rows ({_empty_reasons(skipped, len(keys))}); no dataset was written "
            "(--allow-empty writes an empty one)"
        )
    manifest = writer.commit()
    return _result(out, manifest, False, time.perf_counter() - start, len(kept))


def default_workers() -> int:
    """Cores available to this process."""
    try:
        return max(len(os.sched_getaffinity(0)), 1)
    except AttributeError:  # pragma: no cover - not Linux
        return max(os.cpu_count() or 1, 1)
