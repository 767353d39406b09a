"""The map BEV raster as main drew it before the vectorised rewrite (commit 51d5771), kept verbatim as the oracle.

``tests/model/test_bev_equivalence.py`` checks that :func:`goalnet_model.bev.map_bev_rasters` draws exactly what this
did (bit for bit) on hand-built, synthetic-pipeline and (when present) real nuScenes-mini rows. Not library code.
"""

from __future__ import annotations

import cv2
import numpy as np
import pyarrow as pa
from numpy.typing import NDArray

from goalnet_data.map.controls import LightState
from goalnet_data.map.lane_graph import LaneType
from goalnet_data.map_context import ControlKind, MapContextBatch, PolygonKind, clip_segments, map_context_batch
from goalnet_data.shards import schema as S
from goalnet_data.shards.tensors import to_numpy
from goalnet_model.bev import pixels_from_actor
from goalnet_model.config import BevChannel, BevConfig

# --- the map-context raster ------------------------------------------------------------------------------------

_LINE_STEP_PX = 1.0  # lines are sampled every pixel (consecutive samples are 8-connected after rounding)
_AREA_STEP_PX = 0.7  # boxes on a lattice this fine: every pixel a box covers holds a sample (0.7 < 1 / sqrt 2)
_HISTORY_FADE = np.linspace(0.2, 1.0, S.HISTORY_POINTS, dtype=np.float32)  # oldest .. current
_LIGHT_CHANNEL = {
    LightState.RED.value: BevChannel.RED_LIGHT,
    LightState.YELLOW.value: BevChannel.YELLOW_LIGHT,
    LightState.GREEN.value: BevChannel.GREEN_LIGHT,
}
_CONTROL_CHANNEL = {
    ControlKind.STOP_LINE.value: BevChannel.STOP_LINE,
    ControlKind.STOP_SIGN.value: BevChannel.STOP_SIGN,
    ControlKind.YIELD_SIGN.value: BevChannel.YIELD_SIGN,
    ControlKind.TRAFFIC_LIGHT.value: BevChannel.LIGHT,
}
_CROSS = ((0.0, 0.0), (1.0, 0.0), (-1.0, 0.0), (0.0, 1.0), (0.0, -1.0))
_POLYGON_CHANNEL = {
    PolygonKind.CROSSWALK.value: BevChannel.CROSSWALK,
    PolygonKind.DRIVABLE_AREA.value: BevChannel.DRIVABLE_AREA,
}


class _Canvas:
    """A (B, C, P, P) float32 image written through flat indices."""

    def __init__(self, cfg: BevConfig, rows: int) -> None:
        self.cfg = cfg
        self.p = cfg.size_px
        self.c = len(BevChannel)
        self.image = np.zeros((rows, self.c, self.p, self.p), dtype=np.float32)
        self.flat = self.image.reshape(-1)
        res = cfg.resolution_m
        # actor-frame extent of the image with a pixel of margin: lines are clipped to it before sampling
        self.box = (
            cfg.ahead_m - (self.p + 1) * res,
            cfg.ahead_m + res,
            -(self.p / 2 + 1) * res,
            (self.p / 2 + 1) * res,
        )

    def pixels(self, xy: NDArray[np.floating], b: NDArray[np.integer]) -> tuple[NDArray[np.int64], NDArray[np.int64]]:
        """(S, 2) points of rows (S,) -> flat channel-0 index of the points on the image, and which points they are."""
        return self.pixels_xy(xy[:, 0], xy[:, 1], b)

    def pixels_xy(
        self, x: NDArray[np.floating], y: NDArray[np.floating], b: NDArray[np.integer]
    ) -> tuple[NDArray[np.int64], NDArray[np.int64]]:
        """:meth:`pixels` with the coordinates as two (S,) arrays."""
        res, p = self.cfg.resolution_m, self.p
        # floor(v) = int(v + p) - p for v > -p; values further out land outside the image either way
        r = np.float32(self.cfg.ahead_m / res + 0.5 + p) - np.asarray(x, np.float32) * np.float32(1 / res)
        c = np.float32(p / 2 + 0.5 + p) - np.asarray(y, np.float32) * np.float32(1 / res)
        ri = np.clip(r, 0, 3 * p).astype(np.int64) - p
        ci = np.clip(c, 0, 3 * p).astype(np.int64) - p
        keep = np.flatnonzero((ri.view(np.uint64) < p) & (ci.view(np.uint64) < p))
        pix = (b[keep].astype(np.int64) * (self.c * p) + ri[keep]) * p + ci[keep]
        return pix, keep

    def put(self, pix: NDArray[np.int64], channel: int, value: float | NDArray[np.floating]) -> None:
        """Write ``value`` at flat channel-0 pixels of ``channel`` (later samples win where they repeat)."""
        self.flat[pix + channel * self.p * self.p] = value


def _sample_segments(
    canvas: _Canvas, a: NDArray[np.floating], b: NDArray[np.floating]
) -> tuple[NDArray[np.float32], NDArray[np.int64]]:
    """Segments a -> b (S, 2), clipped to the image, sampled every pixel: (points (Q, 2) float32, segment (Q,))."""
    a = np.asarray(a, dtype=np.float64)
    b = np.asarray(b, dtype=np.float64)
    t0, t1, hit = clip_segments(a.astype(np.float64), b.astype(np.float64), canvas.box)
    d = b - a
    a2 = (a + t0[:, None] * d).astype(np.float32)
    d2 = (t1 - t0)[:, None] * d
    length = np.hypot(d2[:, 0], d2[:, 1])
    n = np.where(hit, np.ceil(length / (_LINE_STEP_PX * canvas.cfg.resolution_m)).astype(np.int64) + 1, 0)
    step = (d2 / np.maximum(n - 1, 1)[:, None]).astype(np.float32)  # (S, 2) one sample step
    seg = np.repeat(np.arange(len(a)), n)
    k = (np.arange(len(seg)) - np.repeat(np.cumsum(n) - n, n)).astype(np.float32)
    out = np.empty((len(seg), 2), dtype=np.float32)
    out[:, 0] = np.repeat(a2[:, 0], n) + k * np.repeat(step[:, 0], n)
    out[:, 1] = np.repeat(a2[:, 1], n) + k * np.repeat(step[:, 1], n)
    return out, seg


def _polyline_segments(
    points: NDArray[np.floating], offsets: NDArray[np.int64]
) -> tuple[NDArray[np.int64], NDArray[np.int64]]:
    """Start-point index (S,) and polyline (S,) of every segment of flat polylines split by (L + 1,) offsets."""
    counts = np.diff(offsets)
    is_start = np.ones(len(points), dtype=bool)
    is_start[offsets[1:][counts > 0] - 1] = False
    start = np.flatnonzero(is_start)
    poly = np.repeat(np.arange(len(counts)), counts)[start]
    return start, poly


def _draw_boxes(
    canvas: _Canvas,
    xy: NDArray[np.floating],
    yaw: NDArray[np.floating],
    size: NDArray[np.floating],
    b: NDArray[np.int64],
) -> tuple[NDArray[np.int64], NDArray[np.int64]]:
    """Boxes (S,) sampled on a lattice over their area: (flat channel-0 pixel (Q,), box of each (Q,)).

    Boxes are drawn in a few groups by lattice size, each with one broadcast.
    """
    step = _AREA_STEP_PX * canvas.cfg.resolution_m
    size = np.maximum(np.asarray(size, dtype=np.float64), 1e-3)
    nx = np.ceil(size[:, 0] / step).astype(np.int64) + 1
    ny = np.ceil(size[:, 1] / step).astype(np.int64) + 1
    c, s = np.cos(yaw).astype(np.float32), np.sin(yaw).astype(np.float32)
    length, width = size[:, 0].astype(np.float32), size[:, 1].astype(np.float32)
    ax_x, ax_y = c * length, s * length  # the box's length axis, full length
    ay_x, ay_y = -s * width, c * width  # its width axis
    corner_x = np.asarray(xy[:, 0], np.float32) - 0.5 * ax_x - 0.5 * ay_x  # the rear-right corner
    corner_y = np.asarray(xy[:, 1], np.float32) - 0.5 * ax_y - 0.5 * ay_y
    pix_parts: list[NDArray[np.int64]] = []
    box_parts: list[NDArray[np.int64]] = []
    # lattices of boxes with up to kx samples along are padded to kx (repeating their last sample): few groups
    bucket = np.searchsorted(np.array([4, 8, 12, 20, 40]), nx)
    for g in np.unique(bucket).tolist():
        sel = np.flatnonzero(bucket == g)
        kx, ky = int(nx[sel].max()), int(ny[sel].max())
        fx = np.minimum(np.arange(kx)[None, :], nx[sel, None] - 1) / np.maximum(nx[sel, None] - 1, 1)  # (G, kx)
        fy = np.minimum(np.arange(ky)[None, :], ny[sel, None] - 1) / np.maximum(ny[sel, None] - 1, 1)  # (G, ky)
        fx, fy = fx.astype(np.float32)[:, :, None], fy.astype(np.float32)[:, None, :]
        px = corner_x[sel, None, None] + fx * ax_x[sel, None, None] + fy * ay_x[sel, None, None]  # (G, kx, ky)
        py = corner_y[sel, None, None] + fx * ax_y[sel, None, None] + fy * ay_y[sel, None, None]
        pix, keep = canvas.pixels_xy(px.reshape(-1), py.reshape(-1), np.repeat(b[sel], kx * ky))
        pix_parts.append(pix)
        box_parts.append(np.repeat(sel, kx * ky)[keep])
    if not pix_parts:
        return np.zeros(0, np.int64), np.zeros(0, np.int64)
    pix = np.concatenate(pix_parts)
    box = np.concatenate(box_parts)
    order = np.argsort(box, kind="stable")  # keep the callers' box order: later boxes win where they overlap
    return pix[order], box[order]


def _draw_histories(
    canvas: _Canvas, xy: NDArray[np.floating], valid: NDArray[np.bool_], b: NDArray[np.int64], channel: int
) -> None:
    """Polylines (S, H, 2) through their valid points, each segment at the fade of its later point."""
    h = xy.shape[1]
    # consecutive valid points: pair each valid point with the previous valid one of its track
    sv, tv = np.nonzero(valid)
    if len(sv) < 2:
        return
    same = sv[1:] == sv[:-1]
    a = xy[sv[:-1][same], tv[:-1][same]]
    e = xy[sv[1:][same], tv[1:][same]]
    fade = _HISTORY_FADE[np.minimum(tv[1:][same], h - 1) + (S.HISTORY_POINTS - h)]
    order = np.argsort(fade, kind="stable")  # brighter (more recent) segments last, so they win
    pts, seg = _sample_segments(canvas, a[order], e[order])
    pix, keep = canvas.pixels(pts, b[sv[1:][same]][order][seg])
    canvas.put(pix, channel, fade[order][seg[keep]])


def reference_map_bev_rasters(cfg: BevConfig, table: pa.Table | pa.RecordBatch) -> NDArray[np.float32]:
    """The (B, len(BevChannel), P, P) float32 BEV raster of every row of ``table`` (shard rows, schema >= 1.1).

    Raises:
        KeyError: the rows have no map context columns (shards built before schema 1.1: rebuild them, or use
            ``BevConfig(map_context=False)``).
    """
    missing = [c for c in ("map_lane_xy", "map_control_xy", "map_polygon_xy", "neighbors_past_xy")
               if c not in table.schema.names]  # fmt: skip
    if missing:
        raise KeyError(
            f"rows have no {', '.join(missing)} column(s): shards from before schema 1.1 carry no map context; "
            "rebuild them, or draw the goal-path-only raster with BevConfig(map_context=False)"
        )
    rows = table.num_rows
    canvas = _Canvas(cfg, rows)
    m: MapContextBatch = map_context_batch(table)
    _draw_lanes(canvas, m)
    _draw_controls(canvas, m)
    _draw_polygons(canvas, m)
    _draw_actors(canvas, table)
    return canvas.image


def _draw_lanes(canvas: _Canvas, m: MapContextBatch) -> None:
    start, lane = _polyline_segments(m.lane_points, m.lane_point_offsets)
    if not len(start):
        return
    pts, seg = _sample_segments(canvas, m.lane_points[start], m.lane_points[start + 1])
    row_of_lane = np.repeat(np.arange(len(m.lane_offsets) - 1), np.diff(m.lane_offsets))
    pix, keep = canvas.pixels(pts, row_of_lane[lane[seg]])
    seg = seg[keep]
    lane_of = lane[seg]
    d = (m.lane_points[start + 1] - m.lane_points[start]).astype(np.float64)
    norm = np.maximum(np.hypot(d[:, 0], d[:, 1]), 1e-9)
    canvas.put(pix, BevChannel.LANE_COS, (d[:, 0] / norm).astype(np.float32)[seg])
    canvas.put(pix, BevChannel.LANE_SIN, (d[:, 1] / norm).astype(np.float32)[seg])
    ltype = m.lane_type[lane_of]
    vehicle = (ltype == LaneType.VEHICLE.value) | (ltype == LaneType.BUS.value)
    canvas.put(pix[vehicle], BevChannel.VEHICLE_LANE, 1.0)
    canvas.put(pix[ltype == LaneType.BIKE.value], BevChannel.BIKE_LANE, 1.0)
    canvas.put(pix[m.lane_is_intersection[lane_of]], BevChannel.INTERSECTION_LANE, 1.0)
    lit = np.flatnonzero(m.lane_light[lane_of] != LightState.UNKNOWN.value)
    if len(lit):
        state = m.lane_light[lane_of[lit]]
        for value, channel in _LIGHT_CHANNEL.items():
            canvas.put(pix[lit[state == value]], channel, 1.0)


def _draw_controls(canvas: _Canvas, m: MapContextBatch) -> None:
    if not len(m.control_kind):
        return
    pts, seg = _sample_segments(canvas, m.control_xy[:, 0], m.control_xy[:, 1])
    row_of = np.repeat(np.arange(len(m.control_offsets) - 1), np.diff(m.control_offsets))[seg]
    kind = m.control_kind[seg]
    res = canvas.cfg.resolution_m
    for value, channel in _CONTROL_CHANNEL.items():
        sel = kind == value
        offsets = ((0.0, 0.0),) if value != ControlKind.TRAFFIC_LIGHT.value else _CROSS
        for dx, dy in offsets:  # a light is drawn as a small cross, lines plain
            pix, _ = canvas.pixels(pts[sel] + [dx * res, dy * res], row_of[sel])
            canvas.put(pix, channel, 1.0)


def _draw_polygons(canvas: _Canvas, m: MapContextBatch) -> None:
    if not len(m.polygon_kind):
        return
    cfg = canvas.cfg
    shift = 2
    for r in np.flatnonzero(np.diff(m.polygon_offsets)):
        for g in range(int(m.polygon_offsets[r]), int(m.polygon_offsets[r + 1])):
            poly = m.polygon_points[m.polygon_point_offsets[g] : m.polygon_point_offsets[g + 1]]
            channel = _POLYGON_CHANNEL.get(int(m.polygon_kind[g]))
            if channel is None:
                continue
            px = pixels_from_actor(cfg, poly)
            cv2.fillPoly(canvas.image[r, channel], [px], 1.0, cv2.LINE_8, shift)


def _draw_actors(canvas: _Canvas, table: pa.Table | pa.RecordBatch) -> None:
    rows, k, h = table.num_rows, S.NEIGHBORS, S.HISTORY_POINTS

    def col(name: str, shape: tuple[int, ...]) -> NDArray[np.float64]:
        return np.asarray(to_numpy(table.column(name), shape), dtype=np.float64)

    nb_xy = col("neighbors_xy", (k, 2))
    nb_ok = col("neighbors_valid", (k,)).astype(bool)
    nb_yaw = col("neighbors_yaw", (k,))
    nb_size = col("neighbors_size", (k, 2))
    nb_speed = col("neighbors_speed", (k,))
    rr, kk = np.nonzero(nb_ok)
    if len(rr):
        # farthest first, so the nearest actor's speed wins where boxes overlap
        order = np.lexsort((-kk, rr))
        rr, kk = rr[order], kk[order]
        pix, box = _draw_boxes(canvas, nb_xy[rr, kk], nb_yaw[rr, kk], nb_size[rr, kk], rr)
        canvas.put(pix, BevChannel.NEIGHBOR_BOX, 1.0)
        canvas.put(pix, BevChannel.NEIGHBOR_SPEED, (nb_speed[rr, kk] / 10.0).astype(np.float32)[box])
        past = col("neighbors_past_xy", (k, h - 1, 2)) + nb_xy[:, :, None]
        past_ok = col("neighbors_past_valid", (k, h - 1)).astype(bool)
        track = np.concatenate([past, nb_xy[:, :, None]], axis=2).reshape(rows * k, h, 2)
        track_ok = np.concatenate([past_ok, nb_ok[:, :, None]], axis=2).reshape(rows * k, h)
        _draw_histories(canvas, track, track_ok, np.repeat(np.arange(rows), k), BevChannel.NEIGHBOR_HISTORY)
    hist = col("history_xy", (h, 2))
    hist_ok = col("history_valid", (h,)).astype(bool)
    _draw_histories(canvas, hist, hist_ok, np.arange(rows), BevChannel.ACTOR_HISTORY)
    length = np.asarray(table.column("length_m").to_numpy(zero_copy_only=False), dtype=np.float64)
    width = np.asarray(table.column("width_m").to_numpy(zero_copy_only=False), dtype=np.float64)
    size = np.stack([length, width], axis=-1)
    size = np.nan_to_num(size, nan=0.0, posinf=0.0, neginf=0.0)
    pix, _ = _draw_boxes(canvas, np.zeros((rows, 2)), np.zeros(rows), size, np.arange(rows))
    canvas.put(pix, BevChannel.ACTOR_BOX, 1.0)
