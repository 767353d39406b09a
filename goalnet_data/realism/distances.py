"""Distances between two one-dimensional samples: Wasserstein-1 and the two-sample Kolmogorov-Smirnov statistic.

Both are computed exactly from the empirical distribution functions F and G (no binning):

- W1 = integral |F(x) - G(x)| dx, in the feature's unit (for 0/1 features: the difference of the shares);
- KS = sup_x |F(x) - G(x)|, unitless in [0, 1].

Either sample empty gives NaN (reported as "n/a").
"""

from __future__ import annotations

import numpy as np
from numpy.typing import NDArray

Array = NDArray[np.float64]


def _cdfs(a: Array, b: Array) -> tuple[Array, Array, Array]:
    """Sorted union of the sample values and both empirical CDFs evaluated there (right-continuous)."""
    a = np.sort(np.asarray(a, dtype=np.float64))
    b = np.sort(np.asarray(b, dtype=np.float64))
    grid = np.unique(np.concatenate([a, b]))
    fa = np.searchsorted(a, grid, side="right") / len(a)
    fb = np.searchsorted(b, grid, side="right") / len(b)
    return grid, fa, fb


def _check(a: Array, b: Array) -> bool:
    for name, x in (("a", a), ("b", b)):
        if np.asarray(x).ndim != 1:
            raise ValueError(f"sample {name} must be 1-D, got shape {np.asarray(x).shape}")
        if not np.all(np.isfinite(x)):
            raise ValueError(f"sample {name} holds non-finite values")
    return len(a) > 0 and len(b) > 0


def wasserstein1(a: Array, b: Array) -> float:
    """Wasserstein-1 (earth mover's) distance between the empirical distributions of ``a`` and ``b``."""
    if not _check(a, b):
        return float("nan")
    grid, fa, fb = _cdfs(a, b)
    if len(grid) < 2:
        return 0.0
    return float(np.sum(np.abs(fa[:-1] - fb[:-1]) * np.diff(grid)))


def ks_statistic(a: Array, b: Array) -> float:
    """Two-sample Kolmogorov-Smirnov statistic sup |F_a - F_b|."""
    if not _check(a, b):
        return float("nan")
    _, fa, fb = _cdfs(a, b)
    return float(np.max(np.abs(fa - fb)))
