"""Seeded mutations of source inputs for the source fuzzers: JSON documents (structure and text) and MCAP bytes.

Every function takes a ``random.Random`` and returns the mutated input plus a short label of what was done, so a
failing case can be replayed from ``(fuzzer, seed, case)`` alone.
"""

from __future__ import annotations

import copy
import json
import random
import struct
from typing import Any

DEEP = "__DEEP_NESTING__"
"""Placeholder replaced by a 5,000-level nested array when the document is written (json.dumps would recurse)."""

HOSTILE: tuple[Any, ...] = (
    None, True, False, -1, 0, 1, 2**31, 2**63, 2**64, 2**70, -(2**70), 1e308, -1e308, 1e15, -1e15, -4.0, 0.0,
    1e-320, float("nan"), float("inf"), float("-inf"), "", "x", "a" * 300, "line\nbreak", [], {}, [0.0, 0.0, 0.0],
    [0.0, 0.0, 0.0, 0.0], [1e308, 1e308, 1e308], [0.0, 1e7, 0.0], [1e9, 0.0, 0.0], [[[[[]]]]], {"a": {"b": {}}},
    DEEP,
)  # fmt: skip
"""Replacement values: wrong types, extremes, NaN/inf, huge lengths, deep nesting."""


def dumps(doc: Any) -> str:
    """JSON text of ``doc`` with :data:`DEEP` placeholders expanded (NaN / Infinity written as Python does)."""
    return json.dumps(doc).replace(json.dumps(DEEP), "[" * 5000 + "]" * 5000)


def _children(node: Any) -> list[tuple[Any, Any]]:
    if isinstance(node, dict):
        return [(node, k) for k in node]
    if isinstance(node, list):
        return [(node, i) for i in range(len(node))]
    return []


def _pick_slot(rng: random.Random, doc: Any) -> tuple[Any, Any] | None:
    """A random (container, key) reached by a random walk from the root (stops early with some probability)."""
    node = doc
    slot = None
    for _ in range(12):
        kids = _children(node)
        if not kids:
            break
        slot = rng.choice(kids)
        node = slot[0][slot[1]]
        if rng.random() < 0.25:
            break
    return slot


def mutate_json(rng: random.Random, doc: Any) -> tuple[Any, str]:
    """One structural mutation of a decoded JSON document (mutates ``doc`` in place and returns it)."""
    slot = _pick_slot(rng, doc)
    if slot is None:
        return copy.deepcopy(rng.choice(HOSTILE)), "replace root"
    parent, key = slot
    op = rng.choice(("set", "set", "set", "number", "delete", "duplicate", "swap", "wrap"))
    old = parent[key]
    if op == "number" and isinstance(old, (int, float)) and not isinstance(old, bool):
        parent[key] = old * rng.choice((-1, 0, 1e6, 1e300, 2**40)) + rng.choice((0, 1, -1, 0.5))
    elif op == "delete":
        del parent[key]
    elif op == "duplicate" and isinstance(parent, list):
        parent.insert(key, json.loads(json.dumps(old)))
    elif op == "swap":
        kids = _children(parent)
        other = rng.choice(kids)[1]
        parent[key], parent[other] = parent[other], parent[key]
    elif op == "wrap":
        parent[key] = [old]
    else:
        op = "set"
        parent[key] = copy.deepcopy(rng.choice(HOSTILE))  # a copy: later edits must not reach the constant
    return doc, f"{op} {key!r}"


def mutate_text(rng: random.Random, text: bytes) -> tuple[bytes, str]:
    """One byte-level mutation of a text file: flips, truncation, insertion or deletion."""
    if not text:
        return b"[", "empty -> ["
    data = bytearray(text)
    op = rng.choice(("flip", "flip", "truncate", "insert", "delete"))
    pos = rng.randrange(len(data))
    if op == "flip":
        for _ in range(rng.randint(1, 4)):
            p = rng.randrange(len(data))
            data[p] ^= rng.randint(1, 255)
    elif op == "truncate":
        del data[pos:]
    elif op == "insert":
        data[pos:pos] = rng.choice((b"[", b"{", b'"', b"\\", b"\xff", b"\x00", b",", b"1e999", b"-"))
    else:
        del data[pos : pos + rng.randint(1, 16)]
    return bytes(data), f"text {op} at {pos}"


# --- MCAP -------------------------------------------------------------------------------------------------

LENGTHS = (0, 1, 7, 8, 9, 2**16, 2**31, 2**32 - 1, 2**32, 2**40, 2**62, 2**63, 2**64 - 1)
"""Hostile values for 8-byte length and offset fields."""


def mcap_records(data: bytes) -> list[tuple[int, int, int]]:
    """(offset, opcode, length) of the top-level records after the magic (stops at the footer or a bad length)."""
    out = []
    pos = 8
    while pos + 9 <= len(data):
        op = data[pos]
        (length,) = struct.unpack_from("<Q", data, pos + 1)
        out.append((pos, op, length))
        if op == 0x02 or pos + 9 + length > len(data):
            break
        pos += 9 + length
    return out


def mutate_mcap(rng: random.Random, data: bytes) -> tuple[bytes, str]:
    """One mutation of an MCAP file: byte flips, truncation, a length or offset field, a CRC field."""
    buf = bytearray(data)
    records = mcap_records(data)
    op = rng.choice(("flip", "flip", "truncate", "length", "length", "field", "crc"))
    if op == "truncate":
        cut = rng.randrange(len(buf))
        return bytes(buf[:cut]), f"truncate at {cut}"
    if op == "length" and records:
        off, code, _ = rng.choice(records)
        value = rng.choice(LENGTHS)
        struct.pack_into("<Q", buf, off + 1, value)
        return bytes(buf), f"record 0x{code:02x}@{off} length={value}"
    if op == "field" and records:  # a u32 / u64 inside a record body: string lengths, offsets, counts, sizes
        off, code, length = rng.choice(records)
        if length >= 8:
            at = off + 9 + rng.randrange(0, min(length, 64) - 3)
            if rng.random() < 0.5 and at + 8 <= off + 9 + length:
                struct.pack_into("<Q", buf, at, rng.choice(LENGTHS))
            else:
                struct.pack_into("<I", buf, at, rng.choice(LENGTHS) & 0xFFFFFFFF)
            return bytes(buf), f"record 0x{code:02x}@{off} field at {at}"
    if op == "crc" and records:
        crcs = [(o, c, n) for o, c, n in records if c in (0x06, 0x0F, 0x02) and n >= 4]
        if crcs:
            off, code, length = rng.choice(crcs)
            at = {0x06: off + 9 + 24, 0x0F: off + 9, 0x02: off + 9 + 16}[code]  # chunk, data end, footer
            if at + 4 <= len(buf):
                struct.pack_into("<I", buf, at, rng.getrandbits(32))
                return bytes(buf), f"record 0x{code:02x}@{off} crc"
    for _ in range(rng.randint(1, 8)):
        p = rng.randrange(len(buf))
        buf[p] ^= rng.randint(1, 255)
    return bytes(buf), "byte flips"
