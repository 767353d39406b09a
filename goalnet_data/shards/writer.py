"""Writing a dataset directory: shards, their sidecars, the dataset card, and the manifest last.

:class:`DatasetWriter` owns the layout of :mod:`goalnet_data.shards.manifest`. It records every file in the
build journal before creating it (:mod:`goalnet_data.shards.ownership`), writes each shard atomically and then
its sidecar in ``_build/`` (rows, hash, scenes, skipped inputs, statistics), and on :meth:`DatasetWriter.commit`
writes the card and then the manifest. An unfinished build with the same fingerprint resumes after the last
shard whose sidecar and hash check out.
"""

from __future__ import annotations

import json
import logging
import platform
import time
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import numpy as np
import pyarrow as pa

import goalnet_data
from goalnet_data.errors import GoalnetError
from goalnet_data.pipeline.config import PipelineConfig
from goalnet_data.pipeline.stats import BuildStats
from goalnet_data.shards import schema as S
from goalnet_data.shards.card import dataset_card
from goalnet_data.shards.io import ShardFileWriter, atomic_write_bytes, atomic_write_json, sha256_file
from goalnet_data.shards.manifest import (
    BUILD_DIR,
    CARD_NAME,
    MANIFEST_NAME,
    SHARD_DIR,
    Manifest,
    PipelineRef,
    SchemaRef,
    ShardInfo,
    SkippedInput,
)
from goalnet_data.shards.ownership import BuildJournal
from goalnet_data.shards.verify import scene_runs

log = logging.getLogger(__name__)

MAX_SIDECAR_BYTES = 64 << 20


class DatasetWriteError(GoalnetError):
    """Writing the dataset failed (full disk, permissions, I/O error)."""


def shard_rel(index: int) -> str:
    """``shards/shard-00000.arrow``."""
    return f"{SHARD_DIR}/shard-{index:05d}.arrow"


def sidecar_rel(index: int) -> str:
    """``_build/shard-00000.json``."""
    return f"{BUILD_DIR}/shard-{index:05d}.json"


@dataclass
class ShardRecord:
    """A published shard and what its sidecar records."""

    info: ShardInfo
    covered: list[str]
    skipped: list[dict[str, str]]
    statistics: dict[str, int]
    reports: dict[str, Any]

    def to_sidecar(self, fingerprint: str) -> dict[str, Any]:
        """The sidecar's JSON content."""
        return {
            **self.info.to_dict(),
            "covered": self.covered,
            "skipped": self.skipped,
            "statistics": self.statistics,
            "reports": self.reports,
            "build_fingerprint": fingerprint,
        }

    @classmethod
    def from_sidecar(cls, d: Any, where: str) -> ShardRecord:
        """Parse a sidecar (raises :class:`GoalnetError` naming ``where``)."""
        info = ShardInfo.from_dict(d, where)
        try:
            covered = [str(k) for k in d["covered"]]
            skipped = [{"input": str(s["input"]), "reason": str(s["reason"])} for s in d["skipped"]]
            stats = BuildStats.from_dict(d["statistics"]).to_dict()
            reports = dict(d.get("reports", {}))
        except (KeyError, TypeError, ValueError, AttributeError) as exc:
            raise GoalnetError(f"{where}: bad sidecar: {exc}") from None
        return cls(info, covered, skipped, stats, reports)


@dataclass
class OpenShard:
    """The shard being filled: its streaming file and what its sidecar will record."""

    out: Path
    index: int
    writer: ShardFileWriter
    scenes: list[str] = field(default_factory=list)
    covered: list[str] = field(default_factory=list)
    skipped: list[dict[str, str]] = field(default_factory=list)
    reports: dict[str, Any] = field(default_factory=dict)
    stats: BuildStats = field(default_factory=BuildStats)

    @property
    def rows(self) -> int:
        """Rows added so far."""
        return self.writer.rows

    def add(self, key: str, table: pa.Table, stats: BuildStats) -> None:
        """Add one scene's rows."""
        self.stats.merge(stats)
        if table.num_rows:
            self.writer.add(table)
            for scene in scene_runs(table.column("scene_id").to_pylist()):  # the rows' scene ids (a key may differ)
                if not self.scenes or self.scenes[-1] != scene:
                    self.scenes.append(scene)


class DatasetWriter:
    """Writes one dataset directory (see the module docstring)."""

    def __init__(self, out: Path, fingerprint: str, pipeline: PipelineConfig, description: dict[str, Any]) -> None:
        """Nothing is written until a shard is opened."""
        self.out = out
        self.fingerprint = fingerprint
        self.pipeline = pipeline
        self.description = description
        self.journal = BuildJournal(out)
        self.records: list[ShardRecord] = []
        self.trailing: OpenShard | None = None
        self.background_writes = False
        """Compress and write shard batches on a writer thread (only where this process does not fork)."""

    def resumable(self) -> list[ShardRecord]:
        """Sidecars of an unfinished build with this fingerprint whose shards check out, in order (a prefix)."""
        kept: list[ShardRecord] = []
        mine = self.journal.entries()
        index = 0
        while True:
            rel, side = shard_rel(index), self.out / sidecar_rel(index)
            if sidecar_rel(index) not in mine or rel not in mine or not side.is_file():
                break
            try:
                if side.stat().st_size > MAX_SIDECAR_BYTES:
                    break
                raw = json.loads(side.read_text())
                record = ShardRecord.from_sidecar(raw, str(side))
            except (ValueError, GoalnetError, OSError, RecursionError):
                break
            shard = self.out / rel
            if raw.get("build_fingerprint") != self.fingerprint or record.info.path != rel or not shard.is_file():
                break
            if (
                shard.is_symlink()
                or shard.stat().st_size != record.info.bytes
                or sha256_file(shard) != record.info.sha256
            ):
                break
            kept.append(record)
            index += 1
        return kept

    def open_shard(self) -> OpenShard:
        """Start the next shard (recorded in the journal before its temporary file exists)."""
        index = len(self.records)
        self.journal.record(shard_rel(index))
        self.journal.record(sidecar_rel(index))
        opts = self.pipeline.build
        writer = ShardFileWriter(
            self.out / shard_rel(index),
            S.arrow_schema(),
            opts.record_batch_rows,
            opts.zstd_level,
            background=self.background_writes,
        )
        return OpenShard(self.out, index, writer)

    def publish(self, shard: OpenShard) -> None:
        """Close the shard file, then write its sidecar (both atomically)."""
        size = shard.writer.close()
        rel = shard_rel(shard.index)
        info = ShardInfo(rel, shard.rows, size, sha256_file(self.out / rel), shard.writer.batches, tuple(shard.scenes))
        record = ShardRecord(info, shard.covered, shard.skipped, shard.stats.to_dict(), shard.reports)
        atomic_write_json(self.out / sidecar_rel(shard.index), record.to_sidecar(self.fingerprint))
        self.records.append(record)

    def totals(self) -> tuple[BuildStats, list[dict[str, str]], dict[str, Any]]:
        """Statistics, skipped inputs and ingest reports over every shard (and the trailing skipped scenes)."""
        total = BuildStats()
        skipped: list[dict[str, str]] = []
        reports: dict[str, Any] = {}
        for r in self.records:
            total.merge(BuildStats.from_dict(r.statistics))
            skipped.extend(r.skipped)
            reports.update(r.reports)
        if self.trailing is not None:
            total.merge(self.trailing.stats)
            skipped.extend(self.trailing.skipped)
            reports.update(self.trailing.reports)
        return total, skipped, reports

    def manifest(self) -> Manifest:
        """The manifest of what was written."""
        total, skipped, reports = self.totals()
        shards = tuple(r.info for r in self.records)
        files = [r.info.path for r in self.records] + [sidecar_rel(i) for i in range(len(self.records))]
        draft = Manifest(
            schema=SchemaRef.current(),
            build_fingerprint=self.fingerprint,
            dataset_id="",
            pipeline=PipelineRef(self.pipeline.name, self.pipeline.config_hash(), self.pipeline.to_dict()),
            source=self.description,
            code_version=goalnet_data.__version__,
            created_by={
                "tool": f"goalnet-data {goalnet_data.__version__}",
                "pyarrow": pa.__version__,
                "numpy": np.__version__,
                "python": platform.python_version(),
            },
            created_at=time.strftime("%Y-%m-%dT%H:%M:%SZ", time.gmtime()),
            rows=sum(s.rows for s in shards),
            shards=shards,
            statistics=total.summary(),
            skipped=tuple(SkippedInput(s["input"], s["reason"]) for s in skipped),
            ingest_reports=reports,
            files=(*files, CARD_NAME),
        )
        return Manifest(**{**draft.__dict__, "dataset_id": draft.compute_id()})

    def commit(self) -> Manifest:
        """Write the dataset card, then the manifest (the commit point); returns the manifest."""
        manifest = self.manifest()
        self.journal.record(CARD_NAME)
        atomic_write_bytes(self.out / CARD_NAME, dataset_card(manifest).encode())
        atomic_write_bytes(self.out / MANIFEST_NAME, manifest.to_json().encode())
        return manifest
