"""The calibration bands of issue #15: how close a synthetic dataset must be to a real reference.

Each band compares one statistic of a candidate against the same statistic of the reference:

| statistic | band |
|---|---|
| speed median, p90 | +-20 % (relative) |
| share below 0.5 m/s | +-5 points |
| 6 s displacement median, p90 | +-20 % |
| turning share (App. D.1) | +-5 points |
| goals per actor (mean) | inside [min, max] of the real reference's per-scene means (scenes with >= 50 rows) |

A ``slack`` factor widens every band (small worlds are noisy: the test of a small default world uses it).
"""

from __future__ import annotations

import dataclasses

import numpy as np
from numpy.typing import NDArray

Array = NDArray[np.float64]


@dataclasses.dataclass(frozen=True)
class Band:
    """One band.

    Attributes:
        name: statistic, e.g. ``speed_mps.median``.
        feature: the feature it is computed from.
        stat: ``median``, ``p90`` or ``mean`` (``mean`` of a 0/1 feature is its share).
        relative: tolerance relative to the reference (0.2 = +-20 %), or None.
        absolute: absolute tolerance (0.05 = +-5 points of a share), or None.
    """

    name: str
    feature: str
    stat: str
    relative: float | None = None
    absolute: float | None = None


BANDS: tuple[Band, ...] = (
    Band("speed median", "speed_mps", "median", relative=0.20),
    Band("speed p90", "speed_mps", "p90", relative=0.20),
    Band("share below 0.5 m/s", "stopped", "mean", absolute=0.05),
    Band("6 s displacement median", "displacement_6s_m", "median", relative=0.20),
    Band("6 s displacement p90", "displacement_6s_m", "p90", relative=0.20),
    Band("turning share", "turning", "mean", absolute=0.05),
)
"""The bands against a single reference; goals per actor is checked against a range (:func:`check`)."""


@dataclasses.dataclass(frozen=True)
class BandResult:
    """A checked band: the candidate's value, the allowed interval, and whether it lies inside."""

    name: str
    value: float
    low: float
    high: float

    @property
    def ok(self) -> bool:
        """Inside the band (NaN never is)."""
        return bool(self.low <= self.value <= self.high)


def statistic(samples: Array, stat: str) -> float:
    """``median``, ``p90`` or ``mean`` of a sample; NaN when empty."""
    if len(samples) == 0:
        return float("nan")
    if stat == "median":
        return float(np.median(samples))
    if stat == "p90":
        return float(np.quantile(samples, 0.9))
    if stat == "mean":
        return float(np.mean(samples))
    raise ValueError(f"unknown statistic {stat!r}: median, p90 or mean")


def reference_statistics(reference: dict[str, Array]) -> dict[str, float]:
    """Band name -> the reference's statistic, from its feature samples."""
    return {b.name: statistic(reference[b.feature], b.stat) for b in BANDS}


def scene_goal_range(num_goals: Array, scene_ids: NDArray[np.str_], min_rows: int = 50) -> tuple[float, float]:
    """(min, max) over scenes with at least ``min_rows`` rows of the mean goals per actor: the real range."""
    big = [s for s in np.unique(scene_ids) if (scene_ids == s).sum() >= min_rows]
    means = [float(num_goals[scene_ids == s].mean()) for s in big]
    if not means:
        raise ValueError(f"no scene has {min_rows} or more rows")
    return min(means), max(means)


def check(
    candidate: dict[str, Array],
    reference: dict[str, float],
    goals_range: tuple[float, float],
    slack: float = 1.0,
) -> list[BandResult]:
    """Every band of :data:`BANDS`, plus goals per actor inside ``goals_range``.

    Args:
        candidate: feature -> samples of the dataset under test.
        reference: band name -> the real reference's statistic (:func:`reference_statistics`).
        goals_range: (low, high) of the mean goals per actor over the real scenes (:func:`scene_goal_range`).
        slack: widens every tolerance (and the goals range about its centre) by this factor (>= 1).
    """
    if slack < 1.0:
        raise ValueError(f"slack must be >= 1, got {slack}")
    out = []
    for b in BANDS:
        ref = reference[b.name]
        tol = (abs(ref) * b.relative if b.relative is not None else 0.0) + (b.absolute or 0.0)
        out.append(BandResult(b.name, statistic(candidate[b.feature], b.stat), ref - slack * tol, ref + slack * tol))
    lo, hi = goals_range
    mid, half = (lo + hi) / 2, (hi - lo) / 2
    out.append(BandResult("goals per actor (mean)", statistic(candidate["num_goals"], "mean"), mid - slack * half,
                          mid + slack * half))
    return out
