"""The App. B.1 selection rule: the numpy mask and count equal Arrow compute's three-valued rule, nulls included."""

from __future__ import annotations

import numpy as np
import pyarrow as pa
import pyarrow.compute as pc
import pytest

from goalnet_data.shards.selection import MIN_EVAL_DISPLACEMENT_M, Selection, count_selected, selection_mask


def _reference(table: pa.Table, selection: Selection) -> np.ndarray:
    """The previous implementation: Arrow compute, a null anywhere in a row's inputs drops it."""
    if selection is Selection.ALL:
        return np.ones(table.num_rows, dtype=bool)
    keep = pc.and_(pc.and_(table["has_full_future"], pc.invert(table["is_parked"])), table["label_valid"])
    if selection is Selection.EVAL:
        keep = pc.and_(keep, pc.greater_equal(table["future_displacement_m"], MIN_EVAL_DISPLACEMENT_M))
    return np.asarray(pc.fill_null(keep, False).to_numpy(zero_copy_only=False), dtype=bool)


def _table(rng: np.random.Generator, n: int, null_share: float) -> pa.Table:
    def flags() -> pa.Array:
        v = rng.random(n) < 0.7
        return pa.array(v, mask=rng.random(n) < null_share)

    disp = rng.choice([0.0, -0.0, 0.5, MIN_EVAL_DISPLACEMENT_M, np.nextafter(1.0, 0.0), 3.0, np.nan, np.inf], n)
    return pa.table({
        "has_full_future": flags(), "is_parked": flags(), "label_valid": flags(),
        "future_displacement_m": pa.array(disp.astype(np.float32), mask=rng.random(n) < null_share),
    })  # fmt: skip


@pytest.mark.parametrize("selection", list(Selection))
@pytest.mark.parametrize("null_share", [0.0, 0.2, 1.0])
@pytest.mark.parametrize("n", [0, 1, 7, 300])
def test_mask_and_count_equal_the_arrow_rule(selection: Selection, null_share: float, n: int) -> None:
    rng = np.random.default_rng(n + int(10 * null_share))
    table = _table(rng, n, null_share)
    want = _reference(table, selection)
    chunked = pa.concat_tables([table.slice(0, n // 2), table.slice(n // 2)])
    for t in (table, table.to_batches()[0] if n else table, chunked):
        mask = selection_mask(t, selection)
        assert mask.type == pa.bool_() and mask.null_count == 0
        np.testing.assert_array_equal(np.asarray(mask.to_numpy(zero_copy_only=False), dtype=bool), want)
        assert count_selected(t, selection) == int(want.sum())
