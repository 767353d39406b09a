"""The build: scenes -> per-actor features -> shards -> manifest.

Scenes are processed in a process pool (``workers``); results come back in scene order and are grouped into
shards sequentially, so the shards are byte-identical for any worker count. Each shard is written atomically,
followed by a sidecar JSON (rows, hash, scenes, skipped inputs, statistics); the manifest is written last.

Re-running a build:

- same build fingerprint and a manifest present: nothing to do;
- same fingerprint, no manifest (a crashed build): shards whose sidecar and hash check out are kept and the build
  resumes after the last of them;
- another fingerprint: refused unless ``overwrite``; then the old manifest is removed first (the dataset stops
  existing), then its shards, then the build starts over.
"""

from __future__ import annotations

import hashlib
import json
import logging
import multiprocessing
import os
import platform
import re
import shutil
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
from goalnet_data.pipeline.physical import check_rows, dropped_counts
from goalnet_data.pipeline.progress import Progress
from goalnet_data.pipeline.rows import concat, feature_rows
from goalnet_data.pipeline.source import SceneSource, SourceScene
from goalnet_data.pipeline.stats import BuildStats
from goalnet_data.raster import SceneControls
from goalnet_data.shards import schema as S
from goalnet_data.shards.io import ShardFileWriter, atomic_write_json, sha256_file
from goalnet_data.shards.manifest import MANIFEST_FORMAT, MANIFEST_NAME, MANIFEST_VERSION, read_manifest

log = logging.getLogger(__name__)

SHARD_DIR = "shards"
_OURS = re.compile(r"^(shard-\d{5}\.(arrow|json)|\.shard-\d{5}\.(arrow|json)\..*\.tmp)$")


class BuildRefusedError(GoalnetError):
    """The output directory holds another build and overwriting was not asked for."""


@dataclass(frozen=True)
class BuildResult:
    """What a build did."""

    out_dir: Path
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

_WORKER: dict[str, Any] = {}


def _init_worker(source: SceneSource, pipeline: PipelineConfig) -> None:
    _WORKER["source"] = source
    _WORKER["pipeline"] = pipeline


def _serialize(table: pa.Table) -> bytes:
    sink = pa.BufferOutputStream()
    with pa.ipc.new_stream(sink, table.schema) as w:
        w.write_table(table)
    out: bytes = sink.getvalue().to_pybytes()
    return out


def _deserialize(data: bytes) -> pa.Table:
    return pa.ipc.open_stream(pa.py_buffer(data)).read_all()


def _process(key: str) -> tuple[str, bytes | None, dict[str, int], str, dict[str, Any] | None]:
    """Worker: (key, Arrow stream bytes or None, stats counters, error message, ingest report)."""
    source: SceneSource = _WORKER["source"]
    pipeline: PipelineConfig = _WORKER["pipeline"]
    try:
        loaded = source.load(key)
        table, stats = scene_table(loaded, pipeline)
    except (GoalnetError, ValueError) as exc:
        return key, None, {}, f"{type(exc).__name__}: {exc}", None
    return key, _serialize(table), stats.to_dict(), "", loaded.report


def _results(keys: list[str], source: SceneSource, pipeline: PipelineConfig, workers: int) -> Iterator[Any]:
    if workers <= 1:
        _init_worker(source, pipeline)
        for key in keys:
            yield _process(key)
        return
    ctx = multiprocessing.get_context("fork" if platform.system() == "Linux" else "spawn")
    with ctx.Pool(workers, initializer=_init_worker, initargs=(source, pipeline), maxtasksperchild=50) as pool:
        yield from pool.imap(_process, keys, chunksize=1)


# --- parent side ------------------------------------------------------------------------------------------


class _OpenShard:
    """The shard being filled: its streaming file and what its sidecar will record."""

    def __init__(self, out: Path, index: int, batch_rows: int, zstd_level: int) -> None:
        self.out = out
        self.rel = f"{SHARD_DIR}/shard-{index:05d}.arrow"
        self.sidecar = out / SHARD_DIR / f"shard-{index:05d}.json"
        self.writer = ShardFileWriter(out / self.rel, S.arrow_schema(), batch_rows, zstd_level)
        self.scenes: list[str] = []
        self.covered: list[str] = []
        self.skipped: list[dict[str, str]] = []
        self.reports: dict[str, Any] = {}
        self.stats = BuildStats()

    @property
    def rows(self) -> int:
        return self.writer.rows

    def add(self, key: str, table: pa.Table, stats: BuildStats) -> None:
        self.stats.merge(stats)
        if table.num_rows:
            self.writer.add(table)
            self.scenes.append(key)

    def publish(self, fingerprint: str) -> dict[str, Any]:
        """Close the shard file, then write its sidecar (both atomically); returns the sidecar content."""
        size = self.writer.close()
        meta = {
            "path": self.rel,
            "rows": self.rows,
            "bytes": size,
            "sha256": sha256_file(self.out / self.rel),
            "record_batches": self.writer.batches,
            "scenes": self.scenes,
            "covered": self.covered,
            "skipped": self.skipped,
            "statistics": self.stats.to_dict(),
            "reports": self.reports,
            "build_fingerprint": fingerprint,
        }
        atomic_write_json(self.sidecar, meta)
        return meta

    def abort(self) -> None:
        self.writer.abort()


def build_fingerprint(description: dict[str, Any], pipeline: PipelineConfig) -> str:
    """sha256 over the schema fingerprint, pipeline hash, source description and code version."""
    body = {
        "schema": S.fingerprint(),
        "pipeline": pipeline.config_hash(),
        "source": description,
        "code": goalnet_data.__version__,
    }
    return "sha256:" + hashlib.sha256(json.dumps(body, sort_keys=True, separators=(",", ":")).encode()).hexdigest()


def _resumable_shards(out: Path, fingerprint: str) -> list[dict[str, Any]]:
    """Sidecars of an unfinished build with this fingerprint whose shards check out, in order (a prefix)."""
    kept: list[dict[str, Any]] = []
    shard_dir = out / SHARD_DIR
    index = 0
    while True:
        side = shard_dir / f"shard-{index:05d}.json"
        if not side.is_file():
            break
        try:
            meta = json.loads(side.read_text())
        except json.JSONDecodeError:
            break
        shard = out / meta.get("path", "")
        if meta.get("build_fingerprint") != fingerprint or not shard.is_file():
            break
        if shard.stat().st_size != meta.get("bytes") or sha256_file(shard) != meta.get("sha256"):
            break
        kept.append(meta)
        index += 1
    return kept


def _clear(out: Path) -> None:
    manifest = out / MANIFEST_NAME
    manifest.unlink(missing_ok=True)  # first: the dataset stops existing before anything else goes
    shutil.rmtree(out / SHARD_DIR, ignore_errors=True)


def build_dataset(
    source: SceneSource,
    out_dir: str | Path,
    pipeline: PipelineConfig,
    workers: int = 1,
    overwrite: bool = False,
    strict: bool = False,
    progress: bool = False,
) -> BuildResult:
    """Build a dataset directory from ``source``.

    Args:
        source: the scene source.
        out_dir: output directory (created).
        pipeline: the pipeline config.
        workers: worker processes (1: in this process).
        overwrite: replace a dataset built with another fingerprint.
        strict: a broken scene stops the build instead of being skipped and recorded.
        progress: print a progress line on stderr.

    Returns:
        :class:`BuildResult`.

    Raises:
        BuildRefusedError: another build is in ``out_dir`` and ``overwrite`` is False.
        GoalnetError: a broken scene with ``strict``.
    """
    start = time.perf_counter()
    out = Path(out_dir)
    description = source.describe()
    fingerprint = build_fingerprint(description, pipeline)
    manifest_path = out / MANIFEST_NAME
    if manifest_path.is_file():
        existing = read_manifest(out)
        if existing.build_fingerprint == fingerprint:
            log.info("%s is up to date (build %s)", out, fingerprint[:19])
            stats = existing.raw.get("statistics", {})
            return BuildResult(
                out,
                fingerprint,
                True,
                existing.rows,
                len(existing.shards),
                list(existing.raw.get("skipped", [])),
                stats,
                time.perf_counter() - start,
                0,
            )
        if not overwrite:
            raise BuildRefusedError(
                f"{out}: holds a dataset built with another config or input (build "
                f"{existing.build_fingerprint[:19]}, this one {fingerprint[:19]}); pass --overwrite to replace it"
            )
        _clear(out)
    elif (out / SHARD_DIR).is_dir() and overwrite:
        _clear(out)
    if (out / SHARD_DIR).is_dir():
        foreign = [p.name for p in (out / SHARD_DIR).iterdir() if not _OURS.match(p.name)]
        if foreign:
            raise BuildRefusedError(
                f"{out / SHARD_DIR}: holds files goalnet did not write ({foreign[:3]}); choose another --out"
            )
    kept = _resumable_shards(out, fingerprint)
    if (out / SHARD_DIR).is_dir():  # drop leftovers after the resumable prefix
        keep_names = {Path(m["path"]).name for m in kept} | {f"shard-{i:05d}.json" for i in range(len(kept))}
        for p in (out / SHARD_DIR).iterdir():
            if p.name not in keep_names:
                p.unlink()
    if kept:
        log.info("resuming: %d shard(s) of an unfinished build are kept", len(kept))
    done_keys = {k for m in kept for k in m["covered"]}
    keys = source.scene_keys()
    remaining = [k for k in keys if k not in done_keys]
    (out / SHARD_DIR).mkdir(parents=True, exist_ok=True)
    opts = pipeline.build
    shards: list[dict[str, Any]] = list(kept)
    total = BuildStats()
    skipped: list[dict[str, str]] = []
    for m in kept:
        total.merge(BuildStats.from_dict(m["statistics"]))
        skipped.extend(m["skipped"])
    reports: dict[str, Any] = {}
    for m in kept:
        reports.update(m.get("reports", {}))
    bar = Progress(len(keys), enabled=progress, done=len(keys) - len(remaining))
    current = _OpenShard(out, len(shards), opts.record_batch_rows, opts.zstd_level)
    try:
        for key, data, counters, error, report in _results(remaining, source, pipeline, workers):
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
            table = _deserialize(data)
            current.add(key, table, BuildStats.from_dict(counters))
            bar.update(table.num_rows)
            if current.rows >= opts.shard_max_rows:
                shards.append(current.publish(fingerprint))
                current = _OpenShard(out, len(shards), opts.record_batch_rows, opts.zstd_level)
        trailing = None
        if current.rows:
            shards.append(current.publish(fingerprint))
        else:  # only skipped scenes since the last shard: nothing to write, the manifest records them
            current.abort()
            trailing = current
    except BaseException:
        current.abort()
        raise
    for m in shards[len(kept) :]:
        total.merge(BuildStats.from_dict(m["statistics"]))
        skipped.extend(m["skipped"])
        reports.update(m["reports"])
    if trailing is not None:
        total.merge(trailing.stats)
        skipped.extend(trailing.skipped)
        reports.update(trailing.reports)
    bar.close()
    listed = shards
    manifest = {
        "format": MANIFEST_FORMAT,
        "manifest_version": MANIFEST_VERSION,
        "schema": {"name": S.SCHEMA_NAME, "version": S.SCHEMA_VERSION, "fingerprint": S.fingerprint()},
        "build_fingerprint": fingerprint,
        "pipeline": {"name": pipeline.name, "hash": pipeline.config_hash(), "config": pipeline.to_dict()},
        "source": description,
        "code_version": goalnet_data.__version__,
        "created_by": {
            "tool": f"goalnet-data {goalnet_data.__version__}",
            "pyarrow": pa.__version__,
            "numpy": np.__version__,
            "python": platform.python_version(),
        },
        "created_at": time.strftime("%Y-%m-%dT%H:%M:%SZ", time.gmtime()),
        "rows": sum(m["rows"] for m in listed),
        "shards": [{k: m[k] for k in ("path", "rows", "bytes", "sha256", "record_batches", "scenes")} for m in listed],
        "statistics": total.summary(),
        "skipped": skipped,
    }
    if reports:
        manifest["ingest_reports"] = reports
    atomic_write_json(manifest_path, manifest)
    seconds = time.perf_counter() - start
    return BuildResult(
        out, fingerprint, False, manifest["rows"], len(listed), skipped, manifest["statistics"], seconds, len(kept)
    )


def default_workers() -> int:
    """Cores available to this process."""
    try:
        return max(len(os.sched_getaffinity(0)), 1)
    except AttributeError:  # pragma: no cover - not Linux
        return max(os.cpu_count() or 1, 1)
