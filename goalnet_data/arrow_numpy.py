"""Arrow -> numpy for flat arrays of numbers or bools, from their buffers.

``pa.Array.to_numpy`` (and ``ChunkedArray.to_numpy``) imports pandas on first use when pandas is installed:
0.2-0.5 s in every build process that reads a value back (the row check, the build statistics). These read the
buffers directly; an array with nulls, or of another type, still goes through ``to_numpy``.
"""

from __future__ import annotations

from typing import Any

import numpy as np
import pyarrow as pa
from numpy.typing import NDArray

_FLOAT_DTYPES = {16: np.float16, 32: np.float32, 64: np.float64}


def flat_numpy(arr: pa.Array | pa.ChunkedArray) -> NDArray[Any]:
    """A flat Arrow array (or chunked array) of numbers or bools as numpy (zero-copy for one chunk of numbers).

    Equal to ``arr.to_numpy(zero_copy_only=False)`` for those types; the result may be read-only.
    """
    if isinstance(arr, pa.ChunkedArray):
        if arr.num_chunks == 1:
            return flat_numpy(arr.chunk(0))
        parts = [flat_numpy(c) for c in arr.chunks]
        if not parts:
            return np.asarray(arr.to_numpy())
        return np.concatenate(parts)
    t = arr.type
    numeric = pa.types.is_floating(t) or pa.types.is_integer(t)
    if arr.null_count or not (numeric or pa.types.is_boolean(t)):
        return np.asarray(arr.to_numpy(zero_copy_only=False))
    n, off = len(arr), arr.offset
    data = arr.buffers()[1]
    if pa.types.is_boolean(t):
        if n == 0 or data is None:
            return np.zeros(0, dtype=bool)
        bits = np.frombuffer(data, dtype=np.uint8, count=(off + n + 7) // 8)
        out: NDArray[Any] = np.unpackbits(bits, bitorder="little")[off : off + n].view(bool)
        return out
    if pa.types.is_floating(t):
        dtype = np.dtype(_FLOAT_DTYPES[t.bit_width])
    else:
        dtype = np.dtype(f"{'i' if pa.types.is_signed_integer(t) else 'u'}{t.bit_width // 8}")
    if n == 0 or data is None:
        return np.zeros(0, dtype=dtype)
    return np.frombuffer(data, dtype=dtype, count=n, offset=off * dtype.itemsize)
