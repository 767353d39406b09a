"""numpy <-> Arrow for the shard's columns (flat, nested fixed-size lists, ragged per-goal lists).

The numpy -> Arrow direction builds arrays from their buffers (:func:`numeric_array`, :func:`bool_array`,
:func:`string_array`), never through ``pa.array``: that call imports pandas on first use when pandas is
installed (0.3-0.5 s per process) and checks each value. The arrays are equal to ``pa.array``'s.
"""

from __future__ import annotations

from collections.abc import Sequence

import numpy as np
import pyarrow as pa
from numpy.typing import NDArray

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

    Values are cast like ``np.asarray(values, dtype=...)``, except that, as in ``pa.array``, integers that do not
    fit ``dtype`` raise OverflowError and floats that are not whole numbers (or not finite) raise ValueError
    when ``dtype`` is an integer type: nothing is truncated or wrapped silently.
    """
    if dtype == pa.bool_():
        return bool_array(np.asarray(values, dtype=bool))
    try:
        np_type = _NUMPY_OF[dtype]
    except KeyError:
        raise TypeError(f"numeric_array: unsupported Arrow type {dtype}") from None
    src = np.asarray(values)
    if src.dtype != np_type and np.dtype(np_type).kind in "iu" and src.size:
        if src.dtype.kind == "f":  # as pa.array: a float that is not a whole number is refused, never truncated
            whole = np.isfinite(src) & (np.trunc(src) == src)
            if not whole.all():
                bad = src.reshape(-1)[int(np.argmin(whole.reshape(-1)))]
                raise ValueError(f"numeric_array: {bad!r} is not a whole number, cannot store it as {dtype}")
        elif src.dtype.kind not in "iub":
            raise TypeError(f"numeric_array: cannot store {src.dtype} values as {dtype}")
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


def encode_strings(values: Sequence[str]) -> tuple[NDArray[np.uint8], NDArray[np.int64]]:
    """Python strings -> (their UTF-8 bytes concatenated, (N + 1,) offsets): a table for :func:`take_strings`."""
    encoded = [v.encode("utf-8") for v in values]
    offsets = np.zeros(len(encoded) + 1, dtype=np.int64)
    np.cumsum([len(e) for e in encoded], out=offsets[1:])
    return np.frombuffer(b"".join(encoded), dtype=np.uint8), offsets


def take_strings(data: NDArray[np.uint8], offsets: NDArray[np.int64], index: NDArray[np.integer]) -> pa.Array:
    """``string_array([strings[i] for i in index])`` from :func:`encode_strings`' table, without a Python loop.

    The same buffers as :func:`string_array` (so the same bytes in a shard).
    """
    index = np.asarray(index, dtype=np.int64)
    lengths = offsets[index + 1] - offsets[index]
    out_off = np.zeros(len(index) + 1, dtype=np.int64)
    np.cumsum(lengths, out=out_off[1:])
    if out_off[-1] > _MAX_UTF8:
        raise ValueError(f"string_array: {out_off[-1]} bytes of text do not fit one string array")
    total = int(out_off[-1])
    pos = np.arange(total, dtype=np.int64) + np.repeat(offsets[index] - out_off[:-1], lengths)
    picked = np.ascontiguousarray(data[pos])
    return pa.Array.from_buffers(
        pa.string(), len(index), [None, pa.py_buffer(out_off.astype(np.int32)), pa.py_buffer(picked.tobytes())]
    )


def string_lists(values: list[list[str]]) -> pa.Array:
    """Lists of Python strings -> an Arrow ``list<string>`` array."""
    counts = np.fromiter((len(v) for v in values), dtype=np.int64, count=len(values))
    offsets = np.zeros(len(values) + 1, dtype=np.int64)
    np.cumsum(counts, out=offsets[1:])
    flat = [s for v in values for s in v]
    return pa.ListArray.from_arrays(numeric_array(offsets, pa.int32()), string_array(flat))


def column_values(array: pa.Array | pa.ChunkedArray) -> NDArray[np.generic]:
    """A flat Arrow column -> 1-D numpy, equal to ``to_numpy(zero_copy_only=False)``.

    Ints, floats and bools without nulls are read from their buffers (no copy for numbers): ``to_numpy`` imports
    pandas on first use in a process (0.3-0.5 s). Anything else (nulls, strings, other types) goes through it.
    """
    arr = array.combine_chunks() if isinstance(array, pa.ChunkedArray) else array
    if arr.null_count == 0:
        n, start = len(arr), arr.offset
        if arr.type == pa.bool_():
            if n == 0:
                return np.zeros(0, dtype=bool)
            bits = np.frombuffer(arr.buffers()[1], dtype=np.uint8)
            return np.unpackbits(bits, count=start + n, bitorder="little")[start:].astype(bool)
        np_type = _NUMPY_OF.get(arr.type)
        if np_type is not None:
            if n == 0:
                return np.zeros(0, dtype=np_type)
            item = np.dtype(np_type).itemsize
            out: NDArray[np.generic] = np.frombuffer(arr.buffers()[1], dtype=np_type, count=n, offset=start * item)
            return out
    return np.asarray(arr.to_numpy(zero_copy_only=False))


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
    out: NDArray[np.generic] = column_values(flat).reshape((len(arr), *shape))
    return out


def list_parts(array: pa.Array | pa.ChunkedArray) -> tuple[NDArray[np.int64], pa.Array]:
    """A list column -> ((R + 1,) offsets from 0, its values sliced to the rows)."""
    arr = array.combine_chunks() if isinstance(array, pa.ChunkedArray) else array
    offsets = column_values(arr.offsets).astype(np.int64)
    inner = arr.values.slice(int(offsets[0]), int(offsets[-1] - offsets[0]))
    return offsets - offsets[0], inner


def ragged_to_numpy(
    array: pa.Array | pa.ChunkedArray, shape: tuple[int, ...]
) -> tuple[NDArray[np.generic], NDArray[np.int64]]:
    """A ragged tensor column -> ((P, *shape) values, (R + 1,) offsets)."""
    offsets, inner = list_parts(array)
    if not shape:
        return column_values(inner), offsets
    return to_numpy(inner, shape), offsets
