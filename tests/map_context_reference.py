"""Slow references for the map context's fast paths (test oracles only)."""

from __future__ import annotations

import numpy as np

Array = np.ndarray


def clip_polygon_reference(poly: Array, box: tuple[float, float, float, float]) -> Array:
    """Sutherland-Hodgman clip of one (M, 2) polygon to the box; may return fewer than 3 vertices.

    Per window edge: vertex i emits itself when inside, then the crossing of edge (i, i+1) when that edge crosses
    the clip line (vectorized over the vertices; the same arithmetic and order as the one-vertex loop).
    """
    x0, x1, y0, y1 = box
    out = poly
    for axis, limit, keep_below in ((0, x1, True), (0, x0, False), (1, y1, True), (1, y0, False)):
        if len(out) == 0:
            break
        v = out[:, axis] - limit
        inside = v <= 0 if keep_below else v >= 0
        if inside.all():
            continue
        nxt = np.concatenate([out[1:], out[:1]])
        v_n = np.concatenate([v[1:], v[:1]])
        cross = inside != np.concatenate([inside[1:], inside[:1]])
        with np.errstate(divide="ignore", invalid="ignore"):  # t is only used where the edge crosses
            t = v / (v - v_n)
            hit = out + t[:, None] * (nxt - out)
        both = np.empty((len(out), 2, 2))
        both[:, 0] = out
        both[:, 1] = hit
        keep = np.stack([inside, cross], axis=1)
        out = both[keep]
    return out
