"""An AV2 scenario parquet -> tracks on its 10 Hz grid, every value checked.

Columns used: ``track_id`` (string; integers are accepted and written as text), ``object_type``,
``object_category`` (0..3), ``timestep`` (0 .. num_timestamps-1), ``position_x``, ``position_y``, ``heading``,
``observed``, and the per-scenario constants ``scenario_id``, ``start_timestamp`` / ``end_timestamp`` (ns; AV2
stores them as doubles), ``num_timestamps``, ``focal_track_id``, ``city``. Step times follow av2-api
(``linspace(start, end, num_timestamps)``), in integer nanoseconds; ``timestamp_us`` = ns / 1000 rounded.

Every problem is a :class:`~goalnet_data.errors.SourceFormatError` naming the file, the record (row number
and track id) and the column. Sizes are checked before anything is allocated.
"""

from __future__ import annotations

import dataclasses
import math
from pathlib import Path
from typing import Any

import numpy as np
import pyarrow as pa
import pyarrow.parquet as pq
from numpy.typing import NDArray

from goalnet_data.errors import SourceFormatError
from goalnet_data.sources.checks import MAX_ABS_COORD_M

REQUIRED_COLUMNS: dict[str, str] = {
    "track_id": "text",
    "object_type": "text",
    "object_category": "int",
    "timestep": "int",
    "position_x": "float",
    "position_y": "float",
    "heading": "float",
    "observed": "bool",
    "scenario_id": "text",
    "start_timestamp": "float",
    "end_timestamp": "float",
    "num_timestamps": "int",
    "focal_track_id": "text",
}
"""Column -> kind of value it must hold."""

OPTIONAL_COLUMNS = ("city",)


@dataclasses.dataclass(frozen=True)
class ScenarioLimits:
    """Size bounds checked before allocation.

    Attributes:
        max_file_bytes: largest parquet file read.
        max_rows: most rows in a scenario.
        max_timesteps: largest ``num_timestamps``.
        max_tracks: most distinct tracks.
    """

    max_file_bytes: int = 256 << 20
    max_rows: int = 2_000_000
    max_timesteps: int = 10_000
    max_tracks: int = 20_000


@dataclasses.dataclass(frozen=True)
class Av2Scenario:
    """One scenario's tracks on the 10 Hz grid. A tracks, T steps.

    Attributes:
        scenario_id: the scenario id.
        city: city name ("" when absent).
        track_ids: (A,) ids in first-appearance order.
        object_types: (A,) AV2 object type of each track.
        track_category: (A,) int 0..3 (fragment, unscored, scored, focal).
        timestamps_ns: (T,) int64 step times.
        x, y, heading: (A, T) float64 (zero where not valid).
        valid: (A, T) bool, the track has a row at that step.
        observed: (A, T) bool, the row is in the observed (history) part.
        focal_track_id: the focal track.
        current_step: the last step any row marks observed (AV2: 49), -1 when none is.
    """

    scenario_id: str
    city: str
    track_ids: tuple[str, ...]
    object_types: tuple[str, ...]
    track_category: NDArray[np.int64]
    timestamps_ns: NDArray[np.int64]
    x: NDArray[np.float64]
    y: NDArray[np.float64]
    heading: NDArray[np.float64]
    valid: NDArray[np.bool_]
    observed: NDArray[np.bool_]
    focal_track_id: str
    current_step: int


def _kind_ok(kind: str, t: pa.DataType) -> bool:
    if kind == "text":
        return bool(pa.types.is_string(t) or pa.types.is_large_string(t) or pa.types.is_integer(t))
    if kind == "int":
        return bool(pa.types.is_integer(t))
    if kind == "float":
        return bool(pa.types.is_floating(t) or pa.types.is_integer(t))
    return bool(pa.types.is_boolean(t))


def _read_table(path: Path, limits: ScenarioLimits) -> pa.Table:
    size = path.stat().st_size
    if size > limits.max_file_bytes:
        raise SourceFormatError(str(path), "file", "-", f"{size} bytes, more than the limit {limits.max_file_bytes}")
    try:
        meta = pq.read_metadata(path)
        if meta.num_rows > limits.max_rows:
            raise SourceFormatError(str(path), "file", "-", f"{meta.num_rows} rows, more than {limits.max_rows}")
        names = set(meta.schema.names)
        missing = [c for c in REQUIRED_COLUMNS if c not in names]
        if missing:
            raise SourceFormatError(str(path), "schema", missing[0], "required column missing")
        cols = list(REQUIRED_COLUMNS) + [c for c in OPTIONAL_COLUMNS if c in names]
        table = pq.read_table(path, columns=cols)
    except SourceFormatError:
        raise
    except (pa.ArrowException, OSError, ValueError) as exc:
        first = str(exc).splitlines()[0] if str(exc) else type(exc).__name__
        raise SourceFormatError(str(path), "file", "-", f"not a readable parquet file: {first}") from None
    for col, kind in REQUIRED_COLUMNS.items():
        t = table.schema.field(col).type
        if not _kind_ok(kind, t):
            raise SourceFormatError(str(path), "schema", col, f"expected {kind} values, got {t}")
        nulls = table.column(col).null_count
        if nulls:
            row = int(np.flatnonzero(table.column(col).is_null().to_numpy(zero_copy_only=False))[0])
            raise SourceFormatError(str(path), f"row {row}", col, "null value")
    return table


def _constant(path: Path, values: list[Any], col: str) -> Any:
    first = values[0]
    for i, v in enumerate(values):
        if v != first and not (isinstance(v, float) and math.isnan(v) and math.isnan(first)):
            raise SourceFormatError(str(path), f"row {i}", col, f"differs within the scenario ({v!r} vs {first!r})")
    return first


def _text(arr: pa.ChunkedArray) -> list[str]:
    return [str(v) for v in arr.to_pylist()]


def read_scenario(path: str | Path, limits: ScenarioLimits | None = None) -> Av2Scenario:
    """Read and check one scenario parquet (see the module docstring).

    Raises:
        SourceFormatError: unreadable file, missing or mistyped column, bad value; names file, row, column.
    """
    p = Path(path)
    lim = limits or ScenarioLimits()
    table = _read_table(p, lim)
    n = table.num_rows
    if n == 0:
        raise SourceFormatError(str(p), "file", "-", "no rows")
    scenario_id = str(_constant(p, _text(table.column("scenario_id")), "scenario_id"))
    focal = str(_constant(p, _text(table.column("focal_track_id")), "focal_track_id"))
    city = str(_constant(p, _text(table.column("city")), "city")) if "city" in table.column_names else ""
    num_t = int(_constant(p, table.column("num_timestamps").to_pylist(), "num_timestamps"))
    start = float(_constant(p, table.column("start_timestamp").to_pylist(), "start_timestamp"))
    end = float(_constant(p, table.column("end_timestamp").to_pylist(), "end_timestamp"))
    if not 1 <= num_t <= lim.max_timesteps:
        raise SourceFormatError(str(p), "row 0", "num_timestamps", f"{num_t} is outside 1..{lim.max_timesteps}")
    if not (math.isfinite(start) and math.isfinite(end) and 0 <= start <= end < 2**62):
        raise SourceFormatError(str(p), "row 0", "start_timestamp", f"bad time range [{start}, {end}] ns")
    if num_t > 1 and not end > start:
        raise SourceFormatError(str(p), "row 0", "end_timestamp", f"{num_t} steps need end > start, got {end}")
    start_ns, end_ns = round(start), round(end)
    times = np.linspace(start_ns, end_ns, num=num_t).round().astype(np.int64)
    if num_t > 1 and (np.diff(times) <= 0).any():
        raise SourceFormatError(str(p), "row 0", "end_timestamp", "step times are not increasing")

    tids = _text(table.column("track_id"))
    types = _text(table.column("object_type"))
    step = table.column("timestep").to_numpy().astype(np.int64)
    bad = np.flatnonzero((step < 0) | (step >= num_t))
    if len(bad):
        r = int(bad[0])
        raise SourceFormatError(str(p), f"row {r} (track {tids[r]})", "timestep", f"{step[r]} outside 0..{num_t - 1}")
    order: dict[str, int] = {}
    for t in tids:
        if t not in order:
            if len(order) >= lim.max_tracks:
                raise SourceFormatError(str(p), "file", "track_id", f"more than {lim.max_tracks} tracks")
            order[t] = len(order)
    a_of = np.array([order[t] for t in tids], dtype=np.int64)
    n_a = len(order)
    xs = table.column("position_x").to_numpy().astype(np.float64)
    ys = table.column("position_y").to_numpy().astype(np.float64)
    hs = table.column("heading").to_numpy().astype(np.float64)
    for col, arr, bound in (("position_x", xs, MAX_ABS_COORD_M), ("position_y", ys, MAX_ABS_COORD_M),
                            ("heading", hs, 1e3)):  # fmt: skip
        bad = np.flatnonzero(~(np.abs(arr) <= bound))
        if len(bad):
            r = int(bad[0])
            what = "non-finite value" if not np.isfinite(arr[r]) else f"|value| beyond {bound:.0e}:"
            raise SourceFormatError(str(p), f"row {r} (track {tids[r]})", col, f"{what} {arr[r]}")
    cats = table.column("object_category").to_numpy().astype(np.int64)
    bad = np.flatnonzero((cats < 0) | (cats > 3))
    if len(bad):
        r = int(bad[0])
        raise SourceFormatError(str(p), f"row {r} (track {tids[r]})", "object_category", f"{cats[r]} outside 0..3")
    obs = table.column("observed").to_numpy(zero_copy_only=False).astype(bool)

    valid = np.zeros((n_a, num_t), dtype=bool)
    flat = a_of * num_t + step
    uniq, counts = np.unique(flat, return_counts=True)
    if (counts > 1).any():
        dup = int(uniq[np.argmax(counts > 1)])
        rows = np.flatnonzero(flat == dup)
        r = int(rows[1])
        raise SourceFormatError(str(p), f"row {r} (track {tids[r]})", "timestep", f"step {step[r]} appears twice")
    type_names, type_code = np.unique(np.array(types, dtype=object), return_inverse=True)
    _, first_row = np.unique(a_of, return_index=True)  # first row of each track (tracks are numbered by it)
    for col, codes in (("object_type", type_code), ("object_category", cats)):
        changed = np.flatnonzero(codes != codes[first_row[a_of]])
        if len(changed):
            r = int(changed[0])
            raise SourceFormatError(str(p), f"row {r} (track {tids[r]})", col, "changes within the track")
    track_type = [str(type_names[c]) for c in type_code[first_row]]
    track_cat = cats[first_row]
    x = np.zeros((n_a, num_t))
    y = np.zeros((n_a, num_t))
    h = np.zeros((n_a, num_t))
    observed = np.zeros((n_a, num_t), dtype=bool)
    valid.reshape(-1)[flat] = True
    x.reshape(-1)[flat] = xs
    y.reshape(-1)[flat] = ys
    h.reshape(-1)[flat] = hs
    observed.reshape(-1)[flat] = obs
    if focal not in order:
        raise SourceFormatError(str(p), "row 0", "focal_track_id", f"{focal!r} names no track of the scenario")
    obs_steps = np.flatnonzero(observed.any(axis=0))
    return Av2Scenario(
        scenario_id=scenario_id,
        city=city,
        track_ids=tuple(order),
        object_types=tuple(track_type),
        track_category=track_cat,
        timestamps_ns=times,
        x=x,
        y=y,
        heading=h,
        valid=valid,
        observed=observed,
        focal_track_id=focal,
        current_step=int(obs_steps[-1]) if len(obs_steps) else -1,
    )
