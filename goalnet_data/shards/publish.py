"""Datasets at URIs: a build staged in a local directory, then uploaded through ``pyarrow.fs``, manifest last.

``build --out s3://bucket/prefix`` (or any pyarrow filesystem URI) builds into a local staging directory with
every local guarantee (lock, journal, resume), then :func:`publish` uploads it:

1. the remote manifest, if any, decides: same build fingerprint -> nothing to do; another -> refused unless
   ``overwrite``; files under the remote ``shards/`` and ``_build/`` that no goalnet build recorded (the remote
   journal or the old manifest's ``files``) -> refused, listed, never deleted;
2. the remote journal is written (every file about to be uploaded), then the old manifest is removed (the old
   dataset stops existing), then the old build's other files;
3. every file of the staged dataset is uploaded, the manifest last: an interrupted upload is never a visible
   dataset, and running the build again uploads it again.

Endpoint and credentials come from the usual AWS variables (``AWS_ACCESS_KEY_ID``, ``AWS_SECRET_ACCESS_KEY``,
``AWS_DEFAULT_REGION``, ``AWS_ENDPOINT_URL``) or the URI's query (``?endpoint_override=host:port&scheme=http``).
"""

from __future__ import annotations

import hashlib
import json
import logging
import tempfile
from pathlib import Path

import pyarrow as pa
import pyarrow.fs as pafs

from goalnet_data.errors import GoalnetError
from goalnet_data.shards.manifest import (
    BUILD_DIR,
    MANIFEST_NAME,
    MAX_MANIFEST_BYTES,
    SHARD_DIR,
    Manifest,
    ManifestError,
    parse_manifest,
)
from goalnet_data.shards.ownership import JOURNAL_NAME, ForeignFilesError
from goalnet_data.shards.storage import DatasetLocation, UnsafePathError, check_relative

log = logging.getLogger(__name__)

REMOTE_JOURNAL = f"{BUILD_DIR}/{JOURNAL_NAME}"
UPLOAD_BLOCK = 8 << 20


class PublishError(GoalnetError):
    """Uploading a dataset to its URI failed or was refused."""


def default_stage(uri: str) -> Path:
    """The local staging directory of a URI output (stable, so a rerun resumes the local build)."""
    digest = hashlib.sha256(uri.split("?")[0].encode()).hexdigest()[:16]
    return Path(tempfile.gettempdir()) / "goalnet-stage" / digest


def remote_manifest(location: DatasetLocation) -> Manifest | None:
    """The dataset's manifest at the URI, or None when there is none.

    Raises:
        ManifestError: a manifest that cannot be parsed.
        PublishError: the filesystem cannot be reached.
    """
    path = location.join(MANIFEST_NAME)
    try:
        data = location.read_bytes(path, MAX_MANIFEST_BYTES)
    except FileNotFoundError:
        return None
    except (OSError, pa.ArrowException) as exc:
        raise PublishError(f"{location.uri}: cannot read {path}: {exc}") from None
    return parse_manifest(data, path)


def _listing(location: DatasetLocation) -> list[str]:
    """Relative paths of the files under the remote ``shards/`` and ``_build/``."""
    out: list[str] = []
    for sub in (SHARD_DIR, BUILD_DIR):
        selector = pafs.FileSelector(location.join(sub), allow_not_found=True, recursive=True)
        for info in location.filesystem.get_file_info(selector):
            if info.type == pafs.FileType.File:
                out.append(info.path[len(location.root) + 1 :] if location.root else info.path)
    return sorted(out)


def _remote_journal(location: DatasetLocation) -> set[str]:
    try:
        text = location.read_bytes(location.join(REMOTE_JOURNAL), 64 << 20).decode(errors="replace")
    except (FileNotFoundError, OSError, pa.ArrowException, GoalnetError):
        return set()
    names: set[str] = set()
    for line in text.splitlines():
        try:
            rel = json.loads(line)
            if isinstance(rel, str):
                check_relative(rel, REMOTE_JOURNAL)
                names.add(rel)
        except (ValueError, RecursionError, UnsafePathError):
            continue
    return names


def _upload(location: DatasetLocation, local: Path, rel: str) -> None:
    path = location.resolve(rel, location.uri)
    parent = path.rsplit("/", 1)[0]
    location.filesystem.create_dir(parent, recursive=True)
    with local.open("rb") as src, location.filesystem.open_output_stream(path) as dst:
        while block := src.read(UPLOAD_BLOCK):
            dst.write(block)


def _write_bytes(location: DatasetLocation, rel: str, data: bytes) -> None:
    path = location.join(rel)
    location.filesystem.create_dir(path.rsplit("/", 1)[0], recursive=True)
    with location.filesystem.open_output_stream(path) as dst:
        dst.write(data)


def publish(stage: Path, location: DatasetLocation, overwrite: bool) -> Manifest:
    """Upload the staged dataset in ``stage`` to ``location`` (see the module docstring); returns its manifest.

    Raises:
        BuildRefusedError-like :class:`PublishError`: another dataset is there and ``overwrite`` is False.
        ForeignFilesError: files no goalnet build recorded are under the remote ``shards/`` or ``_build/``.
        PublishError: an upload failed (the remote dataset is not visible; rerun the build).
    """
    staged = parse_manifest((stage / MANIFEST_NAME).read_bytes(), str(stage / MANIFEST_NAME))
    try:
        existing = remote_manifest(location)
    except ManifestError:
        if not overwrite:
            raise
        existing = None
    if existing is not None and existing.build_fingerprint == staged.build_fingerprint and not overwrite:
        return existing
    if existing is not None and not overwrite:
        raise PublishError(
            f"{location.uri}: holds a dataset built with another config or input (build "
            f"{existing.build_fingerprint[:19]}, this one {staged.build_fingerprint[:19]}); pass --overwrite"
        )
    try:
        known = _remote_journal(location) | set(existing.files if existing else ()) | {REMOTE_JOURNAL}
        foreign = [rel for rel in _listing(location) if rel not in known]
        if foreign:
            raise ForeignFilesError(
                f"{location.uri}: holds files goalnet did not write ({', '.join(foreign[:5])}); move them or choose "
                "another --out (--overwrite never deletes them)"
            )
        new_files = list(staged.files)
        journal = sorted(known | set(new_files) - {REMOTE_JOURNAL})
        _write_bytes(location, REMOTE_JOURNAL, "".join(json.dumps(r) + "\n" for r in journal).encode())
        fs = location.filesystem
        if existing is not None:
            fs.delete_file(location.join(MANIFEST_NAME))  # first: the old dataset stops existing
            for rel in existing.files:
                if rel not in new_files:
                    try:
                        fs.delete_file(location.resolve(rel, location.uri))
                    except (FileNotFoundError, UnsafePathError):
                        continue
        for rel in new_files:
            _upload(location, stage / rel, rel)
        _upload(location, stage / MANIFEST_NAME, MANIFEST_NAME)  # last: the commit point
    except (OSError, pa.ArrowException) as exc:
        raise PublishError(
            f"{location.uri}: upload failed ({exc}); the dataset is not visible there, run the build again"
        ) from None
    log.info("published %s (%d files)", location.uri, len(staged.files) + 1)
    return staged
