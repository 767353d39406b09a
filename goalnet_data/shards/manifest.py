"""``manifest.json``: the commit point of a dataset. A dataset without a manifest does not exist.

Layout of a dataset directory::

    manifest.json              written last, atomically
    shards/shard-00000.arrow   Arrow IPC files, zstd, immutable
    shards/shard-00000.json    per-shard sidecar written right after its shard (lets a crashed build resume)
"""

from __future__ import annotations

import dataclasses
import json
from pathlib import Path
from typing import Any

from goalnet_data.errors import GoalnetError
from goalnet_data.shards import schema as S

MANIFEST_NAME = "manifest.json"
MANIFEST_FORMAT = "goalnet-shards"
MANIFEST_VERSION = 1


class ManifestError(GoalnetError):
    """A manifest is missing, malformed or inconsistent."""


@dataclasses.dataclass(frozen=True)
class ShardInfo:
    """One shard as the manifest lists it."""

    path: str
    rows: int
    bytes: int
    sha256: str
    record_batches: int
    scenes: tuple[str, ...]

    @classmethod
    def from_dict(cls, d: dict[str, Any], where: str) -> ShardInfo:
        """Parse, naming the manifest and field on error."""
        try:
            return cls(
                path=str(d["path"]),
                rows=int(d["rows"]),
                bytes=int(d["bytes"]),
                sha256=str(d["sha256"]),
                record_batches=int(d["record_batches"]),
                scenes=tuple(str(s) for s in d["scenes"]),
            )
        except (KeyError, TypeError, ValueError) as exc:
            raise ManifestError(f"{where}: shard record {d!r}: bad or missing field: {exc}") from None

    def to_dict(self) -> dict[str, Any]:
        """JSON-ready dict."""
        d = dataclasses.asdict(self)
        d["scenes"] = list(self.scenes)
        return d


@dataclasses.dataclass(frozen=True)
class Manifest:
    """A parsed manifest; ``raw`` keeps every field (statistics, source, pipeline, ...)."""

    raw: dict[str, Any]
    shards: tuple[ShardInfo, ...]

    @property
    def rows(self) -> int:
        """Total rows."""
        return sum(s.rows for s in self.shards)

    @property
    def build_fingerprint(self) -> str:
        """The build fingerprint."""
        return str(self.raw.get("build_fingerprint", ""))

    @property
    def schema(self) -> dict[str, Any]:
        """Schema name, version, fingerprint."""
        out: dict[str, Any] = self.raw["schema"]
        return out


def parse_manifest(text: str, where: str) -> Manifest:
    """Parse manifest JSON and check its format and schema version.

    Raises:
        ManifestError: malformed JSON or missing fields.
        SchemaVersionError: unsupported schema major version.
    """
    try:
        raw = json.loads(text)
    except json.JSONDecodeError as exc:
        raise ManifestError(f"{where}: not valid JSON: {exc}") from None
    if not isinstance(raw, dict) or raw.get("format") != MANIFEST_FORMAT:
        raise ManifestError(f"{where}: not a {MANIFEST_FORMAT} manifest")
    if raw.get("manifest_version") != MANIFEST_VERSION:
        raise ManifestError(f"{where}: manifest_version {raw.get('manifest_version')} is not {MANIFEST_VERSION}")
    schema = raw.get("schema")
    if not isinstance(schema, dict):
        raise ManifestError(f"{where}: field schema missing")
    S.check_version(str(schema.get("name")), str(schema.get("version")), where)
    shards = raw.get("shards")
    if not isinstance(shards, list):
        raise ManifestError(f"{where}: field shards missing")
    return Manifest(raw, tuple(ShardInfo.from_dict(s, where) for s in shards))


def read_manifest(dataset_dir: str | Path) -> Manifest:
    """Read ``<dataset_dir>/manifest.json`` from the local filesystem."""
    path = Path(dataset_dir) / MANIFEST_NAME
    if not path.is_file():
        raise ManifestError(f"{path}: no manifest: not a goalnet dataset (or its build has not finished)")
    return parse_manifest(path.read_text(), str(path))
