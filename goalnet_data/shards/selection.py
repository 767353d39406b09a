"""The row selections of App. B.1, defined once: the build statistics and the loaders both use these.

- training: not parked, all 12 future points observed (6 s), labels valid;
- evaluation: additionally moving at least :data:`MIN_EVAL_DISPLACEMENT_M` over the horizon;
- all: every row (predictions for a submission).
"""

from __future__ import annotations

import enum

import numpy as np
import pyarrow as pa
import pyarrow.compute as pc
from numpy.typing import NDArray

from goalnet_data.shards.tensors import bool_array, column_values, numeric_array

MIN_EVAL_DISPLACEMENT_M = 1.0
"""App. B.1: evaluation drops actors that move less than 1 m over the 6 s horizon."""

SELECTION_COLUMNS = ("has_full_future", "is_parked", "label_valid", "future_displacement_m")
"""The columns :func:`selection_mask` reads."""


_FALSE = bool_array(np.zeros(1, dtype=bool))[0]
_MIN_DISPLACEMENT = numeric_array(np.array([MIN_EVAL_DISPLACEMENT_M]), pa.float64())[0]
"""``pa.scalar(False)`` and ``pa.scalar(MIN_EVAL_DISPLACEMENT_M)``, built from buffers: ``pa.scalar`` (which
``pc`` calls on a Python value) imports pandas on first use in a process (0.3-0.5 s of every build)."""


class Selection(enum.Enum):
    """Which rows a loader yields (App. B.1)."""

    TRAIN = "train"  # not parked, full 6 s future, labels valid
    EVAL = "eval"  # additionally moving at least MIN_EVAL_DISPLACEMENT_M
    ALL = "all"  # every row (predictions for a submission)


def selection_mask(table: pa.Table | pa.RecordBatch, selection: Selection) -> pa.Array:
    """Boolean mask (no nulls) of the rows a selection keeps."""
    if selection is Selection.ALL:
        return bool_array(np.ones(table.num_rows, dtype=bool))
    keep = pc.and_(
        pc.and_(table.column("has_full_future"), pc.invert(table.column("is_parked"))), table.column("label_valid")
    )
    if selection is Selection.EVAL:
        keep = pc.and_(keep, pc.greater_equal(table.column("future_displacement_m"), _MIN_DISPLACEMENT))
    out: pa.Array = pc.fill_null(keep, _FALSE)
    if isinstance(out, pa.ChunkedArray):
        out = out.combine_chunks()
    return out


def count_selected(table: pa.Table | pa.RecordBatch, selection: Selection) -> int:
    """Rows of ``table`` the selection keeps."""
    if table.num_rows == 0:
        return 0
    cols = {name: table.column(name) for name in SELECTION_COLUMNS}
    if selection is not Selection.ALL and not any(c.null_count for c in cols.values()):  # numpy: no pa.scalar,
        keep = _bools(cols["has_full_future"]) & ~_bools(cols["is_parked"])  # which imports pandas
        keep &= _bools(cols["label_valid"])
        if selection is Selection.EVAL:
            displacement = np.asarray(column_values(cols["future_displacement_m"]), dtype=np.float64)
            keep &= displacement >= MIN_EVAL_DISPLACEMENT_M
        return int(np.count_nonzero(keep))
    return int(pc.sum(selection_mask(table, selection)).as_py() or 0)


def _bools(column: pa.Array | pa.ChunkedArray) -> NDArray[np.bool_]:
    return np.asarray(column_values(column), dtype=bool)
