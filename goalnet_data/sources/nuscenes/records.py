"""Typed field access for nuScenes JSON records: every failure names file, record and field."""

from __future__ import annotations

import math
from pathlib import Path
from typing import Any

from goalnet_data.errors import SourceFormatError
from goalnet_data.limits import DEFAULT_LIMITS, InputLimits, check_timestamp_us, short


def record_id(record: Any, index: int) -> str:
    """The record's token when it has a string one, else ``#index`` (its position in the file)."""
    if isinstance(record, dict):
        tok = record.get("token")
        if isinstance(tok, str) and tok:
            return tok
    return f"#{index}"


class RecordReader:
    """Reads fields of the records of one file, raising :class:`SourceFormatError` on bad values.

    Attributes:
        path: the file, as it appears in messages.
    """

    def __init__(self, path: str | Path) -> None:
        self.path = str(path)

    def error(self, record: Any, index: int, field: str, problem: str) -> SourceFormatError:
        """A :class:`SourceFormatError` for ``field`` of ``record``."""
        return SourceFormatError(self.path, record_id(record, index), field, problem)

    def obj(self, record: Any, index: int) -> dict[str, Any]:
        """``record`` itself, checked to be a JSON object."""
        if not isinstance(record, dict):
            raise SourceFormatError(self.path, f"#{index}", "-", f"expected a JSON object, got {type(record).__name__}")
        return record

    def get(self, record: dict[str, Any], index: int, field: str) -> Any:
        """The raw value of a required field."""
        try:
            return record[field]
        except KeyError:
            raise self.error(record, index, field, "missing") from None

    def str_(self, record: dict[str, Any], index: int, field: str, *, allow_empty: bool = True) -> str:
        """A string field (``""`` means "none" in nuScenes; refused when ``allow_empty`` is False)."""
        value = self.get(record, index, field)
        if not isinstance(value, str):
            raise self.error(record, index, field, f"expected a string, got {short(value)}")
        if not value and not allow_empty:
            raise self.error(record, index, field, "empty")
        return value

    def int_(self, record: dict[str, Any], index: int, field: str) -> int:
        """An integer field (bools refused)."""
        value = self.get(record, index, field)
        if not isinstance(value, int) or isinstance(value, bool):
            raise self.error(record, index, field, f"expected an integer, got {short(value)}")
        return value

    def timestamp_us(
        self, record: dict[str, Any], index: int, field: str, limits: InputLimits = DEFAULT_LIMITS
    ) -> int:
        """An integer timestamp in microseconds inside the limits' range (an InputLimitError otherwise)."""
        value = self.int_(record, index, field)
        check_timestamp_us(value, limits, self.path, record_id(record, index), field)
        return value

    def bool_(self, record: dict[str, Any], index: int, field: str) -> bool:
        """A boolean field."""
        value = self.get(record, index, field)
        if not isinstance(value, bool):
            raise self.error(record, index, field, f"expected true/false, got {short(value)}")
        return value

    def float_(self, record: dict[str, Any], index: int, field: str) -> float:
        """A finite number."""
        value = self.get(record, index, field)
        return self.finite(record, index, field, value)

    def finite(self, record: dict[str, Any], index: int, field: str, value: Any) -> float:
        """``value`` as a finite float, or an error naming ``field``."""
        if not isinstance(value, (int, float)) or isinstance(value, bool):
            raise self.error(record, index, field, f"expected a number, got {short(value)}")
        try:
            out = float(value)
        except OverflowError:  # an integer beyond float range (JSON allows any number of digits)
            out = math.inf
        if not math.isfinite(out):
            raise self.error(record, index, field, f"non-finite value {short(value)}")
        return out

    def floats(self, record: dict[str, Any], index: int, field: str, n: int) -> list[float]:
        """A list of exactly ``n`` finite numbers."""
        value = self.get(record, index, field)
        if not isinstance(value, list) or len(value) != n:
            raise self.error(record, index, field, f"expected a list of {n} numbers, got {short(value)}")
        return [self.finite(record, index, field, v) for v in value]

    def str_list(self, record: dict[str, Any], index: int, field: str) -> list[str]:
        """A list of strings."""
        value = self.get(record, index, field)
        if not isinstance(value, list) or not all(isinstance(v, str) for v in value):
            raise self.error(record, index, field, f"expected a list of strings, got {short(value)}")
        return value


def resolve_ref(index: dict[str, int], rd: RecordReader, rec: dict[str, Any], i: int, field: str, table: str) -> int:
    """The index of the record that ``field`` of ``rec`` points at, or a "dangling token" error."""
    tok = rd.str_(rec, i, field)
    try:
        return index[tok]
    except KeyError:
        raise rd.error(rec, i, field, f"dangling token {tok!r}: no such {table}") from None
