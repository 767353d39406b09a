"""Fig. 4 of the paper: min_3 along-track and cross-track error per horizon step, one line per model (opencv PNG).

Drawn with opencv and numpy (already dependencies), so no plotting library is needed.
"""

from __future__ import annotations

import os
from collections.abc import Mapping, Sequence
from pathlib import Path

import cv2
import numpy as np

_COLOURS = ((31, 119, 180), (255, 127, 14), (44, 160, 44), (214, 39, 40), (148, 103, 189), (140, 86, 75),
            (227, 119, 194), (127, 127, 127), (188, 189, 34), (23, 190, 207))  # fmt: skip
_W, _H, _M = 640, 420, 60  # image size and margin, pixels


def _bgr(rgb: tuple[int, int, int]) -> tuple[int, int, int]:
    return rgb[2], rgb[1], rgb[0]


def horizon_plot(
    title: str,
    curves: Mapping[str, Sequence[float]],
    spread: Mapping[str, Sequence[float]] | None = None,
    step_s: float = 0.5,
    y_label: str = "error, m",
) -> np.ndarray:
    """A (H, W, 3) uint8 BGR line plot of ``curves`` (name -> value per horizon step), +- ``spread`` as whiskers.

    Raises:
        ValueError: no curves, or curves of different lengths.
    """
    if not curves:
        raise ValueError("horizon_plot: no curves")
    lengths = {len(v) for v in curves.values()}
    if len(lengths) != 1:
        raise ValueError(f"horizon_plot: curves have different lengths {sorted(lengths)}")
    t = len(next(iter(curves.values())))
    top = max(
        max(float(np.max(np.asarray(v) + np.asarray((spread or {}).get(k, 0.0)))) for k, v in curves.items()), 1e-6
    )
    top = float(np.ceil(top * 1.1 * 2) / 2)
    img = np.full((_H, _W, 3), 255, np.uint8)
    x0, x1, y0, y1 = _M, _W - 170, _H - _M, 40

    def px(i: float, v: float) -> tuple[int, int]:
        return round(x0 + (x1 - x0) * (i + 1) / t), round(y0 - (y0 - y1) * v / top)

    cv2.rectangle(img, (x0, y1), (x1, y0), (0, 0, 0), 1)
    for k in range(1, t + 1):
        x, _ = px(k - 1, 0)
        cv2.line(img, (x, y0), (x, y0 + 4), (0, 0, 0), 1)
        if k % 2 == 0:
            cv2.putText(img, f"{k * step_s:g}", (x - 8, y0 + 18), cv2.FONT_HERSHEY_SIMPLEX, 0.4, (0, 0, 0), 1)
    for j in range(5):
        v = top * j / 4
        _, y = px(0, v)
        cv2.line(img, (x0 - 4, y), (x0, y), (0, 0, 0), 1)
        cv2.putText(img, f"{v:.1f}", (x0 - 40, y + 4), cv2.FONT_HERSHEY_SIMPLEX, 0.4, (0, 0, 0), 1)
    cv2.putText(img, title, (x0, 25), cv2.FONT_HERSHEY_SIMPLEX, 0.55, (0, 0, 0), 1)
    cv2.putText(img, "horizon, s", ((x0 + x1) // 2 - 30, _H - 15), cv2.FONT_HERSHEY_SIMPLEX, 0.45, (0, 0, 0), 1)
    cv2.putText(img, y_label, (5, y1 - 10), cv2.FONT_HERSHEY_SIMPLEX, 0.45, (0, 0, 0), 1)
    for n, (name, values) in enumerate(curves.items()):
        colour = _bgr(_COLOURS[n % len(_COLOURS)])
        pts = np.array([px(i, float(v)) for i, v in enumerate(values)], np.int32)
        cv2.polylines(img, [pts], False, colour, 2, cv2.LINE_AA)
        for i, v in enumerate((spread or {}).get(name, ())):
            x, ya = px(i, float(values[i]) - float(v))
            _, yb = px(i, float(values[i]) + float(v))
            cv2.line(img, (x, ya), (x, yb), colour, 1)
        ly = y1 + 18 * n + 10
        cv2.line(img, (x1 + 10, ly), (x1 + 30, ly), colour, 2)
        cv2.putText(img, name[:22], (x1 + 35, ly + 4), cv2.FONT_HERSHEY_SIMPLEX, 0.4, (0, 0, 0), 1)
    return img


def write_png(path: Path, image: np.ndarray) -> None:
    """Write a PNG atomically (temporary name, then rename)."""
    path.parent.mkdir(parents=True, exist_ok=True)
    ok, buf = cv2.imencode(".png", image)
    if not ok:
        raise ValueError(f"{path}: PNG encoding failed")
    tmp = path.with_name(path.name + ".tmp")
    tmp.write_bytes(buf.tobytes())
    os.replace(tmp, path)
