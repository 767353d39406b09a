"""``goalnet-data render``: one sample drawn like the paper's figures (opencv, PNG).

Goal paths in colour over the lanes they follow, the actor's history (blue) and ground-truth future (green),
its box (red) and the other actors (grey boxes), all in the world frame around the actor. Optional predictions
(K trajectories with probabilities) are drawn in orange with line width by probability.
"""

from __future__ import annotations

from pathlib import Path
from typing import Any

import numpy as np
from numpy.typing import NDArray

from goalnet_data.geometry.transforms import world_from_actor

Array = NDArray[np.float64]

_COLORS = [
    (230, 25, 75),
    (60, 180, 75),
    (0, 130, 200),
    (145, 30, 180),
    (70, 240, 240),
    (240, 50, 230),
    (210, 245, 60),
    (250, 190, 212),
    (0, 128, 128),
    (170, 110, 40),
]


def _box(xy: Array, yaw: float, length: float, width: float) -> Array:
    c, s = np.cos(yaw), np.sin(yaw)
    corners = np.array([[length, width], [length, -width], [-length, -width], [-length, width]]) * 0.5
    out: Array = np.asarray(xy, dtype=np.float64) + corners @ np.array([[c, s], [-s, c]])
    return out


def render_rows(
    rows: list[dict[str, Any]],
    out: str | Path,
    predictions: list[tuple[Array, Array]] | None = None,
    pixels_per_m: float = 6.0,
    margin_m: float = 15.0,
) -> None:
    """Draw rows (dicts of one sample's shard rows, as ``pyarrow.Table.to_pylist`` gives) into ``out`` (PNG).

    Args:
        rows: shard rows of one sample (one or more actors).
        out: PNG path.
        predictions: per row, ``(trajectories (K, T, 2) in the actor frame, probabilities (K,))``.
        pixels_per_m: scale.
        margin_m: margin around everything drawn.
    """
    import cv2

    layers: list[tuple[str, Array, tuple[int, int, int], int]] = []
    boxes: list[tuple[Array, tuple[int, int, int]]] = []
    actor_boxes: list[tuple[Array, tuple[int, int, int]]] = []
    for r_i, row in enumerate(rows):
        pose = np.array(row["world_from_actor"], dtype=np.float64)

        def world(points: Any, valid: Any = None, pose: Array = pose) -> Array:
            p = np.asarray(points, dtype=np.float64).reshape(-1, 2)
            if valid is not None:
                p = p[np.asarray(valid, dtype=bool).reshape(-1)]
            return world_from_actor(p[None], pose[None])[0] if len(p) else p

        for g, (path, valid) in enumerate(zip(row["goal_paths_xy"], row["goal_paths_valid"], strict=True)):
            layers.append(("lane", world(path, valid), (200, 200, 200), 9))
            color = _COLORS[g % len(_COLORS)]
            width = 3 if row["goal_followed"][g] else 1
            layers.append(("goal", world(path, valid), color, width))
        layers.append(("history", world(row["history_xy"], row["history_valid"]), (200, 80, 0), 2))
        fut = world(row["future_xy"], row["future_valid"])
        layers.append(("future", np.vstack([pose[None, :2], fut]) if len(fut) else fut, (0, 160, 0), 2))
        actor_boxes.append((_box(pose[:2], pose[2], row["length_m"], row["width_m"]), (0, 0, 220)))
        for xy, yaw, size, ok in zip(
            row["neighbors_xy"], row["neighbors_yaw"], row["neighbors_size"], row["neighbors_valid"], strict=True
        ):
            if ok:
                w = world(np.asarray(xy)[None])[0]
                boxes.append((_box(w, pose[2] + yaw, size[0], size[1]), (120, 120, 120)))
        if predictions is not None:
            trajs, probs = predictions[r_i]
            for traj, p in zip(trajs, probs, strict=True):
                t = world(traj)
                layers.append(("pred", np.vstack([pose[None, :2], t]), (0, 140, 255), max(1, round(1 + 5 * float(p)))))
    pts = [p for _, p, _, _ in layers if len(p)] + [b for b, _ in boxes + actor_boxes]
    allp = np.vstack(pts) if pts else np.zeros((1, 2))
    lo = allp.min(0) - margin_m
    hi = allp.max(0) + margin_m
    size = np.ceil((hi - lo) * pixels_per_m).astype(int)
    width_px, height_px = int(min(size[0], 4000)), int(min(size[1], 4000))
    img = np.full((height_px, width_px, 3), 255, np.uint8)

    def px(p: Array) -> NDArray[np.int32]:
        q = (p - lo) * pixels_per_m
        return np.stack([q[:, 0], height_px - q[:, 1]], axis=-1).round().astype(np.int32)

    for kind in ("lane", "goal", "pred", "history", "future"):
        for k, p, color, w in layers:
            if k == kind and len(p) >= 2:
                cv2.polylines(img, [px(p)], False, color, w, cv2.LINE_AA)
    for b, color in boxes + actor_boxes:  # the actors last, over the neighbour boxes
        cv2.fillPoly(img, [px(b)], color, cv2.LINE_AA)
    legend = ["goal paths (thick: followed)", "history", "future (truth)", "actor / others"]
    colors = [(230, 25, 75), (200, 80, 0), (0, 160, 0), (0, 0, 220)]
    for i, (text, color) in enumerate(zip(legend, colors, strict=True)):
        cv2.putText(img, text, (10, 20 + 18 * i), cv2.FONT_HERSHEY_SIMPLEX, 0.5, color, 1, cv2.LINE_AA)
    out = Path(out)
    out.parent.mkdir(parents=True, exist_ok=True)
    ok, buf = cv2.imencode(".png", img)
    if not ok:
        raise ValueError(f"render: could not encode {out}")
    out.write_bytes(buf.tobytes())
