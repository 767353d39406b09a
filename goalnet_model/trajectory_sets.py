"""Fixed trajectory sets: MultiPath's k-means anchors, CoverNet's epsilon-coverage set, published sets from files."""

from __future__ import annotations

import json
from pathlib import Path

import numpy as np
from numpy.typing import NDArray

from goalnet_data.errors import GoalnetError
from goalnet_model.config import ModelConfig, ModelKind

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


def constant_velocity_base(speed_mps: NDArray[np.floating], steps: int, dt_s: float = 0.5) -> NDArray[np.float64]:
    """(S, T, 2) ``(v t, 0)``: each actor's current speed held along its heading (the residual models' base)."""
    t = np.arange(1, steps + 1, dtype=np.float64) * dt_s
    along = np.asarray(speed_mps, dtype=np.float64)[:, None] * t[None]
    return np.stack([along, np.zeros_like(along)], axis=-1)


_FRAMES = ("x_forward", "y_forward")


def load_trajectory_set(path: str | Path, steps: int = 12) -> F32:
    """A published fixed trajectory set (e.g. CoverNet's), as (K, T, 2) float32 in the actor frame.

    Formats (never pickle):

    - ``.npy``: a float array of shape (K, T, 2) in goalnet's actor frame (+x forward, +y left), metres, T
      points at 2 Hz from t + 0.5 s; read with ``allow_pickle=False``.
    - ``.json``: ``{"frame": "x_forward" | "y_forward", "trajectories": [[[x, y], ...], ...]}``; ``y_forward`` is
      nuscenes-devkit's agent frame (+y forward, +x right), as its published CoverNet sets are, converted here
      (x_ours = y, y_ours = -x). To convert the devkit's pickled sets, in its own environment:
      ``json.dump({"frame": "y_forward", "trajectories": np.asarray(pickle.load(f)).tolist()}, out)``.

    Raises:
        GoalnetError: unreadable file, unknown frame, wrong shape or non-finite values (naming the file).
    """
    p = Path(path)
    try:
        if p.suffix == ".npy":
            arr = np.load(p, allow_pickle=False)
            frame = "x_forward"
        elif p.suffix == ".json":
            doc = json.loads(p.read_text())
            if not isinstance(doc, dict) or "trajectories" not in doc:
                raise GoalnetError(f"{p}: expected an object with a 'trajectories' field")
            frame = str(doc.get("frame", "x_forward"))
            arr = np.asarray(doc["trajectories"], dtype=np.float64)
        else:
            raise GoalnetError(f"{p}: trajectory sets are .npy or .json files")
    except (OSError, ValueError) as exc:
        raise GoalnetError(f"{p}: cannot read the trajectory set: {exc}") from None
    if frame not in _FRAMES:
        raise GoalnetError(f"{p}: field frame: {frame!r} is not one of {_FRAMES}")
    arr = np.asarray(arr, dtype=np.float64)
    if arr.ndim != 3 or arr.shape[1:] != (steps, 2) or len(arr) == 0:
        raise GoalnetError(f"{p}: field trajectories: shape {arr.shape}, expected (K >= 1, {steps}, 2)")
    if not np.isfinite(arr).all():
        raise GoalnetError(f"{p}: field trajectories: non-finite values")
    if frame == "y_forward":
        arr = np.stack([arr[..., 1], -arr[..., 0]], axis=-1)
    out: F32 = arr.astype(np.float32)
    return out


def build_trajectory_set(
    cfg: ModelConfig, futures: NDArray[np.floating], speeds_mps: NDArray[np.floating], seed: int = 0
) -> F32:
    """MultiPath's anchors or CoverNet's set for ``cfg``, from training futures (S, T, 2) and speeds (S,).

    With ``cfg.residual`` the set is fitted to the offsets from the constant-velocity base (the models add the
    base back), so every model shares one output parameterisation; a published CoverNet set
    (``cfg.trajectory_set_path``) is loaded as is (absolute).
    """
    if cfg.kind is ModelKind.COVERNET and cfg.trajectory_set_path:
        return load_trajectory_set(cfg.trajectory_set_path, futures.shape[1])
    x = np.asarray(futures, dtype=np.float64)
    if cfg.residual:
        x = x - constant_velocity_base(speeds_mps, x.shape[1])
    if cfg.kind is ModelKind.MULTIPATH:
        return kmeans_anchors(x, cfg.num_anchors, seed=seed)
    if cfg.kind is ModelKind.COVERNET:
        return epsilon_cover(x, cfg.covernet_epsilon_m, seed=seed)
    raise ValueError(f"build_trajectory_set: {cfg.kind} has no trajectory set")
