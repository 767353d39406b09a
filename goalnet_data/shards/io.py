"""Atomic file writes and content hashes.

Files are created with the mode ``open()`` would give them (``0o666`` minus the umask), not ``mkstemp``'s
``0o600``, so a dataset is as readable as any other file its user writes.
"""

from __future__ import annotations

import hashlib
import json
import os
import tempfile
from concurrent.futures import Future, ThreadPoolExecutor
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


def current_umask() -> int:
    """The process umask (read without changing it where ``/proc`` allows)."""
    try:
        with open("/proc/self/status") as fh:
            for line in fh:
                if line.startswith("Umask:"):
                    return int(line.split()[1], 8)
    except (OSError, ValueError, IndexError):
        pass
    mask = os.umask(0o022)  # pragma: no cover - not Linux
    os.umask(mask)
    return mask


def make_temp(path: Path) -> tuple[int, Path]:
    """A temporary file beside ``path`` (``.<name>.<random>.tmp``) with the umask's mode; (fd, its path)."""
    fd, tmp = tempfile.mkstemp(prefix=f".{path.name}.", suffix=".tmp", dir=path.parent)
    try:
        os.fchmod(fd, 0o666 & ~current_umask())
    except BaseException:
        os.close(fd)
        Path(tmp).unlink(missing_ok=True)
        raise
    return fd, Path(tmp)


def atomic_write_bytes(path: str | Path, data: bytes) -> None:
    """Write ``data`` to a temporary file beside ``path``, fsync, then rename over ``path``."""
    path = Path(path)
    path.parent.mkdir(parents=True, exist_ok=True)
    fd, tmp = make_temp(path)
    try:
        with os.fdopen(fd, "wb") as fh:
            fh.write(data)
            fh.flush()
            os.fsync(fh.fileno())
        os.replace(tmp, path)
    except BaseException:
        tmp.unlink(missing_ok=True)
        raise


def atomic_write_json(path: str | Path, obj: Any) -> None:
    """Write JSON (sorted keys, 2-space indent) atomically."""
    atomic_write_bytes(path, (json.dumps(obj, indent=2, sort_keys=True, allow_nan=False) + "\n").encode())


class ShardFileWriter:
    """Streams tables into one Arrow IPC file in exact ``batch_rows``-row record batches.

    The last batch may be shorter. Memory stays at one batch plus the table being added; the file is published
    atomically by :meth:`close`. The batch boundaries depend only on the concatenated rows, never on how they
    were added, so identical rows give byte-identical files.

    With ``background``, the compression and writing of the full batches run on one writer thread while the
    caller computes the next rows (zstd releases the GIL): at most one table's batches are in flight, their
    order is kept, and a write error is raised by the next :meth:`add` or by :meth:`close`. Only for a
    process that does not fork while writing (the build uses it when it computes the scenes itself).
    """

    def __init__(
        self, path: str | Path, schema: pa.Schema, batch_rows: int, zstd_level: int, background: bool = False
    ) -> None:
        """Open a temporary file beside ``path``."""
        self.path = Path(path)
        self.path.parent.mkdir(parents=True, exist_ok=True)
        fd, tmp = make_temp(self.path)
        os.close(fd)
        self._tmp = tmp
        self._sink = pa.OSFile(str(tmp), "wb")
        options = pa.ipc.IpcWriteOptions(compression=pa.Codec("zstd", compression_level=zstd_level))
        self._writer = pa.ipc.new_file(self._sink, schema, options=options)
        self._schema = schema
        self._batch_rows = batch_rows
        self._buffer: list[pa.Table] = []
        self._buffered = 0
        self._pool = ThreadPoolExecutor(1, thread_name_prefix="shard-writer") if background else None
        self._pending: Future[None] | None = None
        self.rows = 0
        self.batches = 0

    def add(self, table: pa.Table) -> None:
        """Append rows; full batches are compressed and written right away (or handed to the writer thread)."""
        if table.num_rows == 0:
            return
        self._buffer.append(table)
        self._buffered += table.num_rows
        self.rows += table.num_rows
        if self._buffered >= self._batch_rows:
            # no combine_chunks of the whole buffer: that copied every buffered row into one fresh allocation (a
            # ladder-map build spent 3.4 s of 9 on first-touch pages for 550 MB); _write makes each batch contiguous,
            # on the writer thread. The file depends only on the sequence of tables added (as before).
            merged = pa.concat_tables(self._buffer)
            full = (merged.num_rows // self._batch_rows) * self._batch_rows
            self._emit([merged.slice(start, self._batch_rows) for start in range(0, full, self._batch_rows)])
            rest = merged.slice(full)
            self._buffer = [rest] if rest.num_rows else []
            self._buffered = rest.num_rows

    def _emit(self, tables: list[pa.Table]) -> None:
        """Write ``tables`` in order: now, or on the writer thread after the previous hand-over is done."""
        if self._pool is None:
            self._write_all(tables)
            return
        self._wait()
        self._pending = self._pool.submit(self._write_all, tables)

    def _wait(self) -> None:
        """Let the writer thread finish its tables; its error (a full disk) is raised here."""
        pending, self._pending = self._pending, None
        if pending is not None:
            pending.result()

    def _write_all(self, tables: list[pa.Table]) -> None:
        for t in tables:
            self._write(t)

    def _write(self, table: pa.Table) -> None:
        for batch in table.combine_chunks().to_batches(max_chunksize=self._batch_rows):
            self._writer.write_batch(batch)
            self.batches += 1

    def close(self) -> int:
        """Write the rest, fsync and rename into place; returns the file size in bytes."""
        if self._buffered:
            self._emit([pa.concat_tables(self._buffer)])
        self._buffer, self._buffered = [], 0
        self._wait()
        self._stop()
        self._writer.close()
        self._sink.close()
        with open(self._tmp, "rb+") as fh:
            os.fsync(fh.fileno())
        os.replace(self._tmp, self.path)
        return self.path.stat().st_size

    def _stop(self) -> None:
        if self._pool is not None:
            self._pool.shutdown(wait=True)
            self._pool = None

    def abort(self) -> None:
        """Drop the temporary file (even when closing it fails, e.g. on a full disk)."""
        try:
            self._wait()
        except Exception:  # the writer thread's error: the file is dropped either way
            pass
        finally:
            self._stop()
        try:
            self._writer.close()
        except (pa.ArrowException, OSError):
            pass
        try:
            self._sink.close()
        except (pa.ArrowException, OSError):
            pass
        finally:
            self._tmp.unlink(missing_ok=True)
