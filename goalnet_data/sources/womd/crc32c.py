"""CRC-32C (Castagnoli) and the TFRecord mask, with ``google-crc32c`` as the fast path when installed.

The pure-Python fallback is table driven (slice-by-one; a few MB/s): correct everywhere, and the tests check
it against the C implementation and the RFC 3720 check value. Install the ``womd`` extra for speed.
"""

from __future__ import annotations

from collections.abc import Callable

_POLY = 0x82F63B78
_MASK_DELTA = 0xA282EAD8


def _make_table() -> tuple[int, ...]:
    table = []
    for n in range(256):
        c = n
        for _ in range(8):
            c = (c >> 1) ^ _POLY if c & 1 else c >> 1
        table.append(c)
    return tuple(table)


_TABLE = _make_table()


def crc32c_python(data: bytes) -> int:
    """CRC-32C of ``data`` in pure Python."""
    crc = 0xFFFFFFFF
    table = _TABLE
    for b in data:
        crc = table[(crc ^ b) & 0xFF] ^ (crc >> 8)
    return crc ^ 0xFFFFFFFF


def _fast() -> Callable[[bytes], int] | None:
    try:
        import google_crc32c
    except ImportError:
        return None
    if getattr(google_crc32c, "implementation", "c") != "c":
        return None  # its own pure-Python fallback is no faster than ours

    def value(data: bytes) -> int:
        out: int = google_crc32c.value(data)
        return out

    return value


_IMPL = _fast()


def crc32c(data: bytes) -> int:
    """CRC-32C of ``data`` (C implementation when available)."""
    return _IMPL(data) if _IMPL is not None else crc32c_python(data)


def implementation() -> str:
    """``"google-crc32c"`` or ``"python"``."""
    return "google-crc32c" if _IMPL is not None else "python"


def masked_crc32c(data: bytes, crc: Callable[[bytes], int] = crc32c) -> int:
    """The TFRecord masked CRC: ``((crc >> 15) | (crc << 17)) + 0xa282ead8`` mod 2**32."""
    c = crc(data)
    return (((c >> 15) | (c << 17)) + _MASK_DELTA) & 0xFFFFFFFF
