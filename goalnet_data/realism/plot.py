"""Empirical CDF plots of one feature over several datasets, drawn with opencv (PNG, no matplotlib)."""

from __future__ import annotations

from pathlib import Path

import numpy as np
from numpy.typing import NDArray

from goalnet_data.shards.io import atomic_write_bytes

Array = NDArray[np.float64]

COLORS: tuple[tuple[int, int, int], ...] = (
    (200, 80, 0), (0, 140, 255), (0, 160, 0), (60, 20, 220), (180, 0, 180), (128, 128, 0), (0, 0, 0), (90, 90, 90),
)
"""BGR line colours, one per dataset in order (cycled)."""


def _range(samples: list[Array]) -> tuple[float, float]:
    """Plotted x range: the 1st to 99th percentile over all samples (whole range for small integer sets)."""
    allv = np.concatenate([s for s in samples if len(s)]) if any(len(s) for s in samples) else np.zeros(1)
    lo, hi = float(np.quantile(allv, 0.01)), float(np.quantile(allv, 0.99))
    if len(np.unique(allv)) <= 12:
        lo, hi = float(allv.min()), float(allv.max())
    if hi - lo < 1e-9:
        lo, hi = lo - 0.5, hi + 0.5
    pad = 0.03 * (hi - lo)
    return lo - pad, hi + pad


def cdf_png(path: str | Path, title: str, unit: str, labels: list[str], samples: list[Array]) -> None:
    """Write the empirical CDFs of ``samples`` (one line per label) to ``path`` as a 720 x 440 PNG."""
    import cv2

    if len(labels) != len(samples):
        raise ValueError(f"cdf_png: {len(labels)} labels for {len(samples)} samples")
    w, h, left, right, top, bottom = 720, 440, 60, 20, 40, 50
    img = np.full((h, w, 3), 255, dtype=np.uint8)
    lo, hi = _range(samples)

    def px(x: Array, y: Array) -> NDArray[np.int32]:
        u = left + (np.clip(x, lo, hi) - lo) / (hi - lo) * (w - left - right)
        v = h - bottom - y * (h - top - bottom)
        return np.stack([u, v], axis=-1).round().astype(np.int32)

    grey, black = (210, 210, 210), (0, 0, 0)
    font = cv2.FONT_HERSHEY_SIMPLEX
    for k in range(6):
        y = k / 5
        cv2.line(img, tuple(px(np.array([lo]), np.array([y]))[0]), tuple(px(np.array([hi]), np.array([y]))[0]), grey, 1)
        cv2.putText(img, f"{y:.1f}", (10, int(px(np.array([lo]), np.array([y]))[0][1]) + 5), font, 0.4, black, 1)
        x = lo + k / 5 * (hi - lo)
        u = int(px(np.array([x]), np.array([0.0]))[0][0])
        cv2.line(img, (u, top), (u, h - bottom), grey, 1)
        cv2.putText(img, f"{x:.3g}", (u - 15, h - bottom + 18), font, 0.4, black, 1)
    cv2.rectangle(img, (left, top), (w - right, h - bottom), black, 1)
    cv2.putText(img, f"{title} ({unit}), empirical CDF", (left, 25), font, 0.55, black, 1, cv2.LINE_AA)
    for i, (label, s) in enumerate(zip(labels, samples, strict=True)):
        color = COLORS[i % len(COLORS)]
        if len(s):
            xs = np.sort(np.asarray(s, dtype=np.float64))
            ys = np.arange(1, len(xs) + 1) / len(xs)
            # a step function: (x_k, F(x_{k-1})) -> (x_k, F(x_k))
            sx = np.concatenate([[lo], np.repeat(xs, 2), [hi]])
            sy = np.concatenate([[0.0, 0.0], np.repeat(ys[:-1], 2), [ys[-1], ys[-1]]])
            cv2.polylines(img, [px(sx, sy)], False, color, 2, cv2.LINE_AA)
        cv2.putText(img, f"{label} (n={len(s)})", (w - right - 260, h - bottom - 12 - 18 * i), font, 0.45, color, 1,
                    cv2.LINE_AA)
    ok, buf = cv2.imencode(".png", img)
    if not ok:
        raise ValueError(f"cdf_png: could not encode {path}")
    atomic_write_bytes(path, buf.tobytes())
