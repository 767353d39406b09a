"""Fixed trajectory sets from training futures: MultiPath's k-means anchors, CoverNet's epsilon-coverage set."""

from __future__ import annotations

import numpy as np
from numpy.typing import NDArray

F32 = NDArray[np.float32]


def kmeans_anchors(futures: NDArray[np.floating], k: int, iterations: int = 30, seed: int = 0) -> F32:
    """k-means on flattened trajectories (squared L2 over all points), k-means++ initialisation.

    Args:
        futures: (S, T, 2) training futures in the actor frame.
        k: number of anchors; fewer distinct futures than k leaves duplicates (harmless).
        iterations: Lloyd iterations.
        seed: initialisation seed.

    Returns:
        (k, T, 2) anchors.
    """
    x = np.asarray(futures, dtype=np.float64).reshape(len(futures), -1)  # (S, 2T)
    if len(x) == 0:
        raise ValueError("kmeans_anchors: no training futures")
    rng = np.random.default_rng(seed)
    centers = [x[rng.integers(len(x))]]
    d2 = ((x - centers[0]) ** 2).sum(-1)  # (S,)
    for _ in range(1, k):
        total = d2.sum()
        idx = int(rng.choice(len(x), p=d2 / total)) if total > 0 else int(rng.integers(len(x)))
        centers.append(x[idx])
        d2 = np.minimum(d2, ((x - x[idx]) ** 2).sum(-1))
    c = np.stack(centers)  # (k, 2T)
    for _ in range(iterations):
        dist = ((x[:, None, :] - c[None]) ** 2).sum(-1)  # (S, k)
        assign = dist.argmin(-1)  # (S,)
        counts = np.bincount(assign, minlength=k)  # (k,)
        sums = np.zeros_like(c)
        np.add.at(sums, assign, x)
        c = np.where(counts[:, None] > 0, sums / np.maximum(counts, 1)[:, None], c)
    out: F32 = c.reshape(k, *futures.shape[1:]).astype(np.float32)
    return out


def epsilon_cover(
    futures: NDArray[np.floating], epsilon_m: float, max_size: int = 4096, max_samples: int = 5000, seed: int = 0
) -> F32:
    """A fixed CoverNet trajectory set: greedy set cover so every training future lies within ``epsilon_m``.

    Distance between trajectories is CoverNet's: the maximum pointwise L2 distance. Each step adds the training
    future that covers the most still-uncovered futures, until all are covered or ``max_size`` is reached.

    Args:
        futures: (S, T, 2) training futures.
        epsilon_m: coverage tolerance.
        max_size: cap on the set size.
        max_samples: futures beyond this are subsampled first (the cover matrix is quadratic in their number).
        seed: order of ties.

    Returns:
        (M, T, 2) trajectory set.
    """
    x = np.asarray(futures, dtype=np.float32)
    if len(x) == 0:
        raise ValueError("epsilon_cover: no training futures")
    rng = np.random.default_rng(seed)
    x = x[rng.permutation(len(x))[:max_samples]]
    uncovered = np.ones(len(x), dtype=bool)
    chosen: list[int] = []
    # cover[i, j]: future j within epsilon of future i (computed in blocks to bound memory)
    cover = np.zeros((len(x), len(x)), dtype=bool)
    block = max(1, 2_000_000 // max(1, len(x) * x.shape[1]))
    for start in range(0, len(x), block):
        d = np.linalg.norm(x[start : start + block, None] - x[None], axis=-1).max(-1)  # (b, S)
        cover[start : start + block] = d <= epsilon_m
    while uncovered.any() and len(chosen) < max_size:
        gain = (cover & uncovered[None]).sum(-1)  # (S,)
        best = int(gain.argmax())
        chosen.append(best)
        uncovered &= ~cover[best]
    out: F32 = x[chosen].copy()
    return out
