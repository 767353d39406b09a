"""What an MCAP log holds, without decoding messages: channels and their roles under the contract, metadata.

Also the mapping of reader failures (bad magic, truncation, CRC mismatch, corrupt chunks) to one-line
:class:`~goalnet_data.errors.SourceFormatError` messages.
"""

from __future__ import annotations

import dataclasses
import io
import os
import struct
import zlib
from collections import Counter
from collections.abc import Iterator
from pathlib import Path
from typing import Any

from goalnet_data.errors import InputLimitError, SourceFormatError
from goalnet_data.limits import DEFAULT_LIMITS, InputLimits
from goalnet_data.sources.mcap import contract as C


@dataclasses.dataclass(frozen=True)
class ChannelInfo:
    """One channel of a log.

    Attributes:
        topic: channel topic.
        schema_name: schema name ("" for schemaless channels).
        schema_encoding: schema encoding (protobuf, jsonschema, ros1msg, ros2msg, ...; "" if none).
        message_encoding: message encoding (protobuf, json, ros1, cdr, ...).
        messages: message count (from the summary statistics, or counted while reading).
    """

    topic: str
    schema_name: str
    schema_encoding: str
    message_encoding: str
    messages: int

    def label(self) -> str:
        """``/topic (schema, schema_encoding/message_encoding, N msgs)``."""
        enc = f"{self.schema_encoding or '-'}/{self.message_encoding or '-'}"
        return f"{self.topic} ({self.schema_name or 'no schema'}, {enc}, {self.messages} msgs)"

    def to_dict(self) -> dict[str, Any]:
        """JSON-ready."""
        return dataclasses.asdict(self)


class Role:
    """What a channel is used for (string constants, stored in reports)."""

    OBJECTS = "objects"
    TF = "tf"
    LANE_MAP = "lane_map"
    LIGHT_STATES = "light_states"


def channel_role(ch: ChannelInfo, objects_topic: str) -> tuple[str | None, str]:
    """The role of a channel under the contract, or ``(None, reason it is skipped)``."""
    name, senc, menc = ch.schema_name, ch.schema_encoding, ch.message_encoding
    proto = senc == "protobuf" and menc == "protobuf"
    if name == C.SCENE_UPDATE_SCHEMA:
        if not proto:
            return None, f"{name} in encoding {senc or '-'}/{menc}: only protobuf is read"
        if ch.topic != objects_topic:
            return None, f"{name} on another topic than the objects topic {objects_topic}"
        return Role.OBJECTS, ""
    if name in (C.FRAME_TRANSFORM_SCHEMA, C.FRAME_TRANSFORMS_SCHEMA):
        return (Role.TF, "") if proto else (None, f"{name} in encoding {senc or '-'}/{menc}: only protobuf is read")
    if name in (C.LANE_MAP_SCHEMA, C.TRAFFIC_LIGHT_STATES_SCHEMA):
        if menc != "json":
            return None, f"{name} in message encoding {menc}: only json is read"
        return (Role.LANE_MAP if name == C.LANE_MAP_SCHEMA else Role.LIGHT_STATES), ""
    if menc in ("ros1", "cdr") or senc in ("ros1msg", "ros2msg", "ros2idl", "omgidl"):
        return None, f"encoding {senc or '-'}/{menc} (ROS) is not part of the contract"
    return None, "not part of the input contract"


@dataclasses.dataclass(frozen=True)
class LogProbe:
    """What a log holds, without decoding messages (cheap to pickle).

    Attributes:
        path: the file.
        has_index: the file has a summary with chunk indexes.
        channels: every channel.
        metadata: metadata records, name -> key/value pairs.
        start_ns: first message log time (0 when there are no messages).
        end_ns: last message log time.
        library: the writer library named in the header.
    """

    path: str
    has_index: bool
    channels: tuple[ChannelInfo, ...]
    metadata: tuple[tuple[str, tuple[tuple[str, str], ...]], ...]
    start_ns: int
    end_ns: int
    library: str

    def metadata_record(self, name: str) -> dict[str, str] | None:
        """The first metadata record called ``name``."""
        for n, kv in self.metadata:
            if n == name:
                return dict(kv)
        return None


_READ_ERRORS: tuple[type[BaseException], ...] = (struct.error, zlib.error, EOFError, ValueError, KeyError, IndexError)


def mcap_errors() -> tuple[type[BaseException], ...]:
    """Exception types the mcap library and its decompressors raise on bad files."""
    from mcap.exceptions import McapError

    extra: list[type[BaseException]] = [McapError]
    try:
        import zstandard

        extra.append(zstandard.ZstdError)
    except ImportError:  # pragma: no cover - zstandard comes with mcap
        pass
    try:
        import lz4.frame  # type: ignore[import-untyped]

        extra.append(RuntimeError)  # lz4.frame raises RuntimeError on corrupt frames
        del lz4
    except ImportError:  # pragma: no cover
        pass
    return (*extra, *_READ_ERRORS)


def format_error(path: str, where: str, exc: BaseException) -> SourceFormatError:
    """A one-line :class:`SourceFormatError` for a reader failure ``exc`` at ``where`` in ``path``."""
    from mcap.exceptions import EndOfFile, InvalidMagic

    if isinstance(exc, InvalidMagic):
        problem = "not an MCAP file (bad magic bytes)"
    elif isinstance(exc, EndOfFile | EOFError | struct.error):
        problem = "file is truncated (unexpected end of file)"
    elif type(exc).__name__ == "CRCValidationError":
        problem = f"CRC mismatch, the file is corrupt ({exc})"
    else:
        problem = f"corrupt or unreadable MCAP ({type(exc).__name__}: {exc})"
    return SourceFormatError(path, where, "mcap", problem)


class BoundedLog(io.BufferedReader):
    """A log file that refuses, before allocating, a read or seek its size cannot satisfy.

    The mcap library trusts the length fields it reads: a record length of 2**40 asked for a 1 TiB buffer
    (MemoryError) and 2**63 overflowed. Every read here is checked against the bytes left in the file and
    :attr:`InputLimits.max_record_bytes`, every absolute seek against the file size; a violation is an
    :class:`~goalnet_data.errors.InputLimitError` naming the file and offset.
    """

    def __init__(self, raw: io.FileIO, path: str, limits: InputLimits = DEFAULT_LIMITS) -> None:
        """Wrap ``raw`` (an open file) read from ``path``."""
        super().__init__(raw)
        self.path = path
        self.limits = limits
        self.size = os.fstat(raw.fileno()).st_size

    def read(self, size: int | None = -1, /) -> bytes:
        """``read(size)``, refused when ``size`` runs past the end of the file or over the record limit."""
        if size is not None and size > 0:
            at = self.tell()
            if size > self.size - at or size > self.limits.max_record_bytes:
                raise InputLimitError(
                    self.path, f"record at byte {at}", "length",
                    f"asks for {size} bytes but {max(self.size - at, 0)} are left in the file "
                    f"(limit {self.limits.max_record_bytes}): truncated or corrupt",
                )  # fmt: skip
        return super().read(size)

    def seek(self, offset: int, whence: int = io.SEEK_SET, /) -> int:
        """``seek``, refused when the target lies outside the file."""
        base = {io.SEEK_SET: 0, io.SEEK_CUR: self.tell(), io.SEEK_END: self.size}.get(whence, 0)
        if not 0 <= base + offset <= self.size:
            raise InputLimitError(
                self.path, "index", "offset", f"points at byte {base + offset}, outside the {self.size}-byte file"
            )
        return super().seek(offset, whence)


def open_log(path: str, limits: InputLimits = DEFAULT_LIMITS) -> BoundedLog:
    """Open ``path`` for bounded reading; a missing or unreadable file is a :class:`SourceFormatError`."""
    try:
        return BoundedLog(io.FileIO(path, "rb"), path, limits)
    except OSError as exc:
        raise SourceFormatError(path, "file", "path", f"cannot open: {exc.strerror}") from exc


def decompressed_records(path: str, chunk: Any, limits: InputLimits = DEFAULT_LIMITS) -> list[Any]:
    """The records of one chunk, its size checked before it is decompressed (CRC checked after).

    ``mcap.stream_reader.breakup_chunk`` trusts the chunk's ``uncompressed_size`` and the frame's own content
    size; both are bounded here by :attr:`InputLimits.max_chunk_uncompressed_bytes`, and lz4 frames that do not
    state their size are decompressed with that bound.

    Raises:
        InputLimitError: the chunk would decompress to more than the limit.
    """
    from mcap.stream_reader import breakup_chunk

    cap = limits.max_chunk_uncompressed_bytes
    where = f"chunk starting at log_time {chunk.message_start_time}"

    def too_big(n: int) -> InputLimitError:
        return InputLimitError(path, where, "uncompressed_size", f"{n} bytes exceeds the limit {cap}")

    if chunk.uncompressed_size > cap:
        raise too_big(chunk.uncompressed_size)
    if chunk.compression == "zstd":
        import zstandard

        stated = zstandard.frame_content_size(chunk.data)
        if stated > cap:
            raise too_big(stated)
        data = zstandard.decompress(chunk.data, max_output_size=max(chunk.uncompressed_size, 1))
    elif chunk.compression == "lz4":
        import lz4.frame

        out = lz4.frame.LZ4FrameDecompressor().decompress(chunk.data, max_length=cap + 1)
        if len(out) > cap:
            raise too_big(len(out))
        data = out
    else:
        data = chunk.data
    return list(breakup_chunk(dataclasses.replace(chunk, compression="", data=data), validate_crc=True))


def _summary(path: str, fh: BoundedLog) -> Any:
    """The summary of a seekable file, or None when it has none (or a broken one: read linearly then)."""
    from mcap.exceptions import InvalidMagic
    from mcap.reader import SeekingReader

    try:
        reader = SeekingReader(fh, validate_crcs=True, record_size_limit=fh.limits.max_record_bytes)
    except InputLimitError:
        raise
    except InvalidMagic as exc:
        raise format_error(path, "header", exc) from exc
    except mcap_errors() as exc:
        raise format_error(path, "header", exc) from exc
    fallback: tuple[type[BaseException], ...] = (InputLimitError, *mcap_errors())
    try:
        return reader.get_summary()
    except fallback:
        fh.seek(0)
        return None  # no footer, or a broken summary (truncated or streamed): the linear reader says what is wrong


def linear_records(path: str, fh: BoundedLog) -> Iterator[Any]:
    """Every record of the file from its start, chunks broken up one at a time (bounded), CRCs checked."""
    from mcap.records import Chunk
    from mcap.stream_reader import StreamReader

    fh.seek(0)
    reader = StreamReader(fh, skip_magic=False, emit_chunks=True, validate_crcs=True, record_size_limit=None)
    for rec in reader.records:
        if isinstance(rec, Chunk):
            yield from decompressed_records(path, rec, fh.limits)
        else:
            yield rec


def probe_log(path: str | Path) -> LogProbe:
    """List the channels, metadata and time range of a log.

    Uses the summary when the file has one; otherwise reads the file linearly (records only, no decoding).

    Raises:
        SourceFormatError: not an MCAP file, truncated or corrupt.
    """
    from mcap.records import Channel, Header, Message, Metadata, Schema

    p = str(path)
    with open_log(p) as fh:
        summary = _summary(p, fh)
        if summary is not None and summary.statistics is not None and summary.chunk_indexes:
            counts = summary.statistics.channel_message_counts
            chans = tuple(_info(c, summary.schemas.get(c.schema_id), counts.get(c.id, 0)) for c in _sorted(summary))
            metadata = _metadata_seeking(p, fh, summary)
            from mcap.reader import SeekingReader

            fh.seek(0)
            try:
                library = SeekingReader(fh, record_size_limit=fh.limits.max_record_bytes).get_header().library
            except mcap_errors() as exc:
                raise format_error(p, "header", exc) from exc
            st = summary.statistics
            lo, hi = fh.limits.min_timestamp_us * 1000, fh.limits.max_timestamp_us * 1000
            for name in ("message_start_time", "message_end_time"):
                if not lo <= int(getattr(st, name)) <= hi:
                    raise InputLimitError(p, "statistics", name, f"{getattr(st, name)} ns outside [{lo}, {hi}]")
            return LogProbe(p, True, chans, metadata, int(st.message_start_time), int(st.message_end_time), library)
        schemas: dict[int, Any] = {}
        channels: dict[int, Any] = {}
        counts2: Counter[int] = Counter()
        meta: list[tuple[str, tuple[tuple[str, str], ...]]] = []
        start, end, library = 0, 0, ""
        n = 0
        try:
            for rec in linear_records(p, fh):
                if isinstance(rec, Message):
                    counts2[rec.channel_id] += 1
                    start = rec.log_time if n == 0 else min(start, rec.log_time)
                    end = max(end, rec.log_time)
                    n += 1
                elif isinstance(rec, Schema):
                    schemas[rec.id] = rec
                elif isinstance(rec, Channel):
                    channels[rec.id] = rec
                elif isinstance(rec, Metadata):
                    meta.append((rec.name, tuple(sorted(rec.metadata.items()))))
                elif isinstance(rec, Header):
                    library = rec.library
        except mcap_errors() as exc:
            raise format_error(p, f"record after message {n}", exc) from exc
        chans = tuple(_info(channels[k], schemas.get(channels[k].schema_id), counts2[k]) for k in sorted(channels))
        return LogProbe(p, False, chans, tuple(meta), start, end, library)


def _sorted(summary: Any) -> list[Any]:
    return [summary.channels[k] for k in sorted(summary.channels)]


def _info(channel: Any, schema: Any, count: int) -> ChannelInfo:
    return ChannelInfo(
        channel.topic,
        schema.name if schema is not None else "",
        schema.encoding if schema is not None else "",
        channel.message_encoding,
        int(count),
    )


Pairs = tuple[tuple[str, str], ...]


def _metadata_seeking(path: str, fh: BoundedLog, summary: Any) -> tuple[tuple[str, Pairs], ...]:
    from mcap.records import Metadata

    out: list[tuple[str, Pairs]] = []
    try:
        for idx in summary.metadata_indexes:
            fh.seek(idx.offset + 1 + 8)
            from mcap.data_stream import ReadDataStream

            rec = Metadata.read(ReadDataStream(fh))
            out.append((rec.name, tuple(sorted(rec.metadata.items()))))
    except mcap_errors() as exc:
        raise format_error(path, "metadata", exc) from exc
    return tuple(out)
