"""``manifest.json``: the commit point of a dataset, as one typed, frozen record.

A dataset without a manifest does not exist. The writer (``pipeline/build.py``) builds a :class:`Manifest` and
calls :meth:`Manifest.to_json`; every reader parses it with :func:`parse_manifest` and uses its typed fields.
Nobody else reads ``manifest.json`` by string keys.

Layout of a dataset directory::

    manifest.json              written last, atomically
    README.md                  dataset card (what it holds, how it was built, how to load it)
    shards/shard-00000.arrow   Arrow IPC files, zstd, immutable; nothing else lives in shards/
    _build/shard-00000.json    per-shard sidecar written right after its shard (lets a crashed build resume)
    _build/journal.jsonl       every file the build created, recorded before it was created
    _build/lock                held (fcntl) while a build writes
"""

from __future__ import annotations

import dataclasses
import hashlib
import json
import math
from collections.abc import Mapping
from pathlib import Path
from typing import Any

from goalnet_data.errors import GoalnetError
from goalnet_data.shards import schema as S

MANIFEST_NAME = "manifest.json"
CARD_NAME = "README.md"
SHARD_DIR = "shards"
BUILD_DIR = "_build"
MANIFEST_FORMAT = "goalnet-shards"
MANIFEST_VERSION = 2
MAX_MANIFEST_BYTES = 256 << 20
"""A manifest is a few kB per thousand shards; anything larger is refused before it is read."""


class ManifestError(GoalnetError):
    """A manifest is missing, malformed or inconsistent."""


def _canonical(obj: Any) -> bytes:
    return json.dumps(obj, sort_keys=True, separators=(",", ":"), allow_nan=False).encode()


def _sha256(obj: Any) -> str:
    return "sha256:" + hashlib.sha256(_canonical(obj)).hexdigest()


class _Fields:
    """Typed reads of one JSON object, naming the manifest and the field on error."""

    def __init__(self, raw: Any, where: str, record: str) -> None:
        if not isinstance(raw, dict):
            raise ManifestError(f"{where}: {record}: expected a JSON object, got {type(raw).__name__}")
        self.raw: dict[str, Any] = raw
        self.where = where
        self.record = record

    def _get(self, key: str) -> Any:
        if key not in self.raw:
            raise ManifestError(f"{self.where}: {self.record}: field {key} missing")
        return self.raw[key]

    def _bad(self, key: str, what: str) -> ManifestError:
        return ManifestError(f"{self.where}: {self.record}: field {key}: {what}, got {self.raw.get(key)!r:.80}")

    def text(self, key: str) -> str:
        value = self._get(key)
        if not isinstance(value, str):
            raise self._bad(key, "expected a string")
        return value

    def integer(self, key: str, minimum: int = 0) -> int:
        value = self._get(key)
        if isinstance(value, bool) or not isinstance(value, int) or value < minimum or value >= 1 << 63:
            raise self._bad(key, f"expected an integer >= {minimum}")
        return value

    def obj(self, key: str) -> dict[str, Any]:
        value = self._get(key)
        if not isinstance(value, dict):
            raise self._bad(key, "expected an object")
        return value

    def items(self, key: str) -> list[Any]:
        value = self._get(key)
        if not isinstance(value, list):
            raise self._bad(key, "expected a list")
        return value

    def texts(self, key: str) -> tuple[str, ...]:
        values = self.items(key)
        if not all(isinstance(v, str) for v in values):
            raise self._bad(key, "expected a list of strings")
        return tuple(values)


@dataclasses.dataclass(frozen=True)
class SchemaRef:
    """The shard schema a dataset was written with."""

    name: str
    version: str
    fingerprint: str

    @classmethod
    def current(cls) -> SchemaRef:
        """The schema this code writes."""
        return cls(S.SCHEMA_NAME, S.SCHEMA_VERSION, S.fingerprint())


@dataclasses.dataclass(frozen=True)
class PipelineRef:
    """The pipeline config a dataset was built with (``config`` is ``PipelineConfig.to_dict()``)."""

    name: str
    hash: str
    config: Mapping[str, Any]

    def config_hash(self) -> str:
        """The hash ``config`` must have (the same rule as ``PipelineConfig.config_hash``)."""
        return _sha256({k: v for k, v in self.config.items() if k != "name"})


@dataclasses.dataclass(frozen=True)
class ShardInfo:
    """One shard as the manifest lists it.

    Attributes:
        path: relative to the dataset root, ``shards/<name>.arrow``.
        rows: rows in the file.
        bytes: file size.
        sha256: ``sha256:<hex>`` of the file's bytes.
        record_batches: Arrow record batches in the file.
        scenes: scene ids in the file, in row order (each scene's rows are contiguous).
    """

    path: str
    rows: int
    bytes: int
    sha256: str
    record_batches: int
    scenes: tuple[str, ...]

    @classmethod
    def from_dict(cls, d: Any, where: str, index: int = 0) -> ShardInfo:
        """Parse, naming the manifest, the shard record and the field on error."""
        f = _Fields(d, where, f"shards[{index}]")
        return cls(
            path=f.text("path"),
            rows=f.integer("rows"),
            bytes=f.integer("bytes"),
            sha256=f.text("sha256"),
            record_batches=f.integer("record_batches"),
            scenes=f.texts("scenes"),
        )

    def to_dict(self) -> dict[str, Any]:
        """JSON-ready dict."""
        d = dataclasses.asdict(self)
        d["scenes"] = list(self.scenes)
        return d


@dataclasses.dataclass(frozen=True)
class SkippedInput:
    """An input (scene, log window) the build skipped, and why."""

    input: str
    reason: str

    def to_dict(self) -> dict[str, str]:
        """JSON-ready dict."""
        return {"input": self.input, "reason": self.reason}


@dataclasses.dataclass(frozen=True)
class Manifest:
    """A dataset's manifest.

    Attributes:
        schema: shard schema name, version, fingerprint.
        build_fingerprint: hash of schema fingerprint, pipeline hash, source description and code version (the
            build's cache key: an unchanged rebuild is skipped).
        dataset_id: :meth:`compute_id`, what a consumer pins (``validate --expect-id``).
        pipeline: the pipeline config.
        source: the source's description (kind, inputs and their fingerprints).
        code_version: goalnet version that built it.
        created_by: tool and library versions.
        created_at: UTC build time (not part of any hash).
        rows: total rows.
        shards: the shards, in order.
        statistics: ``BuildStats.summary()`` of all rows (see :mod:`goalnet_data.pipeline.stats`).
        skipped: skipped inputs with reasons.
        ingest_reports: per-input reports of the source (e.g. MCAP topic coverage).
        files: every file the build wrote, relative to the root (``--overwrite`` removes only these).
    """

    schema: SchemaRef
    build_fingerprint: str
    dataset_id: str
    pipeline: PipelineRef
    source: Mapping[str, Any]
    code_version: str
    created_by: Mapping[str, str]
    created_at: str
    rows: int
    shards: tuple[ShardInfo, ...]
    statistics: Mapping[str, Any]
    skipped: tuple[SkippedInput, ...]
    ingest_reports: Mapping[str, Any]
    files: tuple[str, ...]

    @staticmethod
    def compute_build_fingerprint(schema_fingerprint: str, pipeline_hash: str, source: Any, code: str) -> str:
        """sha256 over the schema fingerprint, pipeline hash, source description and code version."""
        return _sha256({"schema": schema_fingerprint, "pipeline": pipeline_hash, "source": source, "code": code})

    def compute_id(self) -> str:
        """``gds-<hex>``: the dataset id.

        A hash of schema name/version/fingerprint, pipeline hash, source description (input fingerprints), code
        version and the shard list (paths, rows, sha256), so pinning an id pins the bytes too.
        """
        body = {
            "schema": dataclasses.asdict(self.schema),
            "pipeline": self.pipeline.hash,
            "source": self.source,
            "code": self.code_version,
            "shards": [[s.path, s.rows, s.sha256] for s in self.shards],
        }
        return "gds-" + hashlib.sha256(_canonical(body)).hexdigest()[:32]

    @property
    def counters(self) -> Mapping[str, int]:
        """The raw additive statistics counters (``BuildStats.to_dict()``)."""
        raw = self.statistics.get("counters", {})
        return raw if isinstance(raw, dict) else {}

    @property
    def train_eligible_rows(self) -> int:
        """Rows the App. B.1 training selection keeps (``goalnet_data.shards.selection``)."""
        return int(self.counters.get("train_selected_rows", 0))

    @property
    def eval_eligible_rows(self) -> int:
        """Rows the App. B.1 evaluation selection keeps."""
        return int(self.counters.get("eval_selected_rows", 0))

    @property
    def scene_ids(self) -> tuple[str, ...]:
        """Every scene with rows, in shard order."""
        return tuple(s for shard in self.shards for s in shard.scenes)

    @property
    def total_bytes(self) -> int:
        """Sum of the shard sizes."""
        return sum(s.bytes for s in self.shards)

    def to_dict(self) -> dict[str, Any]:
        """The JSON form (what ``manifest.json`` holds)."""
        out: dict[str, Any] = {
            "format": MANIFEST_FORMAT,
            "manifest_version": MANIFEST_VERSION,
            "schema": dataclasses.asdict(self.schema),
            "build_fingerprint": self.build_fingerprint,
            "dataset_id": self.dataset_id,
            "pipeline": {"name": self.pipeline.name, "hash": self.pipeline.hash, "config": dict(self.pipeline.config)},
            "source": dict(self.source),
            "code_version": self.code_version,
            "created_by": dict(self.created_by),
            "created_at": self.created_at,
            "rows": self.rows,
            "shards": [s.to_dict() for s in self.shards],
            "statistics": dict(self.statistics),
            "skipped": [s.to_dict() for s in self.skipped],
            "ingest_reports": dict(self.ingest_reports),
            "files": list(self.files),
        }
        return out

    @property
    def raw(self) -> dict[str, Any]:
        """The JSON form (a fresh dict; editing it changes nothing)."""
        return self.to_dict()

    def to_json(self) -> str:
        """The file's text: sorted keys, 2-space indent; refuses NaN and infinity."""
        return json.dumps(self.to_dict(), indent=2, sort_keys=True, allow_nan=False) + "\n"


def _reject_constant(value: str) -> Any:
    raise ValueError(f"{value} is not valid JSON")


def _parse_json(text: str | bytes, where: str) -> Any:
    try:
        return json.loads(text, parse_constant=_reject_constant)
    except (ValueError, RecursionError) as exc:  # JSONDecodeError and UnicodeDecodeError are ValueErrors
        raise ManifestError(f"{where}: not valid JSON: {str(exc)[:120]}") from None


def parse_manifest(text: str | bytes, where: str) -> Manifest:
    """Parse manifest JSON: format, version, every field's type; schema major version.

    Consistency between fields and with the shards is checked by :mod:`goalnet_data.shards.verify`.

    Raises:
        ManifestError: malformed JSON, a missing field or a field of the wrong type.
        SchemaVersionError: unsupported schema major version.
    """
    raw = _parse_json(text, where)
    if not isinstance(raw, dict) or raw.get("format") != MANIFEST_FORMAT:
        raise ManifestError(f"{where}: not a {MANIFEST_FORMAT} manifest")
    if raw.get("manifest_version") != MANIFEST_VERSION:
        raise ManifestError(
            f"{where}: field manifest_version: {raw.get('manifest_version')!r:.40} is not {MANIFEST_VERSION} "
            "(rebuild the dataset with this goalnet)"
        )
    top = _Fields(raw, where, "manifest")
    sf = _Fields(top.obj("schema"), where, "schema")
    schema = SchemaRef(sf.text("name"), sf.text("version"), sf.text("fingerprint"))
    S.check_version(schema.name, schema.version, where)
    pf = _Fields(top.obj("pipeline"), where, "pipeline")
    pipeline = PipelineRef(pf.text("name"), pf.text("hash"), pf.obj("config"))
    shards = tuple(ShardInfo.from_dict(s, where, i) for i, s in enumerate(top.items("shards")))
    skipped = []
    for i, s in enumerate(top.items("skipped")):
        k = _Fields(s, where, f"skipped[{i}]")
        skipped.append(SkippedInput(k.text("input"), k.text("reason")))
    created_by = top.obj("created_by")
    if not all(isinstance(v, str) for v in created_by.values()):
        raise ManifestError(f"{where}: manifest: field created_by: expected string values")
    statistics = top.obj("statistics")
    counters = statistics.get("counters", {})
    if not isinstance(counters, dict) or not all(
        isinstance(v, int) and not isinstance(v, bool) and 0 <= v < 1 << 63 for v in counters.values()
    ):
        raise ManifestError(f"{where}: statistics: field counters: expected non-negative integers")
    for key, value in statistics.items():
        if isinstance(value, float) and not math.isfinite(value):
            raise ManifestError(f"{where}: statistics: field {key}: not finite")
    return Manifest(
        schema=schema,
        build_fingerprint=top.text("build_fingerprint"),
        dataset_id=top.text("dataset_id"),
        pipeline=pipeline,
        source=top.obj("source"),
        code_version=top.text("code_version"),
        created_by=created_by,
        created_at=top.text("created_at"),
        rows=top.integer("rows"),
        shards=shards,
        statistics=statistics,
        skipped=tuple(skipped),
        ingest_reports=top.obj("ingest_reports"),
        files=top.texts("files"),
    )


def read_manifest(dataset_dir: str | Path) -> Manifest:
    """Read ``<dataset_dir>/manifest.json`` from the local filesystem."""
    path = Path(dataset_dir) / MANIFEST_NAME
    if not path.is_file():
        raise ManifestError(f"{path}: no manifest: not a goalnet dataset (or its build has not finished)")
    size = path.stat().st_size
    if size > MAX_MANIFEST_BYTES:
        raise ManifestError(f"{path}: {size} bytes, more than any manifest ({MAX_MANIFEST_BYTES})")
    with path.open("rb") as fh:
        data = fh.read(MAX_MANIFEST_BYTES + 1)
    return parse_manifest(data, str(path))
