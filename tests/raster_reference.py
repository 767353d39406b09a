"""main's path rasters (before the single-pass painting), kept verbatim as the oracle of tests/test_raster_fast.py."""

from __future__ import annotations

import numpy as np
from numpy.typing import NDArray

from goalnet_data.config import RasterConfig
from goalnet_data.geometry.frenet import path_from_world, path_from_world_masked, path_from_world_rows
from goalnet_data.geometry.polyline import polyline_curvature
from goalnet_data.goals import GoalPaths
from goalnet_data.raster import _LIGHT_CHANNEL, Neighbors, RasterChannel, SceneControls

Array = NDArray[np.float64]
IntArray = NDArray[np.int64]


def _paint(
    raster: NDArray[np.float32],
    cfg: RasterConfig,
    channel: IntArray,
    path: IntArray,
    a0: Array,
    a1: Array,
    c0: Array,
    c1: Array,
    value: Array,
) -> None:
    """Max-paint path-frame boxes [a0, a1] x [c0, c1] (metres) onto ``raster`` (P, C, nA, nC)."""
    if len(path) == 0:
        return
    cs = cfg.cell_size_m
    n_a, n_c = cfg.along_cells, cfg.cross_cells
    u0 = c0 / cs + n_c / 2.0
    u1 = c1 / cs + n_c / 2.0
    hit = (a1 >= 0) & (a0 < n_a * cs) & (u1 >= 0) & (u0 < n_c)
    if not hit.any():
        return
    channel, path, value = channel[hit], path[hit], value[hit]
    j0 = np.clip(np.floor(a0[hit] / cs), 0, n_a - 1).astype(np.int64)
    j1 = np.clip(np.floor(a1[hit] / cs), 0, n_a - 1).astype(np.int64)
    k0 = np.clip(np.floor(u0[hit]), 0, n_c - 1).astype(np.int64)
    k1 = np.clip(np.floor(u1[hit]), 0, n_c - 1).astype(np.int64)
    span = int((j1 - j0).max()) + 1
    jj = j0[:, None] + np.arange(span)[None, :]  # (M, span)
    kk = np.arange(n_c)[None, :]  # (1, nC)
    ok = (jj <= j1[:, None])[:, :, None] & ((kk >= k0[:, None]) & (kk <= k1[:, None]))[:, None, :]
    flat = ((path[:, None, None] * raster.shape[1] + channel[:, None, None]) * n_a + jj[:, :, None]) * n_c + kk[
        :, None, :
    ]
    vals = np.broadcast_to(value[:, None, None], ok.shape)
    np.maximum.at(raster.reshape(-1), flat[ok], vals[ok].astype(np.float32))


def path_rasters(
    paths: GoalPaths,
    neighbors: Neighbors,
    controls: SceneControls,
    timestamp_us: int | NDArray[np.int64],
    config: RasterConfig | None = None,
) -> NDArray[np.float32]:
    """Rasters of P goal paths.

    Args:
        paths: goal paths (with their lane sequences) of A actors.
        neighbors: each actor's closest other actors at the current frame.
        controls: the scene's prepared traffic controls.
        timestamp_us: current time for light states: one for all, or (A,) one per actor.
        config: raster geometry; defaults to the paper's.

    Returns:
        (P, 8, along_cells, cross_cells) float32; see the module docstring for the encoding.
    """
    cfg = config or RasterConfig()
    n_paths = paths.num_paths
    n_a, n_c, cs = cfg.along_cells, cfg.cross_cells, cfg.cell_size_m
    raster = np.zeros((n_paths, len(RasterChannel), n_a, n_c), dtype=np.float32)
    if n_paths == 0:
        return raster
    pts, valid = paths.points, paths.valid
    # curvature at the first sample of each cell
    kappa = np.clip(polyline_curvature(pts), -1.0, 1.0)
    kappa = np.where(valid, kappa, 0.0)
    sample_along = paths.spacing_m * np.arange(pts.shape[1])
    cell_of_sample = np.floor(sample_along / cs + 1e-9).astype(np.int64)
    first_in_cell = np.ones(len(cell_of_sample), dtype=bool)
    first_in_cell[1:] = cell_of_sample[1:] != cell_of_sample[:-1]
    use = first_in_cell & (cell_of_sample < n_a)
    cells = cell_of_sample[use]
    if np.array_equal(cells, np.arange(len(cells))):  # one sample per cell from the first (1 m points, 1 m cells)
        raster[:, RasterChannel.CURVATURE, : len(cells), :] = kappa[:, use, None].astype(np.float32)
    else:
        raster[:, RasterChannel.CURVATURE, cells, :] = kappa[:, use, None].astype(np.float32)

    # path bounding boxes, for cheap prefilters: (P, 2) min and max over valid points (a prefix of >= 2)
    pmin = np.where(valid[..., None], pts, np.inf).min(axis=1)
    pmax = np.where(valid[..., None], pts, -np.inf).max(axis=1)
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
            a, c, seg_k = path_from_world_masked(nb_xy, near, pts, valid, extend_ends=True)
            d_seg = pts[p_idx, seg_k + 1] - pts[p_idx, seg_k]
            d = neighbors.yaw[paths.actor[p_idx], k_idx] - np.arctan2(d_seg[:, 1], d_seg[:, 0])
            half_l = 0.5 * neighbors.length[paths.actor[p_idx], k_idx]
            half_w = 0.5 * neighbors.width[paths.actor[p_idx], k_idx]
            ea = np.abs(half_l * np.cos(d)) + np.abs(half_w * np.sin(d))
            ec = np.abs(half_l * np.sin(d)) + np.abs(half_w * np.cos(d))
            speed = neighbors.speed[paths.actor[p_idx], k_idx]
            path_i = p_idx.astype(np.int64)
            for ch, val in ((RasterChannel.ACTOR_OCCUPANCY, np.ones_like(a)), (RasterChannel.ACTOR_SPEED, speed)):
                _paint(raster, cfg, np.full(len(a), ch, np.int64), path_i, a - ea, a + ea, c - ec, c + ec, val)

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
            proj = path_from_world_rows(controls.sign_polygons[s_idx], p_idx, pts, valid, extend_ends=True)
            _paint(
                raster,
                cfg,
                controls.sign_channel[s_idx],
                p_idx.astype(np.int64),
                proj.along_m.min(axis=1),
                proj.along_m.max(axis=1),
                proj.cross_m.min(axis=1),
                proj.cross_m.max(axis=1),
                np.ones(len(p_idx)),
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
                np.ones(len(at)),
            )
        if len(controls.free_lights):
            pos = np.stack([controls.lights[g].position for g in controls.free_lights])  # (G', 2)
            proj = path_from_world(np.broadcast_to(pos, (n_paths,) + pos.shape), pts, valid, extend_ends=True)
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
                np.ones(len(at)),
            )
    return raster
