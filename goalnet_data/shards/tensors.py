"""numpy <-> Arrow for the shard's tensor columns (nested fixed-size lists, ragged per-goal lists)."""

from __future__ import annotations

import numpy as np
import pyarrow as pa
from numpy.typing import NDArray


def fixed_tensor(values: NDArray[np.generic], dtype: pa.DataType) -> pa.Array:
    """(R, *shape) numpy -> nested fixed-size list array of R rows."""
    arr = np.ascontiguousarray(values)
    out: pa.Array = pa.array(arr.reshape(-1), type=dtype)
    for n in reversed(arr.shape[1:]):
        out = pa.FixedSizeListArray.from_arrays(out, int(n))
    return out


def ragged_tensor(values: NDArray[np.generic], offsets: NDArray[np.int64], dtype: pa.DataType) -> pa.Array:
    """(P, *shape) numpy split into rows by ``offsets`` (R + 1,) -> list<nested fixed-size list>."""
    inner = fixed_tensor(values, dtype) if values.ndim > 1 else pa.array(np.ascontiguousarray(values), type=dtype)
    return pa.ListArray.from_arrays(pa.array(offsets.astype(np.int32)), inner)


def to_numpy(array: pa.Array | pa.ChunkedArray, shape: tuple[int, ...]) -> NDArray[np.generic]:
    """A fixed-tensor column -> (R, *shape) numpy (copy-free where Arrow allows)."""
    arr = array.combine_chunks() if isinstance(array, pa.ChunkedArray) else array
    flat = arr
    for _ in shape:
        flat = flat.flatten()
    out: NDArray[np.generic] = flat.to_numpy(zero_copy_only=False).reshape((len(arr), *shape))
    return out


def list_parts(array: pa.Array | pa.ChunkedArray) -> tuple[NDArray[np.int64], pa.Array]:
    """A list column -> ((R + 1,) offsets from 0, its values sliced to the rows)."""
    arr = array.combine_chunks() if isinstance(array, pa.ChunkedArray) else array
    offsets = arr.offsets.to_numpy().astype(np.int64)
    inner = arr.values.slice(int(offsets[0]), int(offsets[-1] - offsets[0]))
    return offsets - offsets[0], inner


def ragged_to_numpy(
    array: pa.Array | pa.ChunkedArray, shape: tuple[int, ...]
) -> tuple[NDArray[np.generic], NDArray[np.int64]]:
    """A ragged tensor column -> ((P, *shape) values, (R + 1,) offsets)."""
    offsets, inner = list_parts(array)
    if not shape:
        return inner.to_numpy(zero_copy_only=False), offsets
    return to_numpy(inner, shape), offsets
