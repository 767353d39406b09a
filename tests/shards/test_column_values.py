"""column_values equals pyarrow's to_numpy (offsets, slices, chunks, bools, every number type)."""

from __future__ import annotations

import numpy as np
import pyarrow as pa
import pytest

from goalnet_data.shards.tensors import column_values

_TYPES = [pa.int8(), pa.int16(), pa.int32(), pa.int64(), pa.uint8(), pa.uint32(), pa.float16(), pa.float32(),
          pa.float64(), pa.bool_()]  # fmt: skip


@pytest.mark.parametrize("dtype", _TYPES)
@pytest.mark.parametrize("n", [0, 1, 7, 8, 9, 100])
def test_equal_to_to_numpy_on_slices_and_chunks(dtype: pa.DataType, n: int) -> None:
    rng = np.random.default_rng(n)
    if pa.types.is_boolean(dtype):
        values: np.ndarray = rng.random(n) < 0.5
    elif pa.types.is_floating(dtype):
        values = rng.normal(size=n).astype(dtype.to_pandas_dtype())
        if n > 3:
            values[1], values[2], values[3] = np.nan, -np.inf, -0.0
    else:
        values = rng.integers(0, 100, size=n).astype(dtype.to_pandas_dtype())
    arr = pa.array(values, type=dtype)
    for lo in range(min(n, 10) + 1):
        for length in (0, 1, n - lo):
            part = arr.slice(lo, length)
            got, want = column_values(part), part.to_numpy(zero_copy_only=False)
            assert got.dtype == want.dtype and got.shape == want.shape
            np.testing.assert_array_equal(got, want)
            assert np.array_equal(np.signbit(got), np.signbit(want)) if got.dtype.kind == "f" else True
    chunked = pa.chunked_array([arr.slice(0, n // 2), arr.slice(n // 2)], type=dtype)
    np.testing.assert_array_equal(column_values(chunked), chunked.to_numpy())


def test_nulls_and_other_types_take_pyarrows_way() -> None:
    with_null = pa.array([1.0, None, 3.0])
    np.testing.assert_array_equal(column_values(with_null), with_null.to_numpy(zero_copy_only=False))
    strings = pa.array(["a", "b"])
    assert column_values(strings).tolist() == ["a", "b"]

