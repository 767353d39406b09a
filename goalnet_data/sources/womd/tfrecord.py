"""TFRecord framing without TensorFlow.

Each record is ``uint64 length, uint32 masked_crc32c(length), data, uint32 masked_crc32c(data)``, little-endian.

:func:`index_file` walks the headers only (length and its CRC checked, the data skipped), so a source can list
its records cheaply; :func:`read_record` reads one record and checks its data CRC. A broken header ends the
walk (the framing after it cannot be trusted): the records before it stay usable, and the broken one is
reported. Lengths are checked against the limit and the file size before anything is read.
"""

from __future__ import annotations

import dataclasses
import struct
from collections.abc import Iterator
from pathlib import Path

from goalnet_data.errors import SourceFormatError
from goalnet_data.sources.womd.crc32c import masked_crc32c

HEADER = 12
FOOTER = 4
DEFAULT_MAX_RECORD_BYTES = 256 << 20
"""Largest record accepted (a WOMD scenario is a few MB)."""


@dataclasses.dataclass(frozen=True)
class RecordRef:
    """Where one record's data lies: byte offset of the data and its length."""

    index: int
    offset: int
    length: int


@dataclasses.dataclass(frozen=True)
class FileIndex:
    """The records of one file, and the framing problem that ended the walk (None: the whole file is sound)."""

    path: str
    size: int
    records: tuple[RecordRef, ...]
    problem: SourceFormatError | None


def index_file(path: str | Path, max_record_bytes: int = DEFAULT_MAX_RECORD_BYTES) -> FileIndex:
    """Walk the framing of a file (see the module docstring)."""
    p = Path(path)
    size = p.stat().st_size
    out: list[RecordRef] = []
    problem: SourceFormatError | None = None
    with p.open("rb") as f:
        pos = 0
        while pos < size:
            k = len(out)
            head = f.read(HEADER)
            if len(head) < HEADER:
                problem = SourceFormatError(str(p), f"{k} (byte {pos})", "length", "truncated header")
                break
            (length,) = struct.unpack("<Q", head[:8])
            (want,) = struct.unpack("<I", head[8:])
            if masked_crc32c(head[:8]) != want:
                problem = SourceFormatError(str(p), f"{k} (byte {pos})", "length crc", "CRC mismatch")
                break
            if length > max_record_bytes:
                problem = SourceFormatError(
                    str(p), f"{k} (byte {pos})", "length", f"{length} bytes, more than {max_record_bytes}"
                )
                break
            end = pos + HEADER + length + FOOTER
            if end > size:
                problem = SourceFormatError(
                    str(p), f"{k} (byte {pos})", "data", f"truncated: {length} bytes announced, file ends"
                )
                break
            out.append(RecordRef(k, pos + HEADER, length))
            pos = end
            f.seek(pos)
    return FileIndex(str(p), size, tuple(out), problem)


def read_record(path: str | Path, ref: RecordRef) -> bytes:
    """The data of one record, its CRC checked.

    Raises:
        SourceFormatError: the file changed under us, or the data CRC does not match.
    """
    p = Path(path)
    with p.open("rb") as f:
        f.seek(ref.offset)
        data = f.read(ref.length)
        tail = f.read(FOOTER)
    where = f"{ref.index} (byte {ref.offset - HEADER})"
    if len(data) != ref.length or len(tail) != FOOTER:
        raise SourceFormatError(str(p), where, "data", "truncated (the file changed since it was indexed)")
    (want,) = struct.unpack("<I", tail)
    if masked_crc32c(data) != want:
        raise SourceFormatError(str(p), where, "data crc", "CRC mismatch")
    return data


def iter_records(path: str | Path, max_record_bytes: int = DEFAULT_MAX_RECORD_BYTES) -> Iterator[bytes]:
    """Every record's data in order; raises the framing problem after the sound records."""
    idx = index_file(path, max_record_bytes)
    for ref in idx.records:
        yield read_record(path, ref)
    if idx.problem is not None:
        raise idx.problem


def frame(data: bytes) -> bytes:
    """One record framed (for writers and tests)."""
    head = struct.pack("<Q", len(data))
    return head + struct.pack("<I", masked_crc32c(head)) + data + struct.pack("<I", masked_crc32c(data))
