"""flat_numpy equals pyarrow's to_numpy (offsets, slices, chunks, bools, every number type) without pandas."""

from __future__ import annotations

import subprocess
import sys

import numpy as np
import pyarrow as pa
import pytest

from goalnet_data.arrow_numpy import flat_numpy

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
            got, want = flat_numpy(part), part.to_numpy(zero_copy_only=False)
            assert got.dtype == want.dtype and got.shape == want.shape
            np.testing.assert_array_equal(got, want)
            assert np.array_equal(np.signbit(got), np.signbit(want)) if got.dtype.kind == "f" else True
    chunked = pa.chunked_array([arr.slice(0, n // 2), arr.slice(n // 2)], type=dtype)
    np.testing.assert_array_equal(flat_numpy(chunked), chunked.to_numpy())


def test_nulls_and_other_types_take_pyarrows_way() -> None:
    with_null = pa.array([1.0, None, 3.0])
    np.testing.assert_array_equal(flat_numpy(with_null), with_null.to_numpy(zero_copy_only=False))
    strings = pa.array(["a", "b"])
    assert flat_numpy(strings).tolist() == ["a", "b"]


def test_a_one_worker_build_does_not_import_pandas(tmp_path: object) -> None:
    """pandas costs 0.2-0.5 s per process on first use: the build and its row checks must not need it."""
    code = (
        "import sys; from goalnet_data.pipeline.build import build_dataset;"
        "from goalnet_data.pipeline.config import PipelineConfig; from goalnet_data.testing import ToySource;"
        "src = ToySource(num_scenes=2, num_agents=6, num_frames=20);"
        f"r = build_dataset(src, {str(tmp_path)!r} + '/o', PipelineConfig(), workers=1);"
        "assert r.rows > 0, r; print('pandas' in sys.modules)"
    )
    out = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, timeout=120, check=True)
    assert out.stdout.strip() == "False", out.stdout + out.stderr
