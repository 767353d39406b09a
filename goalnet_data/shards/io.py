"""Atomic file writes and content hashes."""

from __future__ import annotations

import hashlib
import json
import os
import tempfile
from pathlib import Path
from typing import Any

import pyarrow as pa


def sha256_file(path: str | Path, chunk: int = 1 << 20) -> str:
    """``sha256:<hex>`` of a file's bytes."""
    h = hashlib.sha256()
    with open(path, "rb") as fh:
        while block := fh.read(chunk):
            h.update(block)
    return "sha256:" + h.hexdigest()


def atomic_write_bytes(path: str | Path, data: bytes) -> None:
    """Write ``data`` to a temporary file beside ``path``, fsync, then rename over ``path``."""
    path = Path(path)
    path.parent.mkdir(parents=True, exist_ok=True)
    fd, tmp = tempfile.mkstemp(prefix=f".{path.name}.", suffix=".tmp", dir=path.parent)
    try:
        with os.fdopen(fd, "wb") as fh:
            fh.write(data)
            fh.flush()
            os.fsync(fh.fileno())
        os.replace(tmp, path)
    except BaseException:
        Path(tmp).unlink(missing_ok=True)
        raise


def atomic_write_json(path: str | Path, obj: Any) -> None:
    """Write JSON (sorted keys, 2-space indent) atomically."""
    atomic_write_bytes(path, (json.dumps(obj, indent=2, sort_keys=True) + "\n").encode())


def write_ipc(path: str | Path, table: pa.Table, batch_rows: int, zstd_level: int) -> tuple[int, int]:
    """Write ``table`` as an Arrow IPC file (zstd buffers, ``batch_rows``-row record batches), atomically.

    Identical tables give byte-identical files.

    Returns:
        ``(bytes, record_batches)``.
    """
    options = pa.ipc.IpcWriteOptions(compression=pa.Codec("zstd", compression_level=zstd_level))
    sink = pa.BufferOutputStream()
    batches = table.to_batches(max_chunksize=batch_rows) if table.num_rows else []
    with pa.ipc.new_file(sink, table.schema, options=options) as writer:
        for b in batches:
            writer.write_batch(b)
    buf = sink.getvalue()
    atomic_write_bytes(path, buf.to_pybytes())
    return buf.size, len(batches)
