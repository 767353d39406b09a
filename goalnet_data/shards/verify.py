"""Verify on read: every shard against its manifest entry, and the manifest against itself and the shards.

Checked per shard (before any of its rows are used; every shard path first, so nothing outside the root is
ever opened): the path stays inside the root, size, sha256 of the bytes,
schema metadata (name, major version, fingerprint, columns), record batches, rows, scene ids (in order, each
scene's rows contiguous) and the row-derived statistics counters. Checked per manifest: total rows, no
duplicate shard paths or scenes, the dataset id, build fingerprint and pipeline hash recompute, every shard is
among the build's files, and the statistics equal the sum over the shards. A problem is one line naming the
shard (or ``manifest.json``) and the field.

A shard that passed is remembered for this process (keyed by path, size, mtime and expected hash), so a trainer,
its validation stream and forked DataLoader workers hash each file once.
"""

from __future__ import annotations

import hashlib
import threading
from collections import Counter
from collections.abc import Iterator
from dataclasses import dataclass
from typing import TYPE_CHECKING

import pyarrow as pa

from goalnet_data.errors import GoalnetError, SchemaVersionError
from goalnet_data.pipeline.stats import ROW_COLUMNS, ROW_COUNTERS, BuildStats
from goalnet_data.shards import schema as S
from goalnet_data.shards.manifest import MANIFEST_NAME, SHARD_DIR, Manifest, ShardInfo
from goalnet_data.shards.storage import DatasetLocation, UnsafePathError, check_relative

if TYPE_CHECKING:
    from goalnet_data.shards.dataset import ShardDataset

HASH_BLOCK = 1 << 20
BUFFER_LIMIT = 256 << 20
"""Shards up to this size are read once into memory for verification; larger ones are read twice, streaming."""


class DatasetIntegrityError(GoalnetError):
    """A shard or the manifest does not match what the manifest says."""


@dataclass(frozen=True)
class ShardCheck:
    """What one shard holds, as read back (row-derived statistics counters)."""

    counters: dict[str, int]


_VERIFIED: dict[tuple[str, str, int, int, str], ShardCheck] = {}
_LOCK = threading.Lock()


def _problem(where: str, field: str, message: str) -> str:
    return f"{where}: field {field}: {message}"


def shard_path(location: DatasetLocation, shard: ShardInfo, index: int) -> str:
    """The shard's full path; it must be ``shards/<name>.arrow`` strictly inside the root."""
    where = f"{location.uri}/{MANIFEST_NAME}: shards[{index}]"
    parts = check_relative(shard.path, where)
    if len(parts) != 2 or parts[0] != SHARD_DIR or not parts[1].endswith(".arrow"):
        raise UnsafePathError(f"{where}: path {shard.path!r}: shards are {SHARD_DIR}/<name>.arrow")
    return location.resolve(shard.path, where)


READ_BACK_ROWS = 8192
"""Rows of the read-back's few small columns counted together (whole record batches)."""


def _sha256(location: DatasetLocation, path: str) -> str:
    h = hashlib.sha256()
    with location.filesystem.open_input_stream(path) as fh:
        while block := fh.read(HASH_BLOCK):
            h.update(block)
    return "sha256:" + h.hexdigest()


def scene_runs(values: list[str]) -> list[str]:
    """Consecutive distinct values in order (the scene ids of rows that keep a scene together)."""
    out: list[str] = []
    for v in values:
        if not out or out[-1] != v:
            out.append(v)
    return out


def check_shard(ds: ShardDataset, index: int) -> tuple[list[str], ShardCheck | None]:
    """Every per-shard check (see the module docstring); returns (problems, what it holds when it passed)."""
    shard = ds.shards[index]
    loc = ds.location
    try:
        path = shard_path(loc, shard, index)
    except UnsafePathError as exc:
        return [str(exc)], None
    size = loc.file_size(path)
    if size is None:
        return [_problem(path, "path", "missing (listed in the manifest)")], None
    if size != shard.bytes:
        return [_problem(path, "bytes", f"{size} bytes, the manifest says {shard.bytes} (truncated or replaced)")], None
    key = (loc.filesystem.type_name, path, size, loc.mtime_ns(path), shard.sha256)
    with _LOCK:
        known = _VERIFIED.get(key)
    if known is not None:
        return [], known
    data: pa.Buffer | None = None
    if size <= BUFFER_LIMIT:  # one read for the hash and the read-back (one GET on an object store)
        with loc.filesystem.open_input_stream(path) as fh:
            data = fh.read_buffer(size + 1)
        digest = "sha256:" + hashlib.sha256(memoryview(data)).hexdigest()
    else:
        digest = _sha256(loc, path)
    if digest != shard.sha256:
        return [
            _problem(path, "sha256", f"{digest[:23]}... does not match the manifest's {shard.sha256[:23]}...")
        ], None
    problems: list[str] = []
    try:
        counters, batches, rows, scenes = _read_back(ds, path, data)
    except (GoalnetError, pa.ArrowException, OSError, ValueError, KeyError) as exc:
        return [f"{path}: cannot be read: {exc}"], None
    if batches != shard.record_batches:
        problems.append(
            _problem(path, "record_batches", f"{batches} in the file, the manifest says {shard.record_batches}")
        )
    if rows != shard.rows:
        problems.append(_problem(path, "rows", f"{rows} in the file, the manifest says {shard.rows}"))
    runs = scene_runs(scenes)
    if len(set(runs)) != len(runs):
        problems.append(_problem(path, "scenes", "a scene's rows are not contiguous"))
    elif tuple(runs) != shard.scenes:
        problems.append(
            _problem(path, "scenes", f"the file holds {runs[:3]}..., the manifest lists {list(shard.scenes[:3])}...")
        )
    if problems:
        return problems, None
    check = ShardCheck(counters)
    with _LOCK:
        _VERIFIED[key] = check
    return [], check


def _read_back(ds: ShardDataset, path: str, data: pa.Buffer | None) -> tuple[dict[str, int], int, int, list[str]]:
    """(row counters, record batches, rows, scene id per row) from the few small columns the checks need."""
    source = pa.BufferReader(data) if data is not None else ds.location.filesystem.open_input_file(path)
    with source as fh:
        reader = pa.ipc.open_file(fh)
        check_schema(reader.schema, ds.manifest, path)
        names = reader.schema.names
        wanted = [names.index(c) for c in ("scene_id", *ROW_COLUMNS)]
        reader = pa.ipc.open_file(fh, options=pa.ipc.IpcReadOptions(included_fields=wanted))
        stats = BuildStats()
        rows = 0
        scenes: list[str] = []
        group: list[pa.RecordBatch] = []
        grouped = 0
        for b in range(reader.num_record_batches):
            batch = reader.get_batch(b)
            batch.validate(full=True)
            rows += batch.num_rows
            group.append(batch)
            grouped += batch.num_rows
            if grouped >= READ_BACK_ROWS or b == reader.num_record_batches - 1:  # counters are additive
                table = pa.Table.from_batches(group)
                stats.add_rows(table)
                scenes.extend(scene_runs(table.column("scene_id").to_pylist()))
                group, grouped = [], 0
        return stats.row_counters(), reader.num_record_batches, rows, scene_runs(scenes)


def check_schema(schema: pa.Schema, manifest: Manifest, path: str) -> None:
    """A shard's schema metadata and columns against the manifest (and this code, same version).

    Raises:
        SchemaVersionError: another schema name, major version or fingerprint, or other columns.
    """
    meta = S.read_metadata(schema, path)
    if meta.get("fingerprint") != manifest.schema.fingerprint:
        raise SchemaVersionError(
            f"{path}: field schema.fingerprint: {str(meta.get('fingerprint'))[:23]}... is not the manifest's "
            f"{manifest.schema.fingerprint[:23]}..."
        )
    if manifest.schema.version == S.SCHEMA_VERSION:
        expected = S.arrow_schema().remove_metadata()
        if not schema.remove_metadata().equals(expected, check_metadata=False):
            raise SchemaVersionError(f"{path}: field schema: columns differ from {S.SCHEMA_NAME} {S.SCHEMA_VERSION}")
    missing = [c for c in ("scene_id", *ROW_COLUMNS) if c not in schema.names]
    if missing:
        raise SchemaVersionError(f"{path}: field schema: columns {missing} missing")


def check_manifest(manifest: Manifest, where: str) -> list[str]:
    """Consistency of the manifest's own fields (no I/O)."""
    problems: list[str] = []
    paths = [s.path for s in manifest.shards]
    dupes = sorted(p for p, n in Counter(paths).items() if n > 1)
    if dupes:
        problems.append(_problem(where, "shards", f"duplicate entries {dupes[:3]}"))
    scenes = manifest.scene_ids
    dup_scenes = sorted(s for s, n in Counter(scenes).items() if n > 1)
    if dup_scenes:
        problems.append(_problem(where, "shards[].scenes", f"scenes listed twice {dup_scenes[:3]}"))
    total = sum(s.rows for s in manifest.shards)
    if manifest.rows != total:
        problems.append(_problem(where, "rows", f"{manifest.rows}, the shards' rows add up to {total}"))
    files = set(manifest.files)
    for rel in manifest.files:
        try:
            check_relative(rel, where)
        except UnsafePathError as exc:
            problems.append(_problem(where, "files", str(exc).split(": ", 1)[-1]))
            break
    missing = [p for p in paths if p not in files]
    if missing:
        problems.append(_problem(where, "files", f"does not list the shards {missing[:3]}"))
    if manifest.pipeline.hash != manifest.pipeline.config_hash():
        problems.append(_problem(where, "pipeline.hash", "does not match pipeline.config"))
    fingerprint = Manifest.compute_build_fingerprint(
        manifest.schema.fingerprint, manifest.pipeline.hash, manifest.source, manifest.code_version
    )
    if manifest.build_fingerprint != fingerprint:
        problems.append(_problem(where, "build_fingerprint", "does not match schema, pipeline, source and code"))
    if manifest.dataset_id != manifest.compute_id():
        problems.append(_problem(where, "dataset_id", f"{manifest.dataset_id!r:.40} does not match the manifest"))
    expected = BuildStats.from_dict(dict(manifest.counters)).summary()
    for key, value in expected.items():
        if manifest.statistics.get(key) != value:
            problems.append(_problem(where, f"statistics.{key}", "does not match statistics.counters"))
            break
    if manifest.counters.get("rows") != manifest.rows:
        problems.append(_problem(where, "statistics.counters.rows", f"is not the manifest's rows {manifest.rows}"))
    return problems


def check_totals(manifest: Manifest, checks: list[ShardCheck], where: str) -> list[str]:
    """The manifest's row-derived statistics against the sum over the shards."""
    total = {k: 0 for k in ROW_COUNTERS}
    for c in checks:
        for k in ROW_COUNTERS:
            total[k] += c.counters.get(k, 0)
    return [
        _problem(where, f"statistics.counters.{k}", f"{manifest.counters.get(k)}, the shards hold {v}")
        for k, v in total.items()
        if manifest.counters.get(k) != v
    ]


def iter_problems(ds: ShardDataset) -> Iterator[str]:
    """Every problem of a dataset: shard paths (no I/O), each shard, the manifest's own fields, the totals.

    The order puts the most specific message first: a shard with a wrong hash is reported as that shard's
    ``sha256`` rather than as the dataset id it no longer matches.
    """
    where = ds.location.join(MANIFEST_NAME)
    unsafe = []
    for i, shard in enumerate(ds.shards):
        try:
            shard_path(ds.location, shard, i)
        except UnsafePathError as exc:
            unsafe.append(str(exc))
    yield from unsafe
    checks: list[ShardCheck] = []
    for i in range(len(ds.shards)):
        if unsafe:
            break
        problems, check = check_shard(ds, i)
        yield from problems
        if check is not None:
            checks.append(check)
    yield from check_manifest(ds.manifest, where)
    if len(checks) == len(ds.shards):
        yield from check_totals(ds.manifest, checks, where)


def verify_dataset(ds: ShardDataset) -> None:
    """Raise on the first problem (see :func:`iter_problems`).

    Raises:
        DatasetIntegrityError: one line naming the shard or manifest and the field.
        UnsafePathError: a shard path outside the root.
        SchemaVersionError: a shard of another schema.
    """
    for problem in iter_problems(ds):
        raise DatasetIntegrityError(problem)
