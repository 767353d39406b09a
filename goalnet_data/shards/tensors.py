"""numpy <-> Arrow for the shard's columns (flat, nested fixed-size lists, ragged per-goal lists).

The numpy -> Arrow direction builds arrays from their buffers (:func:`numeric_array`, :func:`bool_array`,
:func:`string_array`), never through ``pa.array``: that call imports pandas on first use when pandas is
installed (0.3-0.5 s per process) and checks each value. The arrays are equal to ``pa.array``'s.
"""

from __future__ import annotations

import numpy as np
import pyarrow as pa
from numpy.typing import NDArray

from goalnet_data.arrow_numpy import flat_numpy

_NUMPY_OF: dict[pa.DataType, type[np.generic]] = {
    pa.int8(): np.int8,
    pa.int16(): np.int16,
    pa.int32(): np.int32,
    pa.int64(): np.int64,
    pa.uint8(): np.uint8,
    pa.float32(): np.float32,
    pa.float64(): np.float64,
}


def numeric_array(values: NDArray[np.generic] | list[int] | list[float], dtype: pa.DataType) -> pa.Array:
    """1-D numbers -> an Arrow array of ``dtype`` (an int or float type; bool: :func:`bool_array`).

    Values are cast like ``np.asarray(values, dtype=...)`` (the caller casts first where that matters).
    """
    if dtype == pa.bool_():
        return bool_array(np.asarray(values, dtype=bool))
    try:
        np_type = _NUMPY_OF[dtype]
    except KeyError:
        raise TypeError(f"numeric_array: unsupported Arrow type {dtype}") from None
    src = np.asarray(values)
    if src.dtype != np_type and src.dtype.kind in "iub" and np.dtype(np_type).kind in "iu" and src.size:
        info = np.iinfo(np.dtype(np_type).str)
        lo, hi = src.min(), src.max()
        if lo < info.min or hi > info.max:
            raise OverflowError(f"numeric_array: values in [{lo}, {hi}] do not fit {dtype}")
    arr = np.ascontiguousarray(src.astype(np_type, copy=False).reshape(-1))
    return pa.Array.from_buffers(dtype, len(arr), [None, pa.py_buffer(arr)])


def bool_array(values: NDArray[np.bool_] | list[bool]) -> pa.Array:
    """1-D bools -> an Arrow bool array (bit-packed, least significant bit first, as Arrow stores them)."""
    arr = np.asarray(values, dtype=bool).reshape(-1)
    bits = np.packbits(arr, bitorder="little")
    return pa.Array.from_buffers(pa.bool_(), len(arr), [None, pa.py_buffer(bits)])


_MAX_UTF8 = (1 << 31) - 1


def string_array(values: list[str]) -> pa.Array:
    """Python strings -> an Arrow ``string`` array (UTF-8, 32-bit offsets)."""
    encoded = [v.encode("utf-8") for v in values]
    offsets = np.zeros(len(encoded) + 1, dtype=np.int64)
    np.cumsum([len(e) for e in encoded], out=offsets[1:])
    if offsets[-1] > _MAX_UTF8:
        raise ValueError(f"string_array: {offsets[-1]} bytes of text do not fit one string array")
    data = b"".join(encoded)
    return pa.Array.from_buffers(
        pa.string(), len(encoded), [None, pa.py_buffer(offsets.astype(np.int32)), pa.py_buffer(data)]
    )


def string_lists(values: list[list[str]]) -> pa.Array:
    """Lists of Python strings -> an Arrow ``list<string>`` array."""
    counts = np.fromiter((len(v) for v in values), dtype=np.int64, count=len(values))
    offsets = np.zeros(len(values) + 1, dtype=np.int64)
    np.cumsum(counts, out=offsets[1:])
    flat = [s for v in values for s in v]
    return pa.ListArray.from_arrays(numeric_array(offsets, pa.int32()), string_array(flat))


def fixed_tensor(values: NDArray[np.generic], dtype: pa.DataType) -> pa.Array:
    """(R, *shape) numpy -> nested fixed-size list array of R rows."""
    arr = np.ascontiguousarray(values)
    out: pa.Array = numeric_array(arr.reshape(-1), dtype)
    for n in reversed(arr.shape[1:]):
        out = pa.FixedSizeListArray.from_arrays(out, int(n))
    return out


def ragged_tensor(values: NDArray[np.generic], offsets: NDArray[np.int64], dtype: pa.DataType) -> pa.Array:
    """(P, *shape) numpy split into rows by ``offsets`` (R + 1,) -> list<nested fixed-size list>."""
    inner = fixed_tensor(values, dtype) if values.ndim > 1 else numeric_array(values, dtype)
    return pa.ListArray.from_arrays(numeric_array(offsets, pa.int32()), inner)


def to_numpy(array: pa.Array | pa.ChunkedArray, shape: tuple[int, ...]) -> NDArray[np.generic]:
    """A fixed-tensor column -> (R, *shape) numpy (copy-free where Arrow allows)."""
    arr = array.combine_chunks() if isinstance(array, pa.ChunkedArray) else array
    flat = arr
    for _ in shape:
        flat = flat.flatten()
    out: NDArray[np.generic] = flat_numpy(flat).reshape((len(arr), *shape))
    return out


def list_parts(array: pa.Array | pa.ChunkedArray) -> tuple[NDArray[np.int64], pa.Array]:
    """A list column -> ((R + 1,) offsets from 0, its values sliced to the rows)."""
    arr = array.combine_chunks() if isinstance(array, pa.ChunkedArray) else array
    offsets = flat_numpy(arr.offsets).astype(np.int64)
    inner = arr.values.slice(int(offsets[0]), int(offsets[-1] - offsets[0]))
    return offsets - offsets[0], inner


def ragged_to_numpy(
    array: pa.Array | pa.ChunkedArray, shape: tuple[int, ...]
) -> tuple[NDArray[np.generic], NDArray[np.int64]]:
    """A ragged tensor column -> ((P, *shape) values, (R + 1,) offsets)."""
    offsets, inner = list_parts(array)
    if not shape:
        return flat_numpy(inner), offsets
    return to_numpy(inner, shape), offsets
