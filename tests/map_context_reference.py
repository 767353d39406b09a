"""Slow references for the map context's fast paths (test oracles only)."""

from __future__ import annotations

import numpy as np

Array = np.ndarray


def clip_polygon_reference(poly: Array, box: tuple[float, float, float, float]) -> Array:
    """Sutherland-Hodgman clip of one (M, 2) polygon to the box (x0, x1, y0, y1), one vertex at a time.

    Per window edge: vertex i emits itself when inside, then the crossing of edge (i, i+1) when that edge crosses
    the clip line. May return fewer than 3 vertices.
    """
    x0, x1, y0, y1 = box
    out = poly
    for axis, limit, keep_below in ((0, x1, True), (0, x0, False), (1, y1, True), (1, y0, False)):
        if len(out) == 0:
            break
        v = out[:, axis] - limit
        inside = v <= 0 if keep_below else v >= 0
        nxt, v_n, in_n = np.roll(out, -1, axis=0), np.roll(v, -1), np.roll(inside, -1)
        pts = []
        for i in range(len(out)):
            if inside[i]:
                pts.append(out[i])
            if inside[i] != in_n[i]:
                pts.append(out[i] + v[i] / (v[i] - v_n[i]) * (nxt[i] - out[i]))
        out = np.array(pts).reshape(-1, 2)
    return out
