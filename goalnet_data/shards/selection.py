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
_ZERO = numeric_array(np.zeros(1), pa.float64())[0]
"""``pa.scalar(False)`` and ``pa.scalar(0.0)``, built from buffers: ``pa.scalar`` (which
``pc`` calls on a Python value) imports pandas on first use in a process (0.3-0.5 s of every build)."""


class Selection(enum.Enum):
    """Which rows a loader yields (App. B.1)."""

    TRAIN = "train"  # not parked, full 6 s future, labels valid
    EVAL = "eval"  # additionally moving at least MIN_EVAL_DISPLACEMENT_M
    ALL = "all"  # every row (predictions for a submission)


def selection_mask(table: pa.Table | pa.RecordBatch, selection: Selection) -> pa.Array:
    """Boolean mask (no nulls) of the rows a selection keeps."""
    return bool_array(_keep(table, selection))


def count_selected(table: pa.Table | pa.RecordBatch, selection: Selection) -> int:
    """Rows of ``table`` the selection keeps."""
    return int(np.count_nonzero(_keep(table, selection)))


def _keep(table: pa.Table | pa.RecordBatch, selection: Selection) -> NDArray[np.bool_]:
    """The rule, in numpy from the Arrow buffers (``pa.scalar`` imports pandas); a null value drops its row."""
    keep = np.ones(table.num_rows, dtype=bool)
    if selection is Selection.ALL:
        return keep
    keep &= _flags(table.column("has_full_future"), keep)
    keep &= ~_flags(table.column("is_parked"), keep)
    keep &= _flags(table.column("label_valid"), keep)
    if selection is Selection.EVAL:
        displacement = table.column("future_displacement_m")
        if displacement.null_count:
            keep &= np.asarray(column_values(pc.is_valid(displacement)), dtype=bool)
            displacement = pc.fill_null(pc.cast(displacement, pa.float64()), _ZERO)
        keep &= np.asarray(column_values(displacement), dtype=np.float64) >= MIN_EVAL_DISPLACEMENT_M
    return keep


def _flags(column: pa.Array | pa.ChunkedArray, keep: NDArray[np.bool_]) -> NDArray[np.bool_]:
    """A bool column as numpy; its null rows are cleared from ``keep`` (in place) and read as False."""
    if column.null_count:
        keep &= np.asarray(column_values(pc.is_valid(column)), dtype=bool)
        column = pc.fill_null(column, _FALSE)
    return np.asarray(column_values(column), dtype=bool)
