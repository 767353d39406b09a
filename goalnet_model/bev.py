"""Actor-centric bird's-eye-view rasters for the baselines (App. B.2), drawn with opencv from shard rows.

The shard stores no full map, only what each row carries, so the raster holds: the goal paths (the mapped lanes
ahead of the actor, drawn as 1-pixel polylines), the 20 closest actors' boxes (occupancy and speed), and the
actor's history and current box. Lanes behind or beside the actor that no goal path follows are absent; a
schema minor version adding local lane polylines would let this raster show them.

Image layout: heading up. Row ``r = ahead / res - x / res``, column ``c = size / 2 - y / res`` for an actor-frame
point ``(x, y)`` (so +y, the actor's left, is to the image's left).
"""

from __future__ import annotations

import cv2
import numpy as np
from numpy.typing import NDArray

from goalnet_model.config import BevConfig

F32 = NDArray[np.float32]
_SHIFT = 2  # opencv fixed-point fraction bits for sub-pixel drawing


def _box_corners(xy: NDArray[np.floating], yaw: NDArray[np.floating], size: NDArray[np.floating]) -> F32:
    """(..., 2) centres, (...,) yaws, (..., 2) [length, width] -> (..., 4, 2) corners."""
    half = np.asarray(size, dtype=np.float32) / 2.0  # (..., 2)
    local = np.array([[1, 1], [1, -1], [-1, -1], [-1, 1]], dtype=np.float32)  # (4, 2)
    pts = local * half[..., None, :]  # (..., 4, 2)
    c, s = np.cos(yaw)[..., None], np.sin(yaw)[..., None]
    x = c * pts[..., 0] - s * pts[..., 1] + xy[..., None, 0]
    y = s * pts[..., 0] + c * pts[..., 1] + xy[..., None, 1]
    out: F32 = np.stack([x, y], axis=-1).astype(np.float32)
    return out


def pixels_from_actor(cfg: BevConfig, xy: NDArray[np.floating]) -> NDArray[np.int32]:
    """(..., 2) actor-frame points -> (..., 2) opencv fixed-point pixel coordinates ``[col, row] * 2**shift``."""
    col = cfg.size_px / 2.0 - xy[..., 1] / cfg.resolution_m
    row = cfg.ahead_m / cfg.resolution_m - xy[..., 0] / cfg.resolution_m
    px = np.stack([col, row], axis=-1) * (1 << _SHIFT)
    limit = 1 << 20  # keep far points inside opencv's coordinate range
    out: NDArray[np.int32] = np.clip(np.round(px), -limit, limit).astype(np.int32)
    return out


def bev_rasters(
    cfg: BevConfig,
    paths_xy: NDArray[np.floating],
    paths_valid: NDArray[np.bool_],
    history_xy: NDArray[np.floating],
    history_valid: NDArray[np.bool_],
    length_m: NDArray[np.floating],
    width_m: NDArray[np.floating],
    neighbors_xy: NDArray[np.floating],
    neighbors_yaw: NDArray[np.floating],
    neighbors_size: NDArray[np.floating],
    neighbors_speed: NDArray[np.floating],
    neighbors_valid: NDArray[np.bool_],
) -> F32:
    """Rasterize B actors.

    Args:
        cfg: raster geometry.
        paths_xy: (B, N, L, 2) goal paths.
        paths_valid: (B, N, L) valid points.
        history_xy: (B, H, 2) history, current last.
        history_valid: (B, H).
        length_m: (B,) actor length.
        width_m: (B,) actor width.
        neighbors_xy: (B, K, 2) neighbour centres.
        neighbors_yaw: (B, K) neighbour headings relative to the actor.
        neighbors_size: (B, K, 2) [length, width].
        neighbors_speed: (B, K) m/s.
        neighbors_valid: (B, K).

    Returns:
        (B, 4, P, P) float32: lanes, occupancy, speed / 10, actor history and box.
    """
    b_count = paths_xy.shape[0]
    p = cfg.size_px
    out = np.zeros((b_count, cfg.channels, p, p), dtype=np.float32)
    path_px = pixels_from_actor(cfg, paths_xy)  # (B, N, L, 2)
    nb_px = pixels_from_actor(cfg, _box_corners(neighbors_xy, neighbors_yaw, neighbors_size))  # (B, K, 4, 2)
    zeros = np.zeros(b_count, dtype=np.float32)
    actor_box = _box_corners(np.zeros((b_count, 2)), zeros, np.stack([length_m, width_m], axis=-1))
    actor_px = pixels_from_actor(cfg, actor_box)  # (B, 4, 2)
    hist_px = pixels_from_actor(cfg, history_xy)  # (B, H, 2)
    n_hist = history_xy.shape[1]
    fade = np.linspace(0.4, 1.0, n_hist, dtype=np.float32)
    for b in range(b_count):  # one opencv call per channel per actor; drawing is done in C
        lanes = [path_px[b, n][paths_valid[b, n]] for n in range(path_px.shape[1]) if paths_valid[b, n].sum() >= 2]
        if lanes:
            cv2.polylines(out[b, 0], lanes, False, 1.0, 1, cv2.LINE_8, _SHIFT)
        ok = np.flatnonzero(neighbors_valid[b])
        if len(ok):
            cv2.fillPoly(out[b, 1], list(nb_px[b, ok]), 1.0, cv2.LINE_8, _SHIFT)
            for k in ok[::-1]:  # speed: farthest first, so the nearest actor's speed wins where boxes overlap
                cv2.fillPoly(out[b, 2], [nb_px[b, k]], float(neighbors_speed[b, k]) / 10.0, cv2.LINE_8, _SHIFT)
        hv = np.flatnonzero(history_valid[b])
        for i in range(len(hv) - 1):
            seg = hist_px[b, hv[i : i + 2]]
            cv2.polylines(out[b, 3], [seg], False, float(fade[hv[i + 1]]), 1, cv2.LINE_8, _SHIFT)
        cv2.fillPoly(out[b, 3], [actor_px[b]], 1.0, cv2.LINE_8, _SHIFT)
    return out
