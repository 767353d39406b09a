"""The buffer-built Arrow arrays of shards/tensors equal ``pa.array``'s, and building them never imports pandas."""

from __future__ import annotations

import subprocess
import sys
from pathlib import Path

import numpy as np
import pyarrow as pa
import pytest

from goalnet_data.shards.tensors import (
    bool_array,
    fixed_tensor,
    numeric_array,
    ragged_tensor,
    string_array,
    string_lists,
)

ROOT = Path(__file__).resolve().parents[2]


@pytest.mark.parametrize("n", [0, 1, 7, 8, 9, 63, 64, 65, 1000])
def test_bool_arrays_equal_pa_array_for_every_length(n: int) -> None:
    rng = np.random.default_rng(n)
    v = rng.random(n) < 0.5
    ours, ref = bool_array(v), pa.array(v, type=pa.bool_())
    assert ours.equals(ref) and ours.to_pylist() == v.tolist()
    # the packed bits past the last value are zero (IPC writes whole bytes; identical files need them equal)
    assert (
        ours.buffers()[1] is not None and ours.buffers()[1].to_pybytes() == np.packbits(v, bitorder="little").tobytes()
    )


@pytest.mark.parametrize(
    ("dtype", "np_type"),
    [
        (pa.int8(), np.int8),
        (pa.int32(), np.int32),
        (pa.int64(), np.int64),
        (pa.float32(), np.float32),
        (pa.float64(), np.float64),
    ],
)
def test_numeric_arrays_equal_pa_array(dtype: pa.DataType, np_type: type[np.generic]) -> None:
    rng = np.random.default_rng(3)
    v = (rng.normal(size=101) * 100).astype(np_type)
    if np.dtype(np_type).kind == "f":
        v[[3, 5, 7]] = [np.nan, np.inf, -0.0]
    ours, ref = numeric_array(v, dtype), pa.array(v, type=dtype)
    assert ours.type == ref.type == dtype and len(ours) == len(ref) and ours.null_count == 0
    # the same bytes, NaN and -0.0 bit patterns included (Arrow's equals() calls NaN unequal)
    assert np.asarray(ours.to_numpy()).tobytes() == np.asarray(ref.to_numpy()).tobytes() == v.tobytes()
    strided = v[::2]
    assert numeric_array(strided, dtype).equals(pa.array(strided, type=dtype))


def test_integer_narrowing_is_checked_not_wrapped() -> None:
    assert numeric_array(np.array([0, 2**31 - 1], dtype=np.int64), pa.int32()).to_pylist() == [0, 2**31 - 1]
    with pytest.raises(OverflowError, match="int32"):
        numeric_array(np.array([0, 2**31], dtype=np.int64), pa.int32())
    with pytest.raises(TypeError, match="unsupported"):
        numeric_array(np.zeros(2), pa.string())


def test_float_to_integer_is_checked_not_truncated() -> None:
    """Whole floats are stored as pa.array stores them; fractions, NaN and infinities are refused, not cut."""
    whole = np.array([0.0, -3.0, 127.0])
    assert numeric_array(whole, pa.int8()).equals(pa.array(whole.astype(np.int8), type=pa.int8()))
    for bad in (np.array([1.0, 1.5]), np.array([np.nan]), np.array([2.0, np.inf])):
        with pytest.raises(ValueError, match="not a whole number"):
            numeric_array(bad, pa.int32())
        with pytest.raises(pa.ArrowInvalid):  # the behaviour numeric_array follows
            pa.array(bad, type=pa.int32())
    with pytest.raises(OverflowError, match="int8"):
        numeric_array(np.array([128.0]), pa.int8())
    with pytest.raises(TypeError, match="cannot store"):
        numeric_array(np.array(["1"]), pa.int32())


def test_strings_equal_pa_array_with_unicode_and_empties() -> None:
    values = ["", "scene-0061", "é", "日本語", "a\x00b", "", "🚗" * 3]
    assert string_array(values).equals(pa.array(values, type=pa.string()))
    assert string_array([]).equals(pa.array([], type=pa.string()))
    lists = [["a", "bb"], [], ["日本"], [""], []]
    assert string_lists(lists).equals(pa.array(lists, type=pa.list_(pa.string())))
    assert string_lists([]).equals(pa.array([], type=pa.list_(pa.string())))


def test_tensors_equal_the_pa_array_construction() -> None:
    rng = np.random.default_rng(5)
    v = rng.normal(size=(6, 4, 2)).astype(np.float32)
    ref = pa.FixedSizeListArray.from_arrays(pa.FixedSizeListArray.from_arrays(pa.array(v.reshape(-1)), 2), 4)
    assert fixed_tensor(v, pa.float32()).equals(ref)
    b = rng.random((5, 3)) < 0.5
    assert fixed_tensor(b, pa.bool_()).equals(pa.FixedSizeListArray.from_arrays(pa.array(b.reshape(-1)), 3))
    offsets = np.array([0, 2, 2, 6], dtype=np.int64)
    got = ragged_tensor(v, offsets, pa.float32())
    assert got.to_pylist() == [v[0:2].tolist(), [], v[2:6].tolist()]


def test_building_rows_does_not_import_pandas() -> None:
    code = (
        "import sys; import numpy as np, pyarrow as pa;"
        "from goalnet_data.shards.tensors import bool_array, numeric_array, string_lists, ragged_tensor;"
        "bool_array(np.ones(3, bool)); numeric_array(np.zeros(3), pa.float32()); string_lists([['a']]);"
        "r = ragged_tensor(np.zeros((2, 2), np.float32), np.array([0, 2]), pa.float32());"
        "from goalnet_data.shards.tensors import column_values, ragged_to_numpy;"  # and reading them back
        "column_values(bool_array(np.ones(3, bool)).slice(1)); ragged_to_numpy(r, (2,));"
        "print('pandas' in sys.modules)"
    )
    out = subprocess.run(
        [sys.executable, "-c", code], cwd=ROOT, capture_output=True, text=True, check=True, timeout=120
    )
    assert out.stdout.strip() == "False"


def test_column_values_equals_to_numpy_on_random_sliced_chunked_and_null_columns() -> None:
    from goalnet_data.shards.tensors import column_values

    rng = np.random.default_rng(5)
    for dtype in (pa.int8(), pa.int16(), pa.int32(), pa.int64(), pa.uint8(), pa.float32(), pa.float64(), pa.bool_()):
        for n in (0, 1, 9, 130):
            if dtype == pa.bool_():
                values = pa.array(rng.random(n) < 0.5)
            else:
                raw = rng.normal(0, 50, n) if pa.types.is_floating(dtype) else rng.integers(0, 100, n)
                values = pa.array(raw).cast(dtype)
            cases = [values, values.slice(min(3, n)), values.slice(min(n, 1), max(n - 5, 0))]
            cases.append(pa.chunked_array([values.slice(0, n // 2), values.slice(n // 2)], type=dtype))
            cases.append(pa.chunked_array([], type=dtype))
            for arr in cases:
                got, want = column_values(arr), np.asarray(arr.to_numpy(zero_copy_only=False))
                assert got.dtype == want.dtype and got.tolist() == want.tolist(), (dtype, n)
    floats = np.array([np.nan, -0.0, np.inf, 1.5], np.float32)  # bit patterns, not just values
    assert column_values(pa.array(floats)).view(np.uint32).tolist() == floats.view(np.uint32).tolist()
    with_null = pa.array([1.0, None, 3.0], pa.float32())  # nulls and strings: through to_numpy
    assert np.isnan(column_values(with_null)[1]) and column_values(with_null)[2] == 3.0
    assert column_values(pa.array(["a", "b"])).tolist() == ["a", "b"]
