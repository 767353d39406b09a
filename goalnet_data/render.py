"""``goalnet-data render``: one sample drawn like the paper's figures (opencv; PNG or JPEG by file extension).

What is drawn, bottom to top, in the world frame around the actor(s): the drivable area and crosswalks, the local
lane centerlines and the traffic controls (stop lines; signs and lights as dots) from the row's map context
(:mod:`goalnet_data.map_context`, when the shard carries it; no map otherwise), the goal paths (each in its own
colour from :data:`GOAL_COLORS`, which no other element uses; thick: the path the actor follows), the predictions
(when given) with line width by probability and the top-k labelled with their probability, the history, the ground-
truth future, the other actors and the actor. A side panel holds the legend, built from what was actually drawn, so
it cannot disagree with the picture; a scale bar sits in the lower left; the title names the scene, sample and actor
ids in full.

All colours are RGB here (converted to opencv's BGR when drawing).
"""

from __future__ import annotations

import dataclasses
import importlib
import logging
import textwrap
from collections.abc import Callable
from pathlib import Path
from typing import Any, Protocol

import numpy as np
import pyarrow as pa
from numpy.typing import NDArray

from goalnet_data.geometry.transforms import world_from_actor

log = logging.getLogger(__name__)

Array = NDArray[np.float64]
RGB = tuple[int, int, int]

IMAGE_SUFFIXES = (".png", ".jpg", ".jpeg")
"""File types :func:`render_rows` writes, chosen by the output's extension."""

DRIVABLE_COLOR: RGB = (226, 226, 226)
CROSSWALK_COLOR: RGB = (205, 215, 235)
LANE_COLOR: RGB = (150, 150, 150)
HISTORY_COLOR: RGB = (31, 90, 200)
FUTURE_COLOR: RGB = (0, 0, 0)
PREDICTION_COLOR: RGB = (220, 20, 60)
ACTOR_COLOR: RGB = (255, 140, 0)
OTHER_COLOR: RGB = (95, 95, 95)
CONTROL_COLOR: RGB = (255, 0, 255)
GOAL_COLORS: tuple[RGB, ...] = (
    (0, 150, 136),
    (148, 0, 211),
    (128, 128, 0),
    (0, 191, 255),
    (139, 69, 19),
    (255, 105, 180),
    (50, 205, 50),
    (199, 163, 0),
    (0, 100, 0),
    (106, 90, 205),
)
"""One colour per goal path (cycled past ten goals); none is used by any other element."""

ELEMENT_COLORS: dict[str, RGB] = {
    "drivable area": DRIVABLE_COLOR,
    "crosswalk": CROSSWALK_COLOR,
    "lane centerline": LANE_COLOR,
    "history": HISTORY_COLOR,
    "future (truth)": FUTURE_COLOR,
    "prediction": PREDICTION_COLOR,
    "actor": ACTOR_COLOR,
    "other actors": OTHER_COLOR,
    "stop line / sign / light": CONTROL_COLOR,
}

TOP_K_LABELLED = 3
"""Predictions whose probability is written next to their end point (the most probable ones)."""

_PANEL_PX = 250
_FONT = 0  # cv2.FONT_HERSHEY_SIMPLEX


class MapContextLike(Protocol):
    """The fields of ``goalnet_data.map_context.MapContext`` that a render reads (actor frame, metres)."""

    @property
    def lane_xy(self) -> tuple[NDArray[np.float32], ...]: ...  # noqa: D102

    @property
    def polygon_xy(self) -> tuple[NDArray[np.float32], ...]: ...  # noqa: D102

    @property
    def polygon_kind(self) -> NDArray[np.int8]: ...  # noqa: D102


@dataclasses.dataclass(frozen=True)
class LegendEntry:
    """One legend line: a label and the colour it is drawn in."""

    label: str
    color: RGB


def has_map_context(column_names: list[str]) -> bool:
    """Whether a shard's columns include map context (``map_*`` besides the ``map_name`` key)."""
    return any(name.startswith("map_") and name != "map_name" for name in column_names)


def context_reader(table: pa.Table) -> Callable[[int], Any] | None:
    """``row -> MapContext`` over a table, or None when this goalnet or the table has no map context."""
    if not has_map_context(table.column_names):
        return None
    try:  # by name: the module arrives with the map-context columns (fair-experiments branch)
        module = importlib.import_module("goalnet_data.map_context")
    except ImportError:
        return None
    from_table = module.map_context_from_table

    def read(row: int) -> Any:
        return from_table(table, row)

    return read


def map_contexts(table: pa.Table) -> list[Any] | None:
    """Each row's map context, or None when this goalnet or the shard has none (the render then draws no map)."""
    read = context_reader(table)
    return None if read is None else [read(i) for i in range(table.num_rows)]


def _box(xy: Array, yaw: float, length: float, width: float) -> Array:
    c, s = np.cos(yaw), np.sin(yaw)
    corners = np.array([[length, width], [length, -width], [-length, -width], [-length, width]]) * 0.5
    out: Array = np.asarray(xy, dtype=np.float64) + corners @ np.array([[c, s], [-s, c]])
    return out


def _bgr(color: RGB) -> tuple[int, int, int]:
    return (color[2], color[1], color[0])


@dataclasses.dataclass
class _Scene:
    """Everything to draw, in world coordinates."""

    polygons: list[tuple[Array, RGB]] = dataclasses.field(default_factory=list)
    lines: list[tuple[str, Array, RGB, int]] = dataclasses.field(default_factory=list)  # (kind, (K, 2), colour, px)
    boxes: list[tuple[Array, RGB]] = dataclasses.field(default_factory=list)
    labels: list[tuple[Array, str, RGB]] = dataclasses.field(default_factory=list)
    legend: dict[str, RGB] = dataclasses.field(default_factory=dict)
    notes: list[str] = dataclasses.field(default_factory=list)


def _collect(
    rows: list[dict[str, Any]],
    predictions: list[tuple[Array, Array]] | None,
    contexts: list[Any] | None,
) -> _Scene:
    sc = _Scene()
    total_goals = sum(len(row["goal_paths_xy"]) for row in rows)
    per_goal = total_goals <= len(GOAL_COLORS)  # else goal k of every actor shares colour k
    goal_names: dict[RGB, list[str]] = {}
    goals_used = 0
    for r_i, row in enumerate(rows):
        pose = np.array(row["world_from_actor"], dtype=np.float64)

        def world(points: Any, valid: Any = None, pose: Array = pose) -> Array:
            p = np.asarray(points, dtype=np.float64).reshape(-1, 2)
            if valid is not None:
                p = p[np.asarray(valid, dtype=bool).reshape(-1)]
            return world_from_actor(p[None], pose[None])[0] if len(p) else p

        ctx = contexts[r_i] if contexts is not None else None
        if ctx is not None:
            for poly, kind in zip(ctx.polygon_xy, np.asarray(ctx.polygon_kind).tolist(), strict=True):
                name = "drivable area" if int(kind) == 1 else "crosswalk"
                if len(poly) >= 3:
                    sc.polygons.append((world(poly), ELEMENT_COLORS[name]))
                    sc.legend[name] = ELEMENT_COLORS[name]
            for lane in ctx.lane_xy:
                if len(lane) >= 2:
                    sc.lines.append(("lane", world(lane), LANE_COLOR, 2))
                    sc.legend["lane centerline"] = LANE_COLOR
            for segment in np.asarray(getattr(ctx, "control_xy", np.zeros((0, 2, 2)))).reshape(-1, 2, 2):
                sc.lines.append(("control", world(segment), CONTROL_COLOR, 3))  # a sign or light: both ends equal
                sc.legend["stop line / sign / light"] = CONTROL_COLOR
        for g, (path, valid) in enumerate(zip(row["goal_paths_xy"], row["goal_paths_valid"], strict=True)):
            number = goals_used + g if per_goal else g
            color = GOAL_COLORS[number % len(GOAL_COLORS)]
            followed = bool(row["goal_followed"][g])
            sc.lines.append(("goal", world(path, valid), color, 4 if followed else 2))
            names = goal_names.setdefault(color, [])
            name = f"{number + 1}" + (" (followed)" if followed and per_goal else "")
            if name not in names:
                names.append(name)
        goals_used += len(row["goal_paths_xy"])
        hist = world(row["history_xy"], row["history_valid"])
        if len(hist) >= 2:
            sc.lines.append(("history", hist, HISTORY_COLOR, 2))
            sc.legend["history"] = HISTORY_COLOR
        fut = world(row["future_xy"], row["future_valid"])
        if len(fut):
            sc.lines.append(("future", np.vstack([pose[None, :2], fut]), FUTURE_COLOR, 2))
            sc.legend["future (truth)"] = FUTURE_COLOR
        sc.boxes.append((_box(pose[:2], pose[2], row["length_m"], row["width_m"]), ACTOR_COLOR))
        sc.legend["actor"] = ACTOR_COLOR
        for xy, yaw, size, ok in zip(
            row["neighbors_xy"], row["neighbors_yaw"], row["neighbors_size"], row["neighbors_valid"], strict=True
        ):
            if ok:
                w = world(np.asarray(xy)[None])[0]
                sc.boxes.insert(0, (_box(w, pose[2] + yaw, size[0], size[1]), OTHER_COLOR))
                sc.legend["other actors"] = OTHER_COLOR
        if predictions is not None:
            trajs, probs = predictions[r_i]
            order = np.argsort(-np.asarray(probs, dtype=np.float64), kind="stable")
            for rank, k in enumerate(order):
                t = np.vstack([pose[None, :2], world(trajs[k])])
                p = float(probs[k])
                sc.lines.append(("pred", t, PREDICTION_COLOR, max(1, round(1 + 5 * p))))
                sc.legend[f"prediction (top {TOP_K_LABELLED}: probability)"] = PREDICTION_COLOR
                if rank < TOP_K_LABELLED:
                    sc.labels.append((t[-1], f"{rank + 1}: {p:.2f}", PREDICTION_COLOR))
    shared = "" if per_goal or len(rows) == 1 else " of each actor"
    goal_legend = {
        ("goal " if len(names) == 1 else "goals ") + ", ".join(names) + shared: color
        for color, names in goal_names.items()
    }
    sc.legend = {**goal_legend, **sc.legend}
    if goal_legend:
        sc.notes.append("thick goal path: followed (App. A.1)")
    return sc


def legend_entries(
    rows: list[dict[str, Any]],
    predictions: list[tuple[Array, Array]] | None = None,
    contexts: list[Any] | None = None,
) -> list[LegendEntry]:
    """The legend :func:`render_rows` draws for these inputs: one entry per kind of element actually drawn."""
    return [LegendEntry(k, v) for k, v in _collect(rows, predictions, contexts).legend.items()]


def _title(rows: list[dict[str, Any]]) -> str:
    if not rows:
        return "no rows"
    first = rows[0]
    actors = f"actor {first['actor_id']}" if len(rows) == 1 else f"{len(rows)} actors"
    return f"scene {first['scene_id']} | sample {first['sample_id']} | {actors}"


def _scale_length_m(span_m: float) -> float:
    """A round scale-bar length near a fifth of the span (1, 2, 5 x 10^k m)."""
    target = max(span_m / 5.0, 1e-3)
    base = 10 ** np.floor(np.log10(target))
    return float(max(m * base for m in (1, 2, 5) if m * base <= target))


def encode_image(img: NDArray[np.uint8], out: str | Path) -> bytes:
    """An opencv BGR image encoded by ``out``'s extension (PNG or JPEG).

    Raises:
        ValueError: an extension not in :data:`IMAGE_SUFFIXES`, or opencv cannot encode.
    """
    import cv2

    suffix = Path(out).suffix.lower()
    if suffix not in IMAGE_SUFFIXES:
        raise ValueError(f"{out}: unknown image type {suffix or '(none)'!r}, use one of {', '.join(IMAGE_SUFFIXES)}")
    params = [cv2.IMWRITE_JPEG_QUALITY, 92] if suffix != ".png" else []
    ok, buf = cv2.imencode(suffix, img, params)
    if not ok:
        raise ValueError(f"{out}: opencv could not encode a {suffix} image")
    return bytes(buf.tobytes())


def draw_rows(
    rows: list[dict[str, Any]],
    predictions: list[tuple[Array, Array]] | None = None,
    contexts: list[Any] | None = None,
    pixels_per_m: float = 6.0,
    margin_m: float = 15.0,
    max_side_px: int = 3000,
) -> NDArray[np.uint8]:
    """Draw rows of one sample into an opencv BGR image; see the module docstring.

    Args:
        rows: shard rows of one sample (dicts, as ``pyarrow.Table.to_pylist`` gives), one or more actors.
        predictions: per row, ``(trajectories (K, T, 2) in the actor frame, probabilities (K,))``.
        contexts: per row, its ``MapContext`` (actor frame) or None; None: no map.
        pixels_per_m: scale (reduced when the picture would exceed ``max_side_px``).
        margin_m: margin around the actors, goal paths and predictions.
        max_side_px: largest side of the drawing area.

    Returns:
        (H, W, 3) uint8 BGR image.
    """
    import cv2

    sc = _collect(rows, predictions, contexts)
    focus = [p for kind, p, _, _ in sc.lines if kind != "lane" and len(p)] + [b for b, _ in sc.boxes]
    allp = np.vstack(focus) if focus else np.zeros((1, 2))
    lo = allp.min(0) - margin_m
    hi = allp.max(0) + margin_m
    span = hi - lo
    ppm = min(pixels_per_m, max_side_px / max(float(span.max()), 1e-9))
    width_px, height_px = (np.ceil(span * ppm).astype(int) + 1).tolist()
    width_px, height_px = max(width_px, 320), max(height_px, 320)
    title = textwrap.wrap(_title(rows), width=max(40, (width_px + _PANEL_PX) // 9))
    top = 14 + 20 * len(title)
    img = np.full((top + height_px, width_px + _PANEL_PX, 3), 255, np.uint8)
    area = img[top:, :width_px]

    def px(p: Array) -> NDArray[np.int32]:
        q = (p - lo) * ppm
        return np.stack([q[:, 0], height_px - q[:, 1]], axis=-1).round().astype(np.int32)

    for poly, color in sorted(sc.polygons, key=lambda pc: pc[1] == CROSSWALK_COLOR):  # crosswalks over the area
        cv2.fillPoly(area, [px(poly)], _bgr(color), cv2.LINE_AA)
    for kind in ("lane", "control", "goal", "pred", "history", "future"):
        for k, p, color, w in sc.lines:
            if k == kind and len(p) >= 2:
                if kind == "control" and np.allclose(p[0], p[-1]):
                    x, y = px(p[:1])[0].tolist()
                    cv2.circle(area, (x, y), 4, _bgr(color), -1, cv2.LINE_AA)
                else:
                    cv2.polylines(area, [px(p)], False, _bgr(color), w, cv2.LINE_AA)
    for b, color in sc.boxes:  # the actors last, over the others
        cv2.fillPoly(area, [px(b)], _bgr(color), cv2.LINE_AA)
    placed: list[tuple[int, int, int, int]] = []
    for at, text, color in sc.labels:  # next to the end point, moved down until it overlaps no other label
        x, y = px(at[None])[0].tolist()
        (tw, th), _ = cv2.getTextSize(text, _FONT, 0.45, 1)
        x, y = x + 4, y - 4
        while any(x < bx + bw and bx < x + tw and y - th < by and by - bh < y for bx, by, bw, bh in placed):
            y += th + 4
        placed.append((x, y, tw, th))
        cv2.putText(area, text, (x, y), _FONT, 0.45, _bgr(color), 1, cv2.LINE_AA)

    # scale bar, lower left
    span_m = width_px / ppm
    bar_m = _scale_length_m(span_m)
    bar_px = round(bar_m * ppm)
    y0 = height_px - 16
    cv2.rectangle(area, (12, y0 - 4), (12 + bar_px, y0), (0, 0, 0), -1)
    label = f"{bar_m:g} m"
    cv2.putText(area, label, (12, y0 - 10), _FONT, 0.45, (0, 0, 0), 1, cv2.LINE_AA)

    for i, line in enumerate(title):
        cv2.putText(img, line, (10, 22 + 20 * i), _FONT, 0.5, (0, 0, 0), 1, cv2.LINE_AA)
    cv2.line(img, (width_px, top), (width_px, top + height_px), (0, 0, 0), 1)
    for i, (text, color) in enumerate(sc.legend.items()):
        y = top + 20 + 20 * i
        cv2.rectangle(img, (width_px + 10, y - 10), (width_px + 30, y + 2), _bgr(color), -1)
        cv2.rectangle(img, (width_px + 10, y - 10), (width_px + 30, y + 2), (0, 0, 0), 1)
        short = text if len(text) <= 34 else text[:33] + "."
        cv2.putText(img, short, (width_px + 36, y), _FONT, 0.38, (0, 0, 0), 1, cv2.LINE_AA)
    for j, note in enumerate(sc.notes):
        y = top + 20 + 20 * (len(sc.legend) + j) + 6
        cv2.putText(img, note, (width_px + 10, y), _FONT, 0.38, (0, 0, 0), 1, cv2.LINE_AA)
    return img


def render_rows(
    rows: list[dict[str, Any]],
    out: str | Path,
    predictions: list[tuple[Array, Array]] | None = None,
    pixels_per_m: float = 6.0,
    margin_m: float = 15.0,
    contexts: list[Any] | None = None,
) -> None:
    """Draw rows of one sample (see :func:`draw_rows`) into ``out``: PNG or JPEG by its extension, atomically.

    Raises:
        ValueError: an extension not in :data:`IMAGE_SUFFIXES`.
    """
    out = Path(out)
    if out.suffix.lower() not in IMAGE_SUFFIXES:
        encode_image(np.zeros((1, 1, 3), np.uint8), out)  # the one-line error, before any drawing
    data = encode_image(draw_rows(rows, predictions, contexts, pixels_per_m, margin_m), out)
    out.parent.mkdir(parents=True, exist_ok=True)
    tmp = out.with_name(f".{out.name}.tmp")
    try:
        tmp.write_bytes(data)
        tmp.replace(out)
    except BaseException:
        tmp.unlink(missing_ok=True)
        raise
