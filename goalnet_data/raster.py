"""Path-relative rasters (Sec. 3.3, App. A.2): (8, 80, 4) = channels x along-path x cross-path cells.

Cell ``[ch, j, k]`` covers along-track ``[j, j + 1) * cell`` and cross-track ``[k - K/2, k - K/2 + 1) * cell``:
with 4 cells of 1 m, k = 0 is [-2, -1) m (rightmost), k = 3 is [1, 2) m (leftmost), and the path runs on the
central line between k = 1 and k = 2. Channels (:class:`RasterChannel`), float32:

====  ================  ====================================================================================
ch    name              encoding
====  ================  ====================================================================================
0     CURVATURE         signed path curvature at the cell's first sample, 1/m, positive = left turn, clipped
                        to [-1, 1]; same value across the row; 0 past the path's end
1     ACTOR_OCCUPANCY   1 where one of the ``num_neighbors`` (20) actors closest to the target actor covers
                        the cell, else 0. An actor covers the path-frame box centred on its projection with
                        half-extents ``|l/2 cos d| + |w/2 sin d|`` along and ``|l/2 sin d| + |w/2 cos d|``
                        across, d = its heading relative to the path there
2     ACTOR_SPEED       speed of the covering actor, m/s (max over actors), 0 elsewhere
3     STOP_SIGN         1 on cells overlapped by a STOP_SIGN stop line (its vertices' path-frame bounding box)
4     YIELD_SIGN        1 on cells overlapped by a YIELD stop line, likewise
5     GREEN_LIGHT       1 on the row where the path enters a lane controlled by a GREEN light
6     RED_LIGHT         same for RED
7     OTHER_LIGHT       same for YELLOW and UNKNOWN (nuScenes has no light states: all its lights land here)
====  ================  ====================================================================================

A light is drawn where the path enters a lane it controls (the lane's first point on the path, for every
lane but the path's first: the actor has already passed the stop point of the lane it is in). A light that
names no lane is drawn on the row where its position projects onto the path, if it lies within
``RasterConfig.light_lateral_range_m`` of it. Stop lines of type TRAFFIC_LIGHT, PED_CROSSING and TURN_STOP are
not drawn (the paper's channels have no place for them).
"""

from __future__ import annotations

import dataclasses
import enum
import mmap
from collections.abc import Sequence

import numpy as np
from numpy.typing import NDArray

from goalnet_data.config import RasterConfig
from goalnet_data.geometry.frenet import _Prepared, path_from_world, path_from_world_masked, path_from_world_rows
from goalnet_data.geometry.polyline import polyline_curvature
from goalnet_data.goals import GoalPaths
from goalnet_data.map.controls import LightState, StopLine, StopLineType, TrafficLight
from goalnet_data.map.lane_graph import LaneGraph

Array = NDArray[np.float64]
IntArray = NDArray[np.int64]


class RasterChannel(enum.IntEnum):
    """Raster channels, in storage order."""

    CURVATURE = 0
    ACTOR_OCCUPANCY = 1
    ACTOR_SPEED = 2
    STOP_SIGN = 3
    YIELD_SIGN = 4
    GREEN_LIGHT = 5
    RED_LIGHT = 6
    OTHER_LIGHT = 7


_LIGHT_CHANNEL = {
    LightState.GREEN: RasterChannel.GREEN_LIGHT,
    LightState.RED: RasterChannel.RED_LIGHT,
    LightState.YELLOW: RasterChannel.OTHER_LIGHT,
    LightState.UNKNOWN: RasterChannel.OTHER_LIGHT,
}
_SIGN_CHANNEL = {StopLineType.STOP_SIGN: RasterChannel.STOP_SIGN, StopLineType.YIELD: RasterChannel.YIELD_SIGN}


@dataclasses.dataclass(frozen=True)
class SceneControls:
    """A scene's traffic controls as arrays, prepared once per scene with :meth:`build`.

    Attributes:
        sign_polygons: (S, V, 2) vertices of STOP_SIGN / YIELD stop lines, padded with the first vertex.
        sign_channel: (S,) int64 raster channel of each.
        sign_bbox: (S, 4) [xmin, ymin, xmax, ymax].
        lights: the traffic lights.
        lane_light_offsets: (N + 1,) CSR over lanes of the lane graph into ``lane_light_index``.
        lane_light_index: lights controlling each lane.
        free_lights: (G',) indices of lights that name no lane.
    """

    sign_polygons: Array
    sign_channel: IntArray
    sign_bbox: Array
    lights: tuple[TrafficLight, ...]
    lane_light_offsets: IntArray
    lane_light_index: IntArray
    free_lights: IntArray

    @classmethod
    def build(cls, lanes: LaneGraph, stop_lines: Sequence[StopLine], lights: Sequence[TrafficLight]) -> SceneControls:
        """Prepare the controls of a scene whose lanes are ``lanes``."""
        signs = [s for s in stop_lines if s.type in _SIGN_CHANNEL]
        v_max = max((len(s.polygon) for s in signs), default=1)
        polys = np.zeros((len(signs), v_max, 2))
        for i, s in enumerate(signs):
            polys[i] = s.polygon[0]
            polys[i, : len(s.polygon)] = s.polygon
        bbox = np.concatenate([polys.min(axis=1), polys.max(axis=1)], axis=1) if signs else np.zeros((0, 4))
        per_lane: list[list[int]] = [[] for _ in range(len(lanes))]
        free: list[int] = []
        for g, light in enumerate(lights):
            idx = [lanes.index_of[lid] for lid in light.lane_ids if lid in lanes.index_of]
            if not idx:
                free.append(g)
            for i in idx:
                per_lane[i].append(g)
        counts = np.array([len(x) for x in per_lane], dtype=np.int64)
        return cls(
            sign_polygons=polys,
            sign_channel=np.array([_SIGN_CHANNEL[s.type] for s in signs], dtype=np.int64),
            sign_bbox=bbox,
            lights=tuple(lights),
            lane_light_offsets=np.concatenate([[0], np.cumsum(counts)]).astype(np.int64),
            lane_light_index=np.array([g for x in per_lane for g in x], dtype=np.int64),
            free_lights=np.array(free, dtype=np.int64),
        )


@dataclasses.dataclass(frozen=True)
class Neighbors:
    """The closest other actors of each of A target actors, K slots each.

    Attributes:
        xy: (A, K, 2) positions.
        yaw: (A, K) headings.
        speed: (A, K) speeds, m/s.
        length: (A, K) box lengths.
        width: (A, K) box widths.
        valid: (A, K) bool, slot filled.
    """

    xy: Array
    yaw: Array
    speed: Array
    length: Array
    width: Array
    valid: NDArray[np.bool_]


_MMAP_BYTES = 1 << 22
"""Rasters of this size or more are allocated by :func:`_zeros_f32` from an anonymous mmap."""


def _zeros_f32(shape: tuple[int, ...]) -> NDArray[np.float32]:
    """``np.zeros(shape, np.float32)``, on small pages for large arrays.

    numpy advises the kernel to back every allocation of 4 MiB or more with transparent huge pages
    (``MADV_HUGEPAGE``). Under the kernel's default THP defrag policy (``madvise``) the first touch of each
    2 MiB page may then compact memory synchronously, and a build that keeps its rasters until the shard is
    written pays that on every raster: on the ladder map (6,000 paths, 60 MB, per call) storing the curvature
    channel took 1.5-2.5 s of CPU per build against 0.12 s on plain 4 KiB pages (same machine, alternating runs),
    the whole ladder build 6.5-7.1 s against 3.4-3.9 s. An anonymous mmap reads as zeros and is touched page by
    page; the array keeps it alive (its ``base``). The values are the same zeros.
    """
    n_bytes = int(np.prod(shape, dtype=np.int64)) * 4
    if n_bytes < _MMAP_BYTES:
        return np.zeros(shape, dtype=np.float32)
    return np.frombuffer(mmap.mmap(-1, n_bytes), dtype=np.float32).reshape(shape)


def _box_cells(
    shape: tuple[int, ...], cfg: RasterConfig, channel: IntArray, path: IntArray, a0: Array, a1: Array, c0: Array,
    c1: Array,
) -> tuple[IntArray, IntArray]:
    """Cells of path-frame boxes [a0, a1] x [c0, c1] (metres) on a raster of ``shape`` (P, C, nA, nC).

    Returns ``(flat, box)``: the flat raster index of every covered cell and the box covering it, boxes in
    order and each box's cells in (along, cross) order (those that miss the raster have none).
    """
    cs = cfg.cell_size_m
    n_a, n_c = cfg.along_cells, cfg.cross_cells
    u0 = c0 / cs + n_c / 2.0
    u1 = c1 / cs + n_c / 2.0
    hit = np.flatnonzero((a1 >= 0) & (a0 < n_a * cs) & (u1 >= 0) & (u0 < n_c))
    if len(hit) == 0:
        return np.zeros(0, np.int64), np.zeros(0, np.int64)
    j0 = np.clip(np.floor(a0[hit] / cs), 0, n_a - 1).astype(np.int64)
    j1 = np.clip(np.floor(a1[hit] / cs), 0, n_a - 1).astype(np.int64)
    k0 = np.clip(np.floor(u0[hit]), 0, n_c - 1).astype(np.int64)
    k1 = np.clip(np.floor(u1[hit]), 0, n_c - 1).astype(np.int64)
    span = int((j1 - j0).max()) + 1
    jj = j0[:, None] + np.arange(span)[None, :]  # (M, span)
    kk = np.arange(n_c)[None, :]  # (1, nC)
    ok = (jj <= j1[:, None])[:, :, None] & ((kk >= k0[:, None]) & (kk <= k1[:, None]))[:, None, :]
    base = (path[hit] * shape[1] + channel[hit]) * n_a  # (M,)
    flat = (base[:, None, None] + jj[:, :, None]) * n_c + kk[None, :, :]  # (M, span, nC)
    box = np.broadcast_to(hit[:, None, None], ok.shape)
    return flat[ok], box[ok]


def _paint(
    raster: NDArray[np.float32],
    cfg: RasterConfig,
    channel: IntArray,
    path: IntArray,
    a0: Array,
    a1: Array,
    c0: Array,
    c1: Array,
) -> None:
    """Paint 1 on the cells of path-frame boxes [a0, a1] x [c0, c1] (metres) of ``raster`` (P, C, nA, nC).

    For the 0/1 channels: the maximum of 0 or 1 and 1 is 1, so a plain store does what ``maximum.at`` did.
    """
    if len(path) == 0:
        return
    flat, _ = _box_cells(raster.shape, cfg, channel, path, a0, a1, c0, c1)
    raster.reshape(-1)[flat] = 1.0


def path_rasters(
    paths: GoalPaths,
    neighbors: Neighbors,
    controls: SceneControls,
    timestamp_us: int | NDArray[np.int64],
    config: RasterConfig | None = None,
    prepared: _Prepared | None = None,
) -> NDArray[np.float32]:
    """Rasters of P goal paths.

    Args:
        paths: goal paths (with their lane sequences) of A actors.
        neighbors: each actor's closest other actors at the current frame.
        controls: the scene's prepared traffic controls.
        timestamp_us: current time for light states: one for all, or (A,) one per actor.
        config: raster geometry; defaults to the paper's.
        prepared: ``frenet.prepare_paths(paths.points, paths.valid)`` if the caller has it (not prepared again;
            the same result, bit for bit).

    Returns:
        (P, 8, along_cells, cross_cells) float32; see the module docstring for the encoding.
    """
    cfg = config or RasterConfig()
    n_paths = paths.num_paths
    n_a, n_c, cs = cfg.along_cells, cfg.cross_cells, cfg.cell_size_m
    raster = _zeros_f32((n_paths, len(RasterChannel), n_a, n_c))
    if n_paths == 0:
        return raster
    pts, valid = paths.points, paths.valid
    # curvature at the first sample of each cell
    kappa = polyline_curvature(pts)
    np.clip(kappa, -1.0, 1.0, out=kappa)
    np.copyto(kappa, 0.0, where=~valid)
    sample_along = paths.spacing_m * np.arange(pts.shape[1])
    cell_of_sample = np.floor(sample_along / cs + 1e-9).astype(np.int64)
    first_in_cell = np.ones(len(cell_of_sample), dtype=bool)
    first_in_cell[1:] = cell_of_sample[1:] != cell_of_sample[:-1]
    use = first_in_cell & (cell_of_sample < n_a)
    cells = cell_of_sample[use]
    used = kappa if use.all() else kappa[:, use]
    if np.array_equal(cells, np.arange(len(cells))):  # one sample per cell from the first (1 m points, 1 m cells)
        raster[:, RasterChannel.CURVATURE, : len(cells), :] = used[:, :, None]  # the float32 cast of astype
    else:
        raster[:, RasterChannel.CURVATURE, cells, :] = used[:, :, None]

    # path bounding boxes, for cheap prefilters: (P, 2) min and max over valid points (a prefix of >= 2); the
    # masked reduction only for the paths with padding
    # per coordinate: a reduction over the middle axis of (P, L, 2) runs 2-wide inner loops, 5x slower (min and max
    # are exact, so the order of the reduction changes at most the sign of a zero, which compares equal)
    pmin = np.stack([pts[:, :, 0].min(axis=1), pts[:, :, 1].min(axis=1)], axis=1)
    pmax = np.stack([pts[:, :, 0].max(axis=1), pts[:, :, 1].max(axis=1)], axis=1)
    short = np.flatnonzero(~valid[:, -1])
    if len(short):
        vs = valid[short, :, None]
        pmin[short] = np.where(vs, pts[short], np.inf).min(axis=1)
        pmax[short] = np.where(vs, pts[short], -np.inf).max(axis=1)
    half_cross = 0.5 * n_c * cs

    # neighbours: project the centres of those near the path onto it
    nb_valid = neighbors.valid[paths.actor]  # (P, K)
    if nb_valid.any():
        nb_xy = neighbors.xy[paths.actor]  # (P, K, 2)
        reach = half_cross + cs + 0.5 * np.hypot(neighbors.length, neighbors.width)[paths.actor]  # (P, K)
        near = (
            nb_valid
            & (nb_xy[..., 0] >= pmin[:, None, 0] - reach)
            & (nb_xy[..., 0] <= pmax[:, None, 0] + reach)
            & (nb_xy[..., 1] >= pmin[:, None, 1] - reach)
            & (nb_xy[..., 1] <= pmax[:, None, 1] + reach)
        )
        p_idx, k_idx = np.nonzero(near)
        if len(p_idx):
            a, c, seg_k = path_from_world_masked(nb_xy, near, pts, valid, extend_ends=True, prepared=prepared)
            d_seg = pts[p_idx, seg_k + 1] - pts[p_idx, seg_k]
            d = neighbors.yaw[paths.actor[p_idx], k_idx] - np.arctan2(d_seg[:, 1], d_seg[:, 0])
            half_l = 0.5 * neighbors.length[paths.actor[p_idx], k_idx]
            half_w = 0.5 * neighbors.width[paths.actor[p_idx], k_idx]
            ea = np.abs(half_l * np.cos(d)) + np.abs(half_w * np.sin(d))
            ec = np.abs(half_l * np.sin(d)) + np.abs(half_w * np.cos(d))
            speed = neighbors.speed[paths.actor[p_idx], k_idx]
            occ = np.full(len(a), RasterChannel.ACTOR_OCCUPANCY, np.int64)
            flat, box = _box_cells(raster.shape, cfg, occ, p_idx.astype(np.int64), a - ea, a + ea, c - ec, c + ec)
            if len(flat):  # the same cells in both channels: occupancy 1, speed the maximum over the actors
                out = raster.reshape(-1)
                out[flat] = 1.0
                np.maximum.at(out, flat + (RasterChannel.ACTOR_SPEED - RasterChannel.ACTOR_OCCUPANCY) * n_a * n_c,
                              speed[box].astype(np.float32))  # fmt: skip

    # stop and yield signs: path-frame bounding box of the stop-line polygon
    if len(controls.sign_polygons):
        lo, hi = pmin - (half_cross + cs), pmax + (half_cross + cs)
        sb = controls.sign_bbox
        overlap = (
            (sb[None, :, 0] <= hi[:, None, 0])
            & (sb[None, :, 2] >= lo[:, None, 0])
            & (sb[None, :, 1] <= hi[:, None, 1])
            & (sb[None, :, 3] >= lo[:, None, 1])
        )
        p_idx, s_idx = np.nonzero(overlap)
        if len(p_idx):
            proj = path_from_world_rows(
                controls.sign_polygons[s_idx], p_idx, pts, valid, extend_ends=True, prepared=prepared
            )
            _paint(
                raster,
                cfg,
                controls.sign_channel[s_idx],
                p_idx.astype(np.int64),
                proj.along_m.min(axis=1),
                proj.along_m.max(axis=1),
                proj.cross_m.min(axis=1),
                proj.cross_m.max(axis=1),
            )

    # traffic lights
    if controls.lights:
        n_actors = len(paths.path_offsets) - 1
        actor_ts = np.broadcast_to(np.asarray(timestamp_us, dtype=np.int64), (n_actors,))
        path_ts = actor_ts[paths.actor]
        cache: dict[tuple[int, int], int] = {}

        def light_channels(light_idx: IntArray, path_idx: IntArray) -> IntArray:
            """Raster channel of each light at its path's timestamp (states looked up once per pair)."""
            out = np.empty(len(light_idx), dtype=np.int64)
            for i, (g, t) in enumerate(zip(light_idx.tolist(), path_ts[path_idx].tolist(), strict=True)):
                ch = cache.get((g, t))
                if ch is None:
                    ch = cache[(g, t)] = int(_LIGHT_CHANNEL[controls.lights[g].state_at(t)])
                out[i] = ch
            return out

        lane_pos = np.arange(len(paths.lane_index)) - np.repeat(paths.lane_offsets[:-1], np.diff(paths.lane_offsets))
        lane_path = np.repeat(np.arange(n_paths, dtype=np.int64), np.diff(paths.lane_offsets))
        n_lights = np.diff(controls.lane_light_offsets)[paths.lane_index]
        entry = np.flatnonzero((lane_pos >= 1) & (n_lights > 0))
        if len(entry):
            reps = n_lights[entry]
            e_rep = np.repeat(entry, reps)
            first = np.repeat(controls.lane_light_offsets[paths.lane_index[entry]], reps)
            local = np.arange(len(e_rep)) - np.repeat(np.cumsum(reps) - reps, reps)
            light_idx = controls.lane_light_index[first + local]
            at = paths.lane_start_m[e_rep]
            half = 0.5 * n_c * cs
            _paint(
                raster,
                cfg,
                light_channels(light_idx, lane_path[e_rep]),
                lane_path[e_rep],
                at,
                at,
                np.full(len(at), -half),
                np.full(len(at), half - 1e-9),
            )
        if len(controls.free_lights):
            pos = np.stack([controls.lights[g].position for g in controls.free_lights])  # (G', 2)
            proj = path_from_world(
                np.broadcast_to(pos, (n_paths,) + pos.shape), pts, valid, extend_ends=True, prepared=prepared
            )
            near = np.abs(proj.cross_m) <= cfg.light_lateral_range_m
            p_idx, g_idx = np.nonzero(near)
            at = proj.along_m[p_idx, g_idx]
            half = 0.5 * n_c * cs
            _paint(
                raster,
                cfg,
                light_channels(controls.free_lights[g_idx], p_idx),
                p_idx.astype(np.int64),
                at,
                at,
                np.full(len(at), -half),
                np.full(len(at), half - 1e-9),
            )
    return raster
