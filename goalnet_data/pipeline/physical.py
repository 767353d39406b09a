"""The shard row check: only physical values reach a shard.

:func:`check_rows` runs on every scene's rows before they are written (``pipeline.build.scene_table``). It refuses
a table whose rows carry

- NaN or +-inf in any floating-point column, except ``+inf`` in ``goal_max_cross_track_m`` (the schema's "no
  future" value);
- an actor or valid-neighbour box length or width outside ``(0, InputLimits.max_size_m]``;
- an actor or valid-neighbour speed outside ``[0, InputLimits.max_speed_mps]``.

The sources screen agents before this point (:mod:`goalnet_data.scene.screen`), so a refusal here means a value
slipped through; it is a :class:`~goalnet_data.errors.PhysicalValueError` naming the scene, sample, actor, column
and value, and the build skips and records that scene like any other bad input.
"""

from __future__ import annotations

from typing import Any, cast

import numpy as np
import pyarrow as pa
from numpy.typing import NDArray

from goalnet_data.errors import PhysicalValueError
from goalnet_data.limits import DEFAULT_LIMITS, InputLimits
from goalnet_data.shards.tensors import column_values

INF_ALLOWED = frozenset({"goal_max_cross_track_m"})
"""Float columns where the schema gives ``+inf`` a meaning."""


def _leaves(arr: pa.Array) -> pa.Array:
    """The leaf values of a (nested list) array, only the rows' (zero-copy: offsets and slices are followed)."""
    while pa.types.is_fixed_size_list(arr.type) or pa.types.is_list(arr.type):
        arr = arr.flatten()
    return arr


def _leaf_row(arr: pa.Array, leaf: int) -> int:
    """The row of ``arr`` holding leaf value ``leaf`` (only called for a failure: it builds the row map)."""
    rows = np.arange(len(arr), dtype=np.int64)
    while pa.types.is_fixed_size_list(arr.type) or pa.types.is_list(arr.type):
        if pa.types.is_fixed_size_list(arr.type):
            rows = np.repeat(rows, arr.type.list_size)
        else:
            offsets: NDArray[np.int64] = column_values(arr.offsets).astype(np.int64)
            rows = np.repeat(rows, np.diff(offsets))
        arr = arr.flatten()
    return int(rows[leaf])


def _all_finite(v: NDArray[np.floating], inf_allowed: bool) -> bool:
    """Whether every value is finite (``+inf`` passes with ``inf_allowed``).

    ``isfinite(...).all()`` decides the common case in one SIMD pass (on 60 MB of float32 it measured 14-18 ms
    against 24 ms for a min/max pair, and chunking did not help); only a column holding an infinity takes a
    second pass.
    """
    if np.isfinite(v).all():
        return True
    if not inf_allowed:
        return False
    return bool((np.isfinite(v) | (v == np.inf)).all())


def _first_nonfinite(array: pa.Array | pa.ChunkedArray, inf_allowed: bool) -> tuple[int, float] | None:
    """(row, value) of the first NaN / inf leaf of a float column (``+inf`` passes with ``inf_allowed``), or None.

    Chunk by chunk, values read from the buffers (no pandas), the all-finite case in one pass
    (:func:`_all_finite`); the elementwise search and the row map only for a failing chunk: the check runs on every
    row of a build.
    """
    chunks = array.chunks if isinstance(array, pa.ChunkedArray) else [array]
    row0 = 0
    for chunk in chunks:
        v = column_values(_leaves(chunk))
        if not _all_finite(cast(NDArray[np.floating[Any]], v), inf_allowed):
            ok = np.isfinite(v)
            if inf_allowed:
                ok |= v == np.inf
            k = int(np.argmax(~ok))
            return row0 + _leaf_row(chunk, k), float(v[k])
        row0 += len(chunk)
    return None


def _leaf_type(t: pa.DataType) -> pa.DataType:
    while pa.types.is_fixed_size_list(t) or pa.types.is_list(t):
        t = t.value_type
    return t


def check_rows(table: pa.Table, limits: InputLimits = DEFAULT_LIMITS) -> None:
    """Raise :class:`PhysicalValueError` for the first row with a non-physical value (see the module docstring).

    Args:
        table: rows with the shard schema.
        limits: the size and speed bounds.
    """
    if table.num_rows == 0:
        return
    for field in table.schema:
        if not pa.types.is_floating(_leaf_type(field.type)):
            continue
        bad = _first_nonfinite(table.column(field.name), field.name in INF_ALLOWED)
        if bad is not None:
            _fail(table, bad[0], field.name, bad[1], "not a finite number")
    size_max, speed_max = limits.max_size_m, limits.max_speed_mps
    for name in ("length_m", "width_m"):
        _range(table, name, _column(table, name), None, 0.0, size_max, open_low=True)
    _range(table, "speed_mps", _column(table, "speed_mps"), None, 0.0, speed_max)
    valid = np.asarray(_leaf_values(table, "neighbors_valid"), dtype=bool).reshape(table.num_rows, -1)
    size = np.asarray(_leaf_values(table, "neighbors_size"), dtype=np.float64).reshape(*valid.shape, 2)
    _range(table, "neighbors_size", size, valid[..., None], 0.0, size_max, open_low=True)
    speed = np.asarray(_leaf_values(table, "neighbors_speed"), dtype=np.float64).reshape(valid.shape)
    _range(table, "neighbors_speed", speed, valid, 0.0, speed_max)


def _leaf_values(table: pa.Table, name: str) -> NDArray[np.generic]:
    """A fixed-size tensor column's leaf values, all rows in order."""
    parts = [column_values(_leaves(c)) for c in table.column(name).chunks]
    return np.concatenate(parts) if parts else np.zeros(0)


def _column(table: pa.Table, name: str) -> NDArray[np.float64]:
    return np.asarray(_leaf_values(table, name), dtype=np.float64)


def _range(
    table: pa.Table,
    name: str,
    v: NDArray[np.float64],
    mask: NDArray[np.bool_] | None,
    lo: float,
    hi: float,
    open_low: bool = False,
) -> None:
    """Fail on the first value (per row, leading axis) outside [lo, hi] ((lo, hi] with ``open_low``)."""
    bad = (v <= lo if open_low else v < lo) | (v > hi)
    if mask is not None:
        bad &= np.broadcast_to(mask, bad.shape)
    if bad.any():
        idx = np.unravel_index(int(np.argmax(bad)), bad.shape)
        bound = f"{'(' if open_low else '['}{lo:g}, {hi:g}]"
        _fail(table, int(idx[0]), name, float(v[idx]), f"outside {bound}")


def _fail(table: pa.Table, row: int, column: str, value: float, problem: str) -> None:
    def at(col: str) -> str:
        return str(table.column(col)[row].as_py())

    raise PhysicalValueError(
        f"scene {at('scene_id')}: sample {at('sample_id')}: actor {at('actor_id')}: field {column}: "
        f"value {value:.6g} {problem}"
    )


def dropped_counts(report: dict[str, Any] | None) -> dict[str, int]:
    """``BuildStats`` counters (``agents_dropped_<reason>``) from a source's ingest report ``agents_dropped``."""
    dropped = (report or {}).get("agents_dropped", {})
    return {f"agents_dropped_{reason}": int(n) for reason, n in dropped.items()}
