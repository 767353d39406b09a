"""Physical bounds shared by the source readers (checked before a value reaches the lane graph or a shard).

- Coordinates: ``|x|, |y| <= MAX_ABS_COORD_M``, the input limit of :mod:`goalnet_data.limits` (one owner).
- Lane geometry: the lane graph's spatial index covers each segment's bounding box with 8 m cells; a map whose
  segments would need more than :data:`MAX_INDEX_CELLS` cells in all (a few absurdly long diagonal segments) is
  refused instead of allocating gigabytes.
"""

from __future__ import annotations

from collections.abc import Sequence

import numpy as np
from numpy.typing import NDArray

from goalnet_data.errors import SourceFormatError
from goalnet_data.limits import DEFAULT_LIMITS

MAX_ABS_COORD_M = DEFAULT_LIMITS.max_coordinate_m
MAX_INDEX_CELLS = 20_000_000
INDEX_CELL_M = 8.0


def check_coordinates(path: str, record: str, field: str, xy: NDArray[np.float64]) -> None:
    """Raise for a non-finite coordinate or one beyond :data:`MAX_ABS_COORD_M`."""
    arr = np.asarray(xy, dtype=np.float64)
    if arr.size == 0:
        return
    if not np.isfinite(arr).all():
        raise SourceFormatError(path, record, field, "non-finite coordinate")
    worst = float(np.abs(arr).max())
    if worst > MAX_ABS_COORD_M:
        raise SourceFormatError(path, record, field, f"coordinate {worst:.6g} m is beyond +-{MAX_ABS_COORD_M:.0e} m")


def check_index_size(path: str, record: str, polylines: Sequence[NDArray[np.float64]]) -> None:
    """Raise when indexing these polylines would need more than :data:`MAX_INDEX_CELLS` grid cells."""
    total = 0
    for line in polylines:
        if len(line) < 2:
            continue
        lo = np.floor(np.minimum(line[:-1], line[1:]) / INDEX_CELL_M)
        hi = np.floor(np.maximum(line[:-1], line[1:]) / INDEX_CELL_M)
        total += int(((hi - lo + 1).prod(axis=1)).sum())
        if total > MAX_INDEX_CELLS:
            raise SourceFormatError(
                path, record, "lanes", f"lane segments too long or too spread out to index (> {MAX_INDEX_CELLS} cells)"
            )
