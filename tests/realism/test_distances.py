"""Wasserstein-1 and KS against slow, obvious reference computations."""

from __future__ import annotations

import itertools
import math

import numpy as np
import pytest

from goalnet_data.realism.distances import ks_statistic, wasserstein1


def _ks_loop(a: np.ndarray, b: np.ndarray) -> float:
    best = 0.0
    for x in list(a) + list(b):
        fa = sum(1 for v in a if v <= x) / len(a)
        fb = sum(1 for v in b if v <= x) / len(b)
        best = max(best, abs(fa - fb))
    return best


def _w1_quantiles(a: np.ndarray, b: np.ndarray) -> float:
    """W1 = integral over u in (0, 1) of |Qa(u) - Qb(u)|, summed over the pieces where both quantiles are constant."""
    a, b = np.sort(a), np.sort(b)
    cuts = sorted({k / len(a) for k in range(len(a) + 1)} | {k / len(b) for k in range(len(b) + 1)})
    total = 0.0
    for lo, hi in itertools.pairwise(cuts):
        u = (lo + hi) / 2
        total += (hi - lo) * abs(a[min(int(u * len(a)), len(a) - 1)] - b[min(int(u * len(b)), len(b) - 1)])
    return total


@pytest.mark.parametrize("seed", range(6))
def test_against_reference(seed: int) -> None:
    rng = np.random.default_rng(seed)
    a = rng.normal(size=int(rng.integers(1, 40)))
    b = rng.exponential(size=int(rng.integers(1, 50))).round(1)  # ties
    assert wasserstein1(a, b) == pytest.approx(_w1_quantiles(a, b), abs=1e-12)
    assert ks_statistic(a, b) == pytest.approx(_ks_loop(a, b), abs=1e-12)
    assert wasserstein1(a, b) == pytest.approx(wasserstein1(b, a), abs=1e-12)


def test_known_values() -> None:
    a = np.array([0.0, 1.0, 2.0, 3.0])
    assert wasserstein1(a, a + 2.5) == pytest.approx(2.5)
    assert ks_statistic(a, a + 10.0) == 1.0
    assert wasserstein1(a, a) == 0.0 and ks_statistic(a, a) == 0.0
    # 0/1 samples: both distances are the difference of the shares
    p, q = np.array([1.0, 0, 0, 0]), np.array([1.0, 1, 1, 0, 0])
    assert wasserstein1(p, q) == pytest.approx(0.6 - 0.25)
    assert ks_statistic(p, q) == pytest.approx(0.6 - 0.25)


def test_empty_and_bad_input() -> None:
    assert math.isnan(wasserstein1(np.zeros(0), np.ones(3)))
    assert math.isnan(ks_statistic(np.ones(2), np.zeros(0)))
    with pytest.raises(ValueError, match="non-finite"):
        wasserstein1(np.array([1.0, np.nan]), np.ones(2))
    with pytest.raises(ValueError, match="1-D"):
        ks_statistic(np.ones((2, 2)), np.ones(2))
