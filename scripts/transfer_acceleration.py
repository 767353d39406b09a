"""Issue #15 item 3: how well a dataset's row acceleration predicts the next 2 s (the predictive slope).

Usage: python scripts/transfer_acceleration.py NAME=SHARDS_DIR ...

For the eval rows (App. B.1) with speed > 1 m/s and a valid acceleration, the realised mean along-track
acceleration over the next 2 s, ``a_real = (x(2 s) - 2 v_x) / 2`` in the actor frame (x(2 s) the future's
along-track position, v_x the row's velocity), is regressed on the row's along-track acceleration; prints the
least-squares slope (1 = the estimate is what follows, 0 = it predicts nothing), the correlation and the rows.
Diagnosis only.
"""

from __future__ import annotations

import sys

import numpy as np

from goalnet_model.loader import Selection, ShardStream


def slope(shards: str) -> tuple[float, float, int, int]:
    """(slope, correlation, rows used, eval rows) of one dataset."""
    est, real, total = [], [], 0
    for b in ShardStream(shards, 512, Selection.EVAL):
        st = b.state.numpy().astype(np.float64)
        fut = b.future_xy.numpy().astype(np.float64)
        total += len(st)
        use = (b.speed_mps.numpy() > 1.0) & (st[:, 9] > 0.5) & b.future_valid.numpy()[:, 3]
        est.append(st[use, 2])
        real.append((fut[use, 3, 0] - 2.0 * st[use, 0]) / 2.0)
    a, r = np.concatenate(est), np.concatenate(real)
    k = float(np.cov(a, r)[0, 1] / np.var(a, ddof=1))
    return k, float(np.corrcoef(a, r)[0, 1]), len(a), total


def main() -> int:
    """Print one table row per NAME=DIR."""
    print("| dataset | eval rows | rows used | slope | correlation |\n|---|---:|---:|---:|---:|")
    for arg in sys.argv[1:]:
        name, _, path = arg.partition("=")
        k, c, n, total = slope(path)
        print(f"| {name} | {total} | {n} | {k:.3f} | {c:.2f} |")
    return 0


if __name__ == "__main__":
    sys.exit(main())
