"""Actor-centric bird's-eye-view rasters for the baselines (App. B.2), from shard rows.

:func:`map_bev_rasters` draws each row's stored map context (``goalnet_data.map_context``: every lane inside
the window with its direction, intersection flag and light state, stop lines and signs, lights, crosswalks and
drivable area), the 20 closest actors' boxes, speeds and 2 s histories, and the target's history and box;
channels in :class:`goalnet_model.config.BevChannel`. It is vectorized over the whole batch: every line and box
is sampled at half a pixel (lines clipped to the image first) and the samples are written with one numpy
assignment per channel group, no Python loop over rows; only polygons (crosswalks, drivable area) are filled
per row with opencv, for the rows that have any. :func:`bev_rasters` is the older goal-path-only raster
(``BevConfig.map_context = False``).

Image layout: heading up. Pixel ``(row, col) = round(ahead / res - x / res), round(size / 2 - y / res)`` for an
actor-frame point ``(x, y)`` (so +y, the actor's left, is to the image's left); pixel centres sit on integer
coordinates, as opencv draws them.
"""

from __future__ import annotations

import cv2
import numpy as np
import pyarrow as pa
from numpy.typing import NDArray

from goalnet_data.map.controls import LightState
from goalnet_data.map.lane_graph import LaneType
from goalnet_data.map_context import ControlKind, MapContextBatch, PolygonKind, map_context_batch
from goalnet_data.shards import schema as S
from goalnet_data.shards.tensors import to_numpy
from goalnet_model.config import LEGACY_BEV_CHANNELS, BevChannel, BevConfig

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
    """Rasterize B actors with the goal-path-only raster (``BevConfig.map_context = False``).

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
    out = np.zeros((b_count, LEGACY_BEV_CHANNELS, p, p), dtype=np.float32)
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


# --- the map-context raster ------------------------------------------------------------------------------------

_LINE_STEP_PX = 1.0  # lines are sampled every pixel (consecutive samples are 8-connected after rounding)
_AREA_STEP_PX = 0.7  # boxes on a lattice this fine: every pixel a box covers holds a sample (0.7 < 1 / sqrt 2)
_MAX_BOX_M = 100.0  # boxes longer or wider than this are not drawn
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
    """A (B, C, P, P) float32 image written through flat indices, with one spare image after it.

    Samples that fall off the image get the index of the spare image's first pixel (:attr:`trash`), so every
    sample array keeps its length and order (no filtering pass), and channel ``c`` is written through the view
    ``flat[c * P * P:]``, so a channel costs no index arithmetic either.
    """

    def __init__(self, cfg: BevConfig, rows: int) -> None:
        self.cfg = cfg
        self.p = p = cfg.size_px
        self.c = len(BevChannel)
        self.plane = p * p
        self.buffer = np.zeros((rows + 1, self.c, p, p), dtype=np.float32)
        self.image = self.buffer[:rows]
        self.flat = self.buffer.reshape(-1)
        self.trash = rows * self.c * self.plane
        res = cfg.resolution_m
        # actor-frame extent of the image with a pixel of margin: lines are clipped to it before sampling
        self.box = (
            cfg.ahead_m - (p + 1) * res,
            cfg.ahead_m + res,
            -(p / 2 + 1) * res,
            (p / 2 + 1) * res,
        )
        # floor(v) = int(v + p) - p for v > -p; values further out land outside the image either way
        self.r0 = np.float32(cfg.ahead_m / res + 0.5 + p)
        self.c0 = np.float32(p / 2 + 0.5 + p)
        self.inv = np.float32(1 / res)

    def row_base(self, rows: NDArray[np.integer]) -> NDArray[np.int64]:
        """Flat index of each row's channel-0 pixel (0, 0)."""
        out: NDArray[np.int64] = np.asarray(rows, dtype=np.int64) * (self.c * self.plane)
        return out

    def index(self, x: NDArray[np.float32], y: NDArray[np.float32], base: NDArray[np.int64]) -> NDArray[np.int64]:
        """(S,) float32 actor-frame points of rows with flat bases (S,) -> flat channel-0 index, or :attr:`trash`."""
        p = self.p
        r = self.r0 - x * self.inv
        c = self.c0 - y * self.inv
        np.clip(r, 0, 3 * p, out=r)
        np.clip(c, 0, 3 * p, out=c)
        ri = r.astype(np.int64)
        ci = c.astype(np.int64)
        ri -= p
        ci -= p
        inside = ri.view(np.uint64) < p
        inside &= ci.view(np.uint64) < p
        ri *= p
        ri += ci
        ri += base
        out: NDArray[np.int64] = np.where(inside, ri, self.trash)
        return out

    def put(self, index: NDArray[np.int64], channel: int, value: float | NDArray[np.floating]) -> None:
        """Write ``value`` at flat channel-0 indices of ``channel`` (later samples win where they repeat)."""
        self.flat[channel * self.plane :][index] = value


def _clip_segments(
    a: NDArray[np.float64], b: NDArray[np.float64], box: tuple[float, float, float, float]
) -> tuple[NDArray[np.float64], NDArray[np.float64], NDArray[np.bool_]]:
    """:func:`goalnet_data.map_context.clip_segments` (Liang-Barsky) with (S,) columns instead of (S, 4) stacks.

    The same quotients and the same max / min (exact operations), so the same ``t0, t1`` for finite input, at a
    fraction of the cost (short-axis reductions are slow in numpy).
    """
    x0, x1, y0, y1 = box
    t0 = np.zeros(len(a))
    t1 = np.ones(len(a))
    outside = np.zeros(len(a), dtype=bool)
    with np.errstate(divide="ignore", invalid="ignore"):
        for axis, lo, hi in ((0, x0, x1), (1, y0, y1)):
            d = b[:, axis] - a[:, axis]
            q_lo = a[:, axis] - lo  # p = -d
            q_hi = hi - a[:, axis]  # p = d
            r_lo = q_lo / -d
            r_hi = q_hi / d
            pos, neg = d > 0, d < 0
            np.maximum(t0, np.where(pos, r_lo, np.where(neg, r_hi, 0.0)), out=t0)
            np.minimum(t1, np.where(pos, r_hi, np.where(neg, r_lo, 1.0)), out=t1)
            outside |= (d == 0) & ((q_lo < 0) | (q_hi < 0))
    return t0, t1, (t0 <= t1) & ~outside


def _sample_segments(
    canvas: _Canvas, a: NDArray[np.floating], b: NDArray[np.floating]
) -> tuple[NDArray[np.float32], NDArray[np.float32], NDArray[np.int64]]:
    """Segments a -> b (S, 2), clipped to the image, sampled every pixel.

    Returns:
        (x (Q,), y (Q,), n (S,)): float32 samples, segment by segment, and each segment's sample count (0 for a
        segment off the image or with a non-finite end).
    """
    a64: NDArray[np.float64] = np.asarray(a, dtype=np.float64)
    b64: NDArray[np.float64] = np.asarray(b, dtype=np.float64)
    with np.errstate(invalid="ignore", over="ignore"):
        t0, t1, hit = _clip_segments(a64, b64, canvas.box)
        d = b64 - a64
        a2 = (a64 + t0[:, None] * d).astype(np.float32)
        d2 = (t1 - t0)[:, None] * d
        length = np.hypot(d2[:, 0], d2[:, 1])
        hit &= np.isfinite(length) & np.isfinite(a2[:, 0]) & np.isfinite(a2[:, 1])  # no short-axis reductions
        length = np.where(hit, length, 0.0)
        n = np.where(hit, np.ceil(length / (_LINE_STEP_PX * canvas.cfg.resolution_m)).astype(np.int64) + 1, 0)
        step = (d2 / np.maximum(n - 1, 1)[:, None]).astype(np.float32)  # (S, 2) one sample step
    total = int(n.sum())
    k = np.arange(total, dtype=np.int64)
    k -= np.repeat(np.cumsum(n) - n, n)
    kf = k.astype(np.float32)
    x = np.repeat(step[:, 0], n)
    x *= kf
    x += np.repeat(a2[:, 0], n)
    y = np.repeat(step[:, 1], n)
    y *= kf
    y += np.repeat(a2[:, 1], n)
    return x, y, n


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


def _box_samples(
    canvas: _Canvas,
    xy: NDArray[np.floating],
    yaw: NDArray[np.floating],
    size: NDArray[np.floating],
    base: NDArray[np.int64],
) -> tuple[NDArray[np.int64], NDArray[np.int64]]:
    """Boxes (S,) of rows with flat bases (S,), sampled on a lattice over their area.

    Returns:
        (flat channel-0 index (Q,), samples of each box (S,)): box by box, in the callers' order (so later boxes
        win where they overlap). Boxes that cannot reach the image, with a non-finite centre, heading or size, or
        larger than ``_MAX_BOX_M`` get no samples; a box larger than the image is cut to what can reach it.
    """
    res = canvas.cfg.resolution_m
    step = _AREA_STEP_PX * res
    xy = np.asarray(xy, dtype=np.float64)
    yaw64 = np.asarray(yaw, dtype=np.float64)
    size = np.maximum(np.asarray(size, dtype=np.float64), 1e-3)
    x0, x1, y0, y1 = canvas.box
    with np.errstate(invalid="ignore", over="ignore"):
        reach = 0.5 * np.hypot(size[:, 0], size[:, 1]) + res  # every sample lies within this of the centre
        near = (xy[:, 0] >= x0 - reach) & (xy[:, 0] <= x1 + reach) & (xy[:, 1] >= y0 - reach)
        near &= (xy[:, 1] <= y1 + reach) & np.isfinite(yaw64)
        near &= (size[:, 0] <= _MAX_BOX_M) & (size[:, 1] <= _MAX_BOX_M)  # no road user is this large: bad data
        # a box larger than the image only needs to reach past the far side of the image from its centre
        centre_gap = np.hypot(xy[:, 0] - 0.5 * (x0 + x1), xy[:, 1] - 0.5 * (y0 + y1))
        limit = 2.0 * (centre_gap + 0.5 * np.hypot(x1 - x0, y1 - y0) + res)
        size = np.minimum(size, np.where(near, limit, 0.0)[:, None])
        nx = np.where(near, np.ceil(size[:, 0] / step), 0).astype(np.int64) + 1
        ny = np.where(near, np.ceil(size[:, 1] / step), 0).astype(np.int64) + 1
    nx[~near], ny[~near] = 0, 0
    sel = np.flatnonzero(near)
    counts = nx * ny
    if not len(sel):
        return np.zeros(0, np.int64), counts
    yaw_s = yaw64[sel]
    c, s = np.cos(yaw_s).astype(np.float32), np.sin(yaw_s).astype(np.float32)
    length, width = size[sel, 0].astype(np.float32), size[sel, 1].astype(np.float32)
    ax_x, ax_y = c * length, s * length  # the box's length axis, full length
    ay_x, ay_y = -s * width, c * width  # its width axis
    corner_x = xy[sel, 0].astype(np.float32) - 0.5 * ax_x - 0.5 * ay_x  # the rear-right corner
    corner_y = xy[sel, 1].astype(np.float32) - 0.5 * ax_y - 0.5 * ay_y
    bx, by = nx[sel], ny[sel]
    # one lattice column (a position along the length) per entry, then its samples across the width
    col_ix = np.arange(int(bx.sum()), dtype=np.int64) - np.repeat(np.cumsum(bx) - bx, bx)
    fx = (col_ix / np.repeat(np.maximum(bx - 1, 1), bx)).astype(np.float32)
    col_x = np.repeat(corner_x, bx) + fx * np.repeat(ax_x, bx)
    col_y = np.repeat(corner_y, bx) + fx * np.repeat(ax_y, bx)
    col_ny = np.repeat(by, bx)
    iy = np.arange(int(col_ny.sum()), dtype=np.int64) - np.repeat(np.cumsum(col_ny) - col_ny, col_ny)
    fy = (iy / np.repeat(np.maximum(col_ny - 1, 1), col_ny)).astype(np.float32)
    x = np.repeat(np.repeat(ay_x, bx), col_ny)
    x *= fy
    x += np.repeat(col_x, col_ny)
    y = np.repeat(np.repeat(ay_y, bx), col_ny)
    y *= fy
    y += np.repeat(col_y, col_ny)
    return canvas.index(x, y, np.repeat(base[sel], counts[sel])), counts


def _draw_histories(
    canvas: _Canvas, xy: NDArray[np.floating], valid: NDArray[np.bool_], base: NDArray[np.int64]
) -> None:
    """Polylines (S, H, 2) through their valid points, each segment at the fade of its later point.

    ``base`` (S,) is each polyline's flat row base plus its channel offset (so several channels draw at once).
    """
    h = xy.shape[1]
    # consecutive valid points: pair each valid point with the previous valid one of its track
    sv, tv = np.nonzero(valid)
    if len(sv) < 2:
        return
    same = np.flatnonzero(sv[1:] == sv[:-1])
    s0, t0, t1 = sv[same], tv[same], tv[same + 1]
    level = np.minimum(t1, h - 1) + (S.HISTORY_POINTS - h)
    # brighter (more recent) segments last, so they win; the fade rises with the level, and a stable sort of
    # small integers is a radix sort
    order = np.argsort(level.astype(np.int16), kind="stable")
    s0, t0, t1, fade = s0[order], t0[order], t1[order], _HISTORY_FADE[level[order]]
    x, y, n = _sample_segments(canvas, xy[s0, t0], xy[s0, t1])
    index = canvas.index(x, y, np.repeat(base[s0], n))
    canvas.put(index, 0, np.repeat(fade, n))


MAP_BEV_COLUMNS: tuple[str, ...] = (
    "map_lane_xy",
    "map_lane_type",
    "map_lane_is_intersection",
    "map_lane_light",
    "map_control_xy",
    "map_control_kind",
    "map_polygon_xy",
    "map_polygon_kind",
    "neighbors_xy",
    "neighbors_valid",
    "neighbors_yaw",
    "neighbors_size",
    "neighbors_speed",
    "neighbors_past_xy",
    "neighbors_past_valid",
    "history_xy",
    "history_valid",
    "length_m",
    "width_m",
)
"""Every column :func:`map_bev_rasters` reads (a loader reads only these and the batch's own)."""


def map_bev_rasters(cfg: BevConfig, table: pa.Table | pa.RecordBatch) -> NDArray[np.float32]:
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
    a, b = m.lane_points[start], m.lane_points[start + 1]
    x, y, n = _sample_segments(canvas, a, b)
    row_of_lane = np.repeat(np.arange(len(m.lane_offsets) - 1), np.diff(m.lane_offsets))
    index = canvas.index(x, y, np.repeat(canvas.row_base(row_of_lane[lane]), n))
    d = (b - a).astype(np.float64)
    norm = np.maximum(np.hypot(d[:, 0], d[:, 1]), 1e-9)
    canvas.put(index, BevChannel.LANE_COS, np.repeat((d[:, 0] / norm).astype(np.float32), n))
    canvas.put(index, BevChannel.LANE_SIN, np.repeat((d[:, 1] / norm).astype(np.float32), n))
    ltype = m.lane_type[lane]
    light = m.lane_light[lane]
    for channel, flag in (
        (BevChannel.VEHICLE_LANE, (ltype == LaneType.VEHICLE.value) | (ltype == LaneType.BUS.value)),
        (BevChannel.BIKE_LANE, ltype == LaneType.BIKE.value),
        (BevChannel.INTERSECTION_LANE, m.lane_is_intersection[lane]),
        *((ch, light == value) for value, ch in _LIGHT_CHANNEL.items()),
    ):
        if flag.all():
            canvas.put(index, channel, 1.0)
        elif flag.any():
            canvas.put(index[np.repeat(flag, n)], channel, 1.0)


def _draw_controls(canvas: _Canvas, m: MapContextBatch) -> None:
    if not len(m.control_kind):
        return
    x, y, n = _sample_segments(canvas, m.control_xy[:, 0], m.control_xy[:, 1])
    row_of = np.repeat(np.arange(len(m.control_offsets) - 1), np.diff(m.control_offsets))
    base = np.repeat(canvas.row_base(row_of), n)
    kind = np.repeat(m.control_kind, n)
    res = canvas.cfg.resolution_m
    parts: list[NDArray[np.int64]] = [np.zeros(0, np.int64)]
    for value, channel in _CONTROL_CHANNEL.items():
        sel = np.flatnonzero(kind == value)
        if not len(sel):
            continue
        offsets = ((0.0, 0.0),) if value != ControlKind.TRAFFIC_LIGHT.value else _CROSS
        for dx, dy in offsets:  # a light is drawn as a small cross, lines plain
            xs, ys = x[sel], y[sel]
            if dx or dy:  # the offset added in float64, then rounded once (as the first implementation did)
                xs = (xs.astype(np.float64) + dx * res).astype(np.float32)
                ys = (ys.astype(np.float64) + dy * res).astype(np.float32)
            parts.append(canvas.index(xs, ys, base[sel]) + channel * canvas.plane)
    canvas.put(np.concatenate(parts), 0, 1.0)  # every control channel is binary: one write for all of them


def _draw_polygons(canvas: _Canvas, m: MapContextBatch) -> None:
    """Fill every crosswalk and drivable-area polygon with opencv, one call per polygon (as the oracle does).

    The fixed-point vertices of the whole batch are computed in one pass; polygons whose vertices all lie beyond
    one side of the image (their fill cannot reach it) are not handed to opencv.
    """
    kind = m.polygon_kind
    if not len(kind):
        return
    cfg, p = canvas.cfg, canvas.p
    channel = np.full(len(kind), -1, dtype=np.int64)
    for value, ch in _POLYGON_CHANNEL.items():
        channel[kind == value] = ch
    offsets = m.polygon_point_offsets
    counts = np.diff(offsets)
    todo = np.flatnonzero(channel >= 0)
    px = pixels_from_actor(cfg, m.polygon_points)  # (V, 2) [col, row] * 2**shift, elementwise: as per polygon
    nonempty = np.flatnonzero(counts > 0)
    if len(nonempty):
        # per-polygon vertex bounds; the spans between non-empty polygons' starts are exactly their own points
        margin = 4 << _SHIFT  # a fill stays within a pixel of its vertices' hull; 4 pixels to spare
        hi = ((p - 1) << _SHIFT) + margin
        lo = np.minimum.reduceat(px, offsets[nonempty], axis=0)
        up = np.maximum.reduceat(px, offsets[nonempty], axis=0)
        reach = np.ones(len(kind), dtype=bool)  # empty polygons go to opencv as before
        reach[nonempty] = ~((up < -margin).any(axis=1) | (lo > hi).any(axis=1))
        todo = todo[reach[todo]]
    row_of = np.repeat(np.arange(len(m.polygon_offsets) - 1), np.diff(m.polygon_offsets))
    image = canvas.image
    rows, channels = row_of[todo].tolist(), channel[todo].tolist()
    spans = zip(rows, channels, offsets[todo].tolist(), offsets[todo + 1].tolist(), strict=True)
    for r, ch, a, b in spans:
        cv2.fillPoly(image[r, ch], [px[a:b]], 1.0, cv2.LINE_8, _SHIFT)


def _draw_actors(canvas: _Canvas, table: pa.Table | pa.RecordBatch) -> None:
    rows, k, h = table.num_rows, S.NEIGHBORS, S.HISTORY_POINTS

    def col(name: str, shape: tuple[int, ...]) -> NDArray[np.float64]:
        return np.asarray(to_numpy(table.column(name), shape), dtype=np.float64)

    def flags(name: str, shape: tuple[int, ...]) -> NDArray[np.bool_]:
        return np.asarray(to_numpy(table.column(name), shape), dtype=bool)

    nb_xy = col("neighbors_xy", (k, 2))
    nb_ok = flags("neighbors_valid", (k,))
    rr, kk = np.nonzero(nb_ok)
    # farthest first, so the nearest actor's speed wins where boxes overlap; then every row's own box
    order = np.lexsort((-kk, rr))
    rr, kk = rr[order], kk[order]
    length = np.asarray(table.column("length_m").to_numpy(zero_copy_only=False), dtype=np.float64)
    width = np.asarray(table.column("width_m").to_numpy(zero_copy_only=False), dtype=np.float64)
    own = np.nan_to_num(np.stack([length, width], axis=-1), nan=0.0, posinf=0.0, neginf=0.0)
    index, counts = _box_samples(
        canvas,
        np.concatenate([nb_xy[rr, kk], np.zeros((rows, 2))]),
        np.concatenate([col("neighbors_yaw", (k,))[rr, kk], np.zeros(rows)]),
        np.concatenate([col("neighbors_size", (k, 2))[rr, kk], own]),
        canvas.row_base(np.concatenate([rr, np.arange(rows)])),
    )
    split = int(counts[: len(rr)].sum())
    canvas.put(index[:split], BevChannel.NEIGHBOR_BOX, 1.0)
    speed = (col("neighbors_speed", (k,))[rr, kk] / 10.0).astype(np.float32)
    canvas.put(index[:split], BevChannel.NEIGHBOR_SPEED, np.repeat(speed, counts[: len(rr)]))
    canvas.put(index[split:], BevChannel.ACTOR_BOX, 1.0)
    # neighbour and actor histories in one pass, each into its channel
    past = col("neighbors_past_xy", (k, h - 1, 2)) + nb_xy[:, :, None]
    past_ok = flags("neighbors_past_valid", (k, h - 1)) & nb_ok[:, :, None]  # an unfilled slot draws nothing
    track = np.concatenate([past, nb_xy[:, :, None]], axis=2).reshape(rows * k, h, 2)
    track_ok = np.concatenate([past_ok, nb_ok[:, :, None]], axis=2).reshape(rows * k, h)
    bases = canvas.row_base(np.arange(rows))
    _draw_histories(
        canvas,
        np.concatenate([track, col("history_xy", (h, 2))]),
        np.concatenate([track_ok, flags("history_valid", (h,))]),
        np.concatenate(
            [
                np.repeat(bases, k) + BevChannel.NEIGHBOR_HISTORY * canvas.plane,
                bases + BevChannel.ACTOR_HISTORY * canvas.plane,
            ]
        ),
    )
