"""Read an MCAP log per the input contract: channels, tracked-object snapshots, transforms, lane map, lights.

Reading goes through the ``mcap`` library. Protobuf messages are decoded with ``mcap-protobuf-support``'s
decoder factory, which builds message classes from the ``FileDescriptorSet`` stored in each schema record:
no generated code, the schemas come from the file itself. JSON channels (``goalnet.*``) are parsed with
:mod:`json`.

- **Files with a summary and chunk indexes** are read through the index (``SeekingReader``): only the chunks
  that hold the wanted channels in the wanted time range are decompressed, one at a time.
- **Files without a summary or index** (streamed recordings, ``use_summary=False`` writers) are read linearly
  record by record (``StreamReader``); chunks are decompressed one at a time.

Either way messages are visited in file order (never sorted in memory), so memory is bounded by one chunk plus
the compact arrays of what is kept. Chunk and data-section CRCs are checked. Compression: zstd, lz4, none.

Channels outside the contract, and contract schemas in another encoding (ROS 1, ROS 2 CDR, flatbuffer, ...),
are skipped and listed in the ingest report; they are never fatal. A file that is not MCAP, truncated or
corrupt raises :class:`~goalnet_data.errors.SourceFormatError` with a one-line message.
"""

from __future__ import annotations

import contextlib
import dataclasses
import json
import logging
from collections.abc import Callable, Iterator
from pathlib import Path
from typing import Any

from goalnet_data.errors import InputLimitError, SourceFormatError
from goalnet_data.limits import DEFAULT_LIMITS, InputLimits, json_depth
from goalnet_data.sources.mcap import contract as C
from goalnet_data.sources.mcap.collect import Collector, Snapshots, Transforms
from goalnet_data.sources.mcap.probe import (
    BoundedLog,
    ChannelInfo,
    LogProbe,
    Role,
    channel_role,
    decompressed_records,
    format_error,
    linear_records,
    mcap_errors,
    open_log,
    probe_log,
)

logger = logging.getLogger(__name__)


@dataclasses.dataclass(frozen=True)
class LogContents:
    """What :func:`read_log` kept of one log (or of one time window of it).

    Attributes:
        probe: the log's :class:`LogProbe`.
        snapshots: tracked-object entities.
        transforms: frame transforms.
        lane_map: the first ``goalnet.LaneMap`` message (parsed JSON) or None.
        lane_map_topic: its topic ("" if none).
        light_states: ``(log_time_ns, light id, state name)`` of every light-state report before the window end.
        used: role -> channels read for it.
        skipped: ``(channel, reason)`` of every channel not read.
        counters: message and entity counts (decoded, outside the window, without cubes, ...).
    """

    probe: LogProbe
    snapshots: Snapshots
    transforms: Transforms
    lane_map: dict[str, Any] | None
    lane_map_topic: str
    light_states: tuple[tuple[int, str, str], ...]
    used: dict[str, tuple[ChannelInfo, ...]]
    skipped: tuple[tuple[ChannelInfo, str], ...]
    counters: dict[str, int]


@dataclasses.dataclass(frozen=True)
class TimeWindow:
    """Which messages to keep, log times in ns (``None``: unbounded).

    Attributes:
        objects: [start, end) of the snapshots kept.
        transforms: [start, end) of the transforms kept (a margin around ``objects`` for interpolation).
    """

    objects: tuple[int | None, int | None] = (None, None)
    transforms: tuple[int | None, int | None] = (None, None)


def _inside(t: int, rng: tuple[int | None, int | None]) -> bool:
    lo, hi = rng
    return (lo is None or t >= lo) and (hi is None or t < hi)


def read_log(
    path: str | Path,
    objects_topic: str = C.DEFAULT_OBJECTS_TOPIC,
    window: TimeWindow | None = None,
    probe: LogProbe | None = None,
) -> LogContents:
    """Read the contract's channels of one log (see the module docstring).

    Args:
        path: the MCAP file.
        objects_topic: the tracked-object topic.
        window: time window; light states are kept up to its end, the lane map wherever it is.
        probe: the log's probe when already known.

    Returns:
        :class:`LogContents`.

    Raises:
        SourceFormatError: not an MCAP file, truncated, corrupt, or a contract message that cannot be decoded.
    """
    p = str(path)
    win = window or TimeWindow()
    probe = probe or probe_log(p)
    roles: dict[str, list[ChannelInfo]] = {}
    skipped: list[tuple[ChannelInfo, str]] = []
    wanted_topics: set[str] = set()
    for ch in probe.channels:
        role, reason = channel_role(ch, objects_topic)
        if role is None:
            skipped.append((ch, reason))
        else:
            roles.setdefault(role, []).append(ch)
            wanted_topics.add(ch.topic)
    col = Collector(p)
    lane_map: dict[str, Any] | None = None
    lane_topic = ""
    lights: list[tuple[int, str, str]] = []
    light_end = win.objects[1]
    from mcap_protobuf.decoder import DecoderFactory

    factory = DecoderFactory()
    decoders: dict[int, Callable[[bytes], Any] | None] = {}
    role_of: dict[int, str | None] = {}
    map_topics = {ch.topic for ch in roles.get(Role.LANE_MAP, [])}
    light_topics = {ch.topic for ch in roles.get(Role.LIGHT_STATES, [])}
    n = 0
    with open_log(p) as fh:
        try:
            for schema, channel, message in _iter_messages(p, fh, probe, wanted_topics, map_topics, light_topics, win):
                n += 1
                name = schema.name if schema is not None else ""
                role = role_of.get(channel.id, "?")
                if role == "?":
                    senc = schema.encoding if schema else ""
                    info = ChannelInfo(channel.topic, name, senc, channel.message_encoding, 0)
                    role = role_of[channel.id] = channel_role(info, objects_topic)[0]
                t = int(message.log_time)
                col.check_log_time(t, f"message {n} on {channel.topic}")
                if role == Role.OBJECTS:
                    if not _inside(t, win.objects):
                        continue
                    msg = _decode(p, factory, decoders, schema, channel, message)
                    with _contract_shape(p, name, channel.topic, t):
                        col.scene_update(msg, t)
                    col.counters["snapshots"] += 1
                elif role == Role.TF:
                    if not _inside(t, win.transforms):
                        continue
                    tf = _decode(p, factory, decoders, schema, channel, message)
                    with _contract_shape(p, name, channel.topic, t):
                        for one in tf.transforms if name == C.FRAME_TRANSFORMS_SCHEMA else (tf,):
                            col.frame_transform(one, t)
                    col.counters["transform_messages"] += 1
                elif role == Role.LANE_MAP:
                    if lane_map is None:
                        lane_map = _json(p, channel.topic, message)
                        lane_topic = channel.topic
                    else:
                        col.counters["extra_lane_map_messages"] += 1
                elif role == Role.LIGHT_STATES and (light_end is None or t < light_end):
                    lights.extend(_light_states(p, channel.topic, t, _json(p, channel.topic, message)))
                    col.counters["light_state_messages"] += 1
        except SourceFormatError:
            raise
        except mcap_errors() as exc:
            raise format_error(p, f"record after message {n}", exc) from exc
    col.counters["messages_read"] = n
    return LogContents(
        probe=probe,
        snapshots=col.snapshots(),
        transforms=col.transforms(),
        lane_map=lane_map,
        lane_map_topic=lane_topic,
        light_states=tuple(lights),
        used={k: tuple(v) for k, v in roles.items()},
        skipped=tuple(skipped),
        counters=dict(col.counters),
    )


def _iter_messages(
    path: str,
    fh: BoundedLog,
    probe: LogProbe,
    topics: set[str],
    untimed: set[str],
    until_end: set[str],
    win: TimeWindow,
) -> Iterator[tuple[Any, Any, Any]]:
    """(schema, channel, message) of the wanted topics, in file order.

    Through the index, the ``untimed`` topics (lane map) are read first without a time range, then the
    ``until_end`` topics (light states) up to the window's end, then the others over the union of the window's
    ranges: only the chunks that overlap a range are read.
    """
    if not topics:
        return
    if probe.has_index:
        starts = [win.objects[0], win.transforms[0]]
        ends = [win.objects[1], win.transforms[1]]
        start = None if None in starts else min(s for s in starts if s is not None)
        end = None if None in ends else max(e for e in ends if e is not None)
        for group, lo, hi in (
            (untimed, None, None),
            (until_end - untimed, None, win.objects[1]),
            (topics - untimed - until_end, start, end),
        ):
            if group:
                yield from _iter_indexed(fh, group, lo, hi)
        return
    from mcap.records import Channel, Message, Schema

    schemas: dict[int, Any] = {}
    channels: dict[int, Any] = {}
    for rec in linear_records(path, fh):
        if isinstance(rec, Message):
            ch = channels.get(rec.channel_id)
            if ch is not None and ch.topic in topics:
                yield schemas.get(ch.schema_id), ch, rec
        elif isinstance(rec, Schema):
            schemas[rec.id] = rec
        elif isinstance(rec, Channel):
            channels[rec.id] = rec


def _iter_indexed(
    fh: BoundedLog, topics: set[str], lo: int | None, hi: int | None
) -> Iterator[tuple[Any, Any, Any]]:
    """Messages of ``topics`` with log time in [lo, hi), through the chunk index, one chunk in memory at a time.

    (``SeekingReader.iter_messages(log_time_order=False)`` queues every chunk's messages before yielding any.)
    """
    from mcap.data_stream import ReadDataStream
    from mcap.reader import SeekingReader
    from mcap.records import Chunk, Message
    fh.seek(0)
    summary = SeekingReader(fh, validate_crcs=True, record_size_limit=fh.limits.max_record_bytes).get_summary()
    if summary is None:  # pragma: no cover - the probe found an index
        return
    wanted = {cid for cid, ch in summary.channels.items() if ch.topic in topics}
    chunks = []
    for ci in summary.chunk_indexes:
        if (lo is not None and ci.message_end_time < lo) or (hi is not None and ci.message_start_time >= hi):
            continue
        if ci.message_index_offsets and not wanted.intersection(ci.message_index_offsets):
            continue
        chunks.append(ci)
    for ci in sorted(chunks, key=lambda c: c.chunk_start_offset):
        fh.seek(ci.chunk_start_offset + 1 + 8)
        chunk = Chunk.read(ReadDataStream(fh))
        for rec in decompressed_records(fh.path, chunk, fh.limits):
            if not isinstance(rec, Message) or rec.channel_id not in wanted:
                continue
            if (lo is not None and rec.log_time < lo) or (hi is not None and rec.log_time >= hi):
                continue
            channel = summary.channels[rec.channel_id]
            yield summary.schemas.get(channel.schema_id), channel, rec


def _decode(
    path: str,
    factory: Any,
    decoders: dict[int, Callable[[bytes], Any] | None],
    schema: Any,
    channel: Any,
    message: Any,
) -> Any:
    if channel.id not in decoders:
        try:
            decoders[channel.id] = factory.decoder_for(channel.message_encoding, schema)
        except Exception as exc:
            raise SourceFormatError(
                path, f"schema {schema.name if schema else '-'}", "data", f"bad protobuf FileDescriptorSet ({exc})"
            ) from exc
    decode = decoders[channel.id]
    if decode is None:  # pragma: no cover - roles only admit protobuf channels
        raise SourceFormatError(path, f"channel {channel.topic}", "message_encoding", "no decoder")
    try:
        return decode(message.data)
    except Exception as exc:
        raise SourceFormatError(
            path, f"message at log_time {message.log_time} on {channel.topic}", "data", f"cannot decode ({exc})"
        ) from exc


@contextlib.contextmanager
def _contract_shape(path: str, schema: str, topic: str, log_time: int) -> Iterator[None]:
    """Turn a decoded message that lacks the contract's fields (its schema came from the file) into a typed error."""
    try:
        yield
    except (AttributeError, TypeError) as exc:
        raise SourceFormatError(
            path, f"message at log_time {log_time} on {topic}", schema,
            f"the file's schema does not give the message the contract's fields ({type(exc).__name__}: {exc})",
        ) from exc  # fmt: skip


def _json(path: str, topic: str, message: Any, limits: InputLimits = DEFAULT_LIMITS) -> Any:
    record = f"message at log_time {message.log_time} on {topic}"
    try:
        text = bytes(message.data).decode("utf-8")
        depth = json_depth(text)
        if depth > limits.max_json_depth:
            problem = f"JSON nested {depth} levels deep (limit {limits.max_json_depth})"
            raise InputLimitError(path, record, "data", problem)
        return json.loads(text)
    except RecursionError:
        raise InputLimitError(path, record, "data", "JSON nesting too deep for the decoder") from None
    except (UnicodeDecodeError, json.JSONDecodeError) as exc:
        raise SourceFormatError(path, record, "data", f"bad JSON ({exc})") from exc


def _light_states(path: str, topic: str, t: int, obj: Any) -> list[tuple[int, str, str]]:
    record = f"message at log_time {t} on {topic}"
    if not isinstance(obj, dict) or not isinstance(obj.get("states"), list):
        raise SourceFormatError(path, record, "states", "expected an object with a 'states' array")
    out = []
    for i, s in enumerate(obj["states"]):
        if not isinstance(s, dict) or not isinstance(s.get("id"), str):
            raise SourceFormatError(path, record, f"states[{i}].id", "expected a string")
        state = s.get("state")
        if state not in C.LIGHT_STATES:
            raise SourceFormatError(path, record, f"states[{i}].state", f"expected one of {list(C.LIGHT_STATES)}")
        out.append((t, s["id"], str(state)))
    return out


def objects_time_range(probe: LogProbe, objects_topic: str) -> tuple[int, int]:
    """First and last log time (ns) of the messages on ``objects_topic``, without decoding them.

    Raises:
        SourceFormatError: the file is unreadable.
    """
    lo, hi = None, None
    with open_log(probe.path) as fh:
        try:
            for _, _, message in _iter_messages(probe.path, fh, probe, {objects_topic}, set(), set(), TimeWindow()):
                t = int(message.log_time)
                if not DEFAULT_LIMITS.min_timestamp_us * 1000 <= t <= DEFAULT_LIMITS.max_timestamp_us * 1000:
                    raise InputLimitError(probe.path, f"message on {objects_topic}", "log_time", f"{t} ns out of range")
                lo = t if lo is None else min(lo, t)
                hi = t if hi is None else max(hi, t)
        except mcap_errors() as exc:
            raise format_error(probe.path, "objects channel", exc) from exc
    if lo is None or hi is None:
        return probe.start_ns, probe.start_ns
    return lo, hi
