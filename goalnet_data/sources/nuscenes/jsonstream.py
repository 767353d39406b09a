"""Streaming reader for JSON files holding one top-level list (the nuScenes v1.0 tables).

``v1.0-trainval/sample_annotation.json`` is about 1 GB; ``json.load`` would hold the whole text plus
a Python dict per record (several GB). :func:`iter_json_list` instead reads the file in chunks of
``chunk_chars`` characters and decodes one record at a time with :meth:`json.JSONDecoder.raw_decode`,
so memory holds one chunk, the records not yet consumed and what the caller keeps. Callers keep only
the fields they need in compact arrays (see :mod:`goalnet_data.sources.nuscenes.tables`).

Records are decoded a chunk at a time where they can be (:func:`_decode_many`: one ``json.loads`` over the
whole records in the buffer, the same decoder, so the same values), else one by one.

Chunk boundaries: the buffer is topped up so that at least ``chunk_chars`` characters lie ahead of
the decode position (unless the file has ended). A record that still fails to decode is taken to run
past the buffer when the error lies at the buffer's end (or is an unterminated string); then the
buffer grows and decoding is retried. Any other decode error, or one at the end of the file, is
malformed JSON and raises :class:`~goalnet_data.errors.SourceFormatError` with the record index and
the character offset.
"""

from __future__ import annotations

import json
import logging
from collections.abc import Iterator
from pathlib import Path
from typing import Any

from goalnet_data.errors import InputLimitError, SourceFormatError
from goalnet_data.limits import DEFAULT_LIMITS, json_depth

logger = logging.getLogger(__name__)

DEFAULT_CHUNK_CHARS = 1 << 20
"""Characters read per chunk (1 Mi; about 1-4 MiB of memory)."""

_WHITESPACE = " \t\n\r"
_SLOW_AFTER_MISS = 1024
"""Records decoded one by one after :func:`_decode_many` missed (bounds the cost of repeated misses)."""
_TAIL_SLACK = 8
"""A decode error this close to the buffer end can be a record cut by the chunk boundary."""


class _Buffer:
    """A sliding window over a text file: ``text[pos:]`` is the unread part."""

    def __init__(self, path: Path, chunk_chars: int) -> None:
        self.path = path
        self.chunk_chars = chunk_chars
        self.handle = path.open("r", encoding="utf-8")
        self.text = ""
        self.pos = 0
        self.base = 0  # file character offset of text[0]
        self.eof = False

    def fill(self, ahead: int) -> None:
        """Make at least ``ahead`` characters available after ``pos`` (fewer at end of file)."""
        if len(self.text) - self.pos >= ahead or self.eof:
            return
        parts = [self.text[self.pos :]]
        self.base += self.pos
        self.pos = 0
        have = len(parts[0])
        while have < ahead:
            chunk = self.handle.read(max(self.chunk_chars, ahead - have))
            if not chunk:
                self.eof = True
                break
            parts.append(chunk)
            have += len(chunk)
        self.text = "".join(parts)

    def skip_whitespace(self) -> None:
        """Advance ``pos`` past whitespace, reading on as needed."""
        while True:
            self.fill(1)
            n = len(self.text)
            while self.pos < n and self.text[self.pos] in _WHITESPACE:
                self.pos += 1
            if self.pos < n or self.eof:
                return

    def peek(self) -> str:
        """The next non-whitespace character, or '' at end of file."""
        self.skip_whitespace()
        return self.text[self.pos] if self.pos < len(self.text) else ""

    def close(self) -> None:
        self.handle.close()


def iter_json_list(path: str | Path, chunk_chars: int = DEFAULT_CHUNK_CHARS) -> Iterator[Any]:
    """Yield the elements of the JSON list in ``path`` one by one, reading it in chunks.

    Args:
        path: a UTF-8 JSON file whose top-level value is a list.
        chunk_chars: characters read per chunk (> 0); memory is O(chunk_chars + largest record).

    Yields:
        Each element, as ``json`` decodes it (dicts for table records).

    Raises:
        SourceFormatError: the file is missing, is not a list, or holds malformed JSON (the record
            field says which element and the problem gives the character offset).
        ValueError: ``chunk_chars`` is not > 0.
    """
    if chunk_chars <= 0:
        raise ValueError(f"iter_json_list: chunk_chars must be > 0, got {chunk_chars}")
    path = Path(path)
    try:
        buf = _Buffer(path, chunk_chars)
    except OSError as exc:
        raise SourceFormatError(str(path), "-", "-", f"cannot open: {exc.strerror or exc}") from exc
    decoder = json.JSONDecoder()
    try:
        first = buf.peek()
        if first != "[":
            what = "an empty file" if first == "" else f"{first!r}"
            raise SourceFormatError(str(path), "-", "-", f"expected a JSON list, found {what} at offset {buf.base}")
        buf.pos += 1
        index = 0
        slow_until = 0  # records before this index are decoded one at a time (after a bulk miss)
        while True:
            nxt = buf.peek()
            if nxt == "]":
                buf.pos += 1
                break
            if index:
                if nxt != ",":
                    raise _malformed(path, index, buf.base + buf.pos, f"expected ',' or ']', found {nxt!r}")
                buf.pos += 1
                buf.skip_whitespace()
            if index >= slow_until:
                values = _decode_many(buf)
                if values is not None:
                    index += len(values)
                    yield from values
                    continue
                slow_until = index + _SLOW_AFTER_MISS
            value = _decode_one(decoder, buf, path, index)
            index += 1
            yield value
        if buf.peek() != "":
            raise _malformed(path, index, buf.base + buf.pos, "extra data after the closing ']'")
        logger.debug("%s: streamed %d records", path, index)
    except UnicodeDecodeError as exc:
        raise SourceFormatError(str(path), "-", "-", f"not UTF-8: {exc.reason}") from exc
    finally:
        buf.close()


def _decode_many(buf: _Buffer) -> list[Any] | None:
    """Decode the whole records that lie in the next chunk with one ``json.loads``, or None (then one by one).

    The text from ``pos`` (the start of a record) to the last ``}`` in the buffer that is followed by ``,`` or
    ``]`` is decoded as ``"[" + text + "]"``. That succeeds only when the ``}`` closes a top-level record: a cut
    inside a string leaves the added ``]`` in an unterminated string, a cut inside a nested value leaves a
    container open. The records are then exactly those the one-by-one decoder returns (the same decoder), and
    ``pos`` moves to the separator after them. Anything else (malformed or too deep JSON, no such ``}``, records
    longer than a chunk) returns None, and :func:`_decode_one` decodes and reports as it always did.
    """
    buf.fill(buf.chunk_chars)
    text, start = buf.text, buf.pos
    cut = text.rfind("}", start)
    if cut < 0:
        return None
    after = cut + 1
    n = len(text)
    while after < n and text[after] in _WHITESPACE:
        after += 1
    if after >= n or text[after] not in ",]":
        return None
    try:
        values = json.loads("[" + text[start : cut + 1] + "]")
    except (json.JSONDecodeError, RecursionError):
        return None
    if not isinstance(values, list) or not values:
        return None
    buf.pos = after
    return values


def _decode_one(decoder: json.JSONDecoder, buf: _Buffer, path: Path, index: int) -> Any:
    ahead = buf.chunk_chars
    while True:
        buf.fill(ahead)
        try:
            value, end = decoder.raw_decode(buf.text, buf.pos)
        except RecursionError:  # a streamed record the C decoder cannot follow (its depth is not pre-measured)
            raise _too_deep(path, f"#{index}") from None
        except json.JSONDecodeError as exc:
            near_end = exc.pos >= len(buf.text) - _TAIL_SLACK or exc.msg.startswith("Unterminated string")
            if buf.eof or not near_end:
                raise _malformed(path, index, buf.base + exc.pos, exc.msg) from exc
            ahead = 2 * (len(buf.text) - buf.pos) + buf.chunk_chars  # the record runs past the buffer
            continue
        if end > len(buf.text) - _TAIL_SLACK and not buf.eof:
            # a bare number could be cut by the boundary ("12" of "123", "1" of "1e-5"): decode again with more text
            ahead = 2 * (len(buf.text) - buf.pos) + buf.chunk_chars
            continue
        buf.pos = end
        return value


def _malformed(path: Path, index: int, offset: int, problem: str) -> SourceFormatError:
    return SourceFormatError(str(path), f"#{index}", "-", f"malformed JSON at character {offset}: {problem}")


def _too_deep(
    path: Path, record: str, depth: int | None = None, limit: int = DEFAULT_LIMITS.max_json_depth
) -> InputLimitError:
    got = "too deep for the decoder" if depth is None else f"{depth} levels deep"
    return InputLimitError(str(path), record, "-", f"JSON nesting {got} (limit {limit} levels)")


def load_json(path: str | Path, max_depth: int = DEFAULT_LIMITS.max_json_depth) -> Any:
    """``json.load`` a small file, turning I/O and syntax errors into :class:`SourceFormatError`.

    The nesting depth is measured first (iteratively): deeper than ``max_depth`` is an
    :class:`~goalnet_data.errors.InputLimitError`, so no decoder recursion grows with the input.
    """
    path = Path(path)
    try:
        with path.open("r", encoding="utf-8") as handle:
            text = handle.read()
        depth = json_depth(text)
        if depth > max_depth:
            raise _too_deep(path, "-", depth, max_depth)
        return json.loads(text)
    except RecursionError:
        raise _too_deep(path, "-", None, max_depth) from None
    except OSError as exc:
        raise SourceFormatError(str(path), "-", "-", f"cannot open: {exc.strerror or exc}") from exc
    except json.JSONDecodeError as exc:
        raise SourceFormatError(
            str(path), "-", "-", f"malformed JSON at line {exc.lineno} column {exc.colno}: {exc.msg}"
        ) from exc
    except UnicodeDecodeError as exc:
        raise SourceFormatError(str(path), "-", "-", f"not UTF-8: {exc.reason}") from exc
