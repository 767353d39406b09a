"""Per-row local map context: the lanes, traffic controls and polygons around an actor, in its frame.

Every shard row carries the map inside an actor-frame window (:class:`goalnet_data.config.MapContextConfig`:
``-behind_m <= x <= ahead_m``, ``|y| <= half_width_m``), filled from the source-agnostic :class:`Scene`, so
every source provides it with what its Scene holds:

- lanes: every lane centerline of the lane graph, resampled every ``lane_spacing_m`` of arc length (end points
  kept), then clipped exactly to the window (segments cut at the window's edges). A lane that leaves and re-enters
  the window is stored once per piece (its id repeated). Per lane: id, :class:`LaneType`, is_intersection
  (False where the source does not say) and the :class:`LightState` of the lights controlling it at the sample
  time (the most restrictive, RED > YELLOW > GREEN > UNKNOWN; UNKNOWN where no light controls it);
- controls (:class:`ControlKind`): stop lines as a segment (the principal axis of their polygon: first and last
  vertex projections), STOP_SIGN / YIELD stop lines as STOP_SIGN / YIELD_SIGN segments, TRAFFIC_LIGHT,
  PED_CROSSING and TURN_STOP stop lines as STOP_LINE, traffic lights as degenerate segments (both end points at
  the light); segments clipped to the window, those outside it dropped;
- polygons (:class:`PolygonKind`): the Scene's crosswalks and drivable areas, clipped to the window
  (Sutherland-Hodgman); polygons left with fewer than 3 vertices are dropped.

Shard encoding (all coordinates float32 metres, actor frame): ``map_lane_xy`` is
``list<list<fixed_size_list<float32, 2>>>`` (lanes, then points), the per-lane columns are ``list<...>`` in the
same lane order, ``map_control_xy`` is ``list<(2, 2) tensor>``, ``map_polygon_xy`` like ``map_lane_xy``.
"""

from __future__ import annotations

import dataclasses
import enum
from collections.abc import Sequence

import numpy as np
import pyarrow as pa
from numpy.typing import NDArray

from goalnet_data.config import MapContextConfig
from goalnet_data.geometry.polygon import clip_polygons, clip_segments, near_boxes
from goalnet_data.map.controls import LightState, StopLine, StopLineType, TrafficLight
from goalnet_data.map.lane_graph import LaneGraph
from goalnet_data.scene.scene import Scene
from goalnet_data.shards.tensors import (
    bool_array,
    column_values,
    encode_strings,
    list_parts,
    numeric_array,
    take_strings,
)

Array = NDArray[np.float64]
IntArray = NDArray[np.int64]
F32 = NDArray[np.float32]
_F32 = pa.float32()
_POINT = pa.list_(_F32, 2)
_MIN_PIECE_M = 1e-4  # clipped segments shorter than this (touching a window corner) are dropped


class ControlKind(enum.Enum):
    """Traffic-control kinds of ``map_control_kind`` (int8 values in the shard)."""

    STOP_LINE = 0
    STOP_SIGN = 1
    YIELD_SIGN = 2
    TRAFFIC_LIGHT = 3


class PolygonKind(enum.Enum):
    """Polygon kinds of ``map_polygon_kind`` (int8 values in the shard)."""

    CROSSWALK = 0
    DRIVABLE_AREA = 1


_KIND_OF_STOP_LINE = {
    StopLineType.STOP_SIGN: ControlKind.STOP_SIGN,
    StopLineType.YIELD: ControlKind.YIELD_SIGN,
    StopLineType.TRAFFIC_LIGHT: ControlKind.STOP_LINE,
    StopLineType.PED_CROSSING: ControlKind.STOP_LINE,
    StopLineType.TURN_STOP: ControlKind.STOP_LINE,
}
# most restrictive light wins on a lane controlled by several
_LIGHT_RANK = np.array([0, 3, 2, 1], dtype=np.int64)  # indexed by LightState value: UNKNOWN, RED, YELLOW, GREEN


@dataclasses.dataclass(frozen=True)
class MapContext:
    """Local map around one actor, actor frame (x forward, y left), metres, float32.

    Attributes:
        lane_xy: L lanes, each (K_i, 2) centerline points, K_i >= 2.
        lane_ids: (L,) lane ids (repeated for a lane cut into several pieces by the window).
        lane_type: (L,) int8 :class:`goalnet_data.map.lane_graph.LaneType` value.
        lane_is_intersection: (L,) bool.
        lane_light: (L,) int8 :class:`goalnet_data.map.controls.LightState` value at the sample time (UNKNOWN
            where no light controls the lane).
        control_xy: (C, 2, 2) segment end points (a sign or light is a degenerate segment).
        control_kind: (C,) int8 :class:`ControlKind` value.
        polygon_xy: G polygons, each (M_j, 2), M_j >= 3.
        polygon_kind: (G,) int8 :class:`PolygonKind` value.
    """

    lane_xy: tuple[NDArray[np.float32], ...]
    lane_ids: tuple[str, ...]
    lane_type: NDArray[np.int8]
    lane_is_intersection: NDArray[np.bool_]
    lane_light: NDArray[np.int8]
    control_xy: NDArray[np.float32]
    control_kind: NDArray[np.int8]
    polygon_xy: tuple[NDArray[np.float32], ...]
    polygon_kind: NDArray[np.int8]

    def __post_init__(self) -> None:
        """Check shapes and lengths."""
        n = len(self.lane_xy)
        if not (len(self.lane_ids) == len(self.lane_type) == len(self.lane_is_intersection) == len(self.lane_light)):
            raise ValueError(f"MapContext: {n} lanes but per-lane fields of other lengths")
        if len(self.lane_ids) != n:
            raise ValueError(f"MapContext: {n} lane polylines but {len(self.lane_ids)} lane ids")
        for i, p in enumerate(self.lane_xy):
            if p.ndim != 2 or p.shape[1] != 2 or len(p) < 2:
                raise ValueError(f"MapContext: lane {i} must have shape (K >= 2, 2), got {p.shape}")
        if self.control_xy.shape[1:] != (2, 2) or len(self.control_kind) != len(self.control_xy):
            raise ValueError(f"MapContext: control_xy must be (C, 2, 2) with C kinds, got {self.control_xy.shape}")
        for i, p in enumerate(self.polygon_xy):
            if p.ndim != 2 or p.shape[1] != 2 or len(p) < 3:
                raise ValueError(f"MapContext: polygon {i} must have shape (M >= 3, 2), got {p.shape}")
        if len(self.polygon_kind) != len(self.polygon_xy):
            raise ValueError("MapContext: polygon_kind must have one entry per polygon")


def empty_map_context() -> MapContext:
    """A context with no lanes, controls or polygons."""
    return MapContext(
        lane_xy=(),
        lane_ids=(),
        lane_type=np.zeros(0, np.int8),
        lane_is_intersection=np.zeros(0, bool),
        lane_light=np.zeros(0, np.int8),
        control_xy=np.zeros((0, 2, 2), np.float32),
        control_kind=np.zeros(0, np.int8),
        polygon_xy=(),
        polygon_kind=np.zeros(0, np.int8),
    )


# --- building (world -> actor frame, clipped) ----------------------------------------------------------------


def stop_line_segment(stop: StopLine) -> Array:
    """(2, 2) the stop line's extent along the principal axis of its polygon, through its centroid."""
    p = stop.polygon
    centre = p.mean(axis=0)
    if len(p) < 2:
        return np.stack([centre, centre])
    _, _, vt = np.linalg.svd(p - centre, full_matrices=False)
    axis = vt[0]
    t = (p - centre) @ axis
    return np.stack([centre + t.min() * axis, centre + t.max() * axis])


def simplify_polyline(points: Array, tolerance_m: float) -> NDArray[np.bool_]:
    """Douglas-Peucker: (K,) mask of the points kept so every dropped point is within ``tolerance_m`` of the rest."""
    keep = np.zeros(len(points), dtype=bool)
    keep[[0, -1]] = True
    stack = [(0, len(points) - 1)]
    while stack:
        lo, hi = stack.pop()
        if hi - lo < 2:
            continue
        a, d = points[lo], points[hi] - points[lo]
        rel = points[lo + 1 : hi] - a
        n = float(np.hypot(d[0], d[1]))
        dist = np.abs(rel[:, 0] * d[1] - rel[:, 1] * d[0]) / n if n > 0 else np.hypot(rel[:, 0], rel[:, 1])
        k = int(np.argmax(dist))
        if dist[k] > tolerance_m:
            mid = lo + 1 + k
            keep[mid] = True
            stack += [(lo, mid), (mid, hi)]
    return keep


_RESAMPLED: list[tuple[LaneGraph, float, float, Array, IntArray]] = []
"""The last lane graph's resampled lanes: the scenes of one map share its LaneGraph object (the readers parse a
map once per process), so a build resamples each map once per worker, not once per scene."""


def _resample_lanes(lanes: LaneGraph, spacing_m: float, tolerance_m: float = 0.0) -> tuple[Array, IntArray]:
    """All centerlines resampled every ``spacing_m`` (end points kept), then simplified to ``tolerance_m``.

    Cached for the last lane graph object (read-only arrays): the result depends only on it and the two values.

    Returns:
        ``(points (Q, 2), offsets (N + 1,))``, every lane >= 2 points.
    """
    for graph, spacing, tolerance, pts, offsets in _RESAMPLED:
        if graph is lanes and spacing == spacing_m and tolerance == tolerance_m:
            return pts, offsets
    pts, offsets = _resample_lanes_uncached(lanes, spacing_m, tolerance_m)
    pts.setflags(write=False)
    offsets.setflags(write=False)
    _RESAMPLED[:] = [(lanes, spacing_m, tolerance_m, pts, offsets)]
    return pts, offsets


def _resample_lanes_uncached(lanes: LaneGraph, spacing_m: float, tolerance_m: float) -> tuple[Array, IntArray]:
    """:func:`_resample_lanes` without the cache."""
    n = len(lanes)
    if n == 0:
        return np.zeros((0, 2)), np.zeros(1, np.int64)
    counts = np.ceil(lanes.length_m / spacing_m - 1e-9).astype(np.int64) + 1  # samples at 0, s, .., and the end
    counts = np.maximum(counts, 2)
    offsets = np.concatenate([[0], np.cumsum(counts)]).astype(np.int64)
    lane = np.repeat(np.arange(n), counts)
    local = np.arange(offsets[-1]) - offsets[lane]
    s = np.minimum(local * spacing_m, lanes.length_m[lane])
    s[offsets[1:] - 1] = lanes.length_m  # exact end points
    flat = lanes.lane_base_m[lane] + s
    pts = np.stack([np.interp(flat, lanes.flat_arc_m, lanes.points[:, 0]),
                    np.interp(flat, lanes.flat_arc_m, lanes.points[:, 1])], axis=-1)  # fmt: skip
    if tolerance_m <= 0:
        return pts, offsets
    keep = np.concatenate([simplify_polyline(pts[offsets[i] : offsets[i + 1]], tolerance_m) for i in range(n)])
    kept_counts = np.add.reduceat(keep.astype(np.int64), offsets[:-1])
    return pts[keep], np.concatenate([[0], np.cumsum(kept_counts)]).astype(np.int64)


CLIP_CHUNK_VERTICES = 1 << 20
"""Polygon vertices clipped at once by :meth:`MapContextBuilder.columns` (bounds its temporaries to ~200 MB)."""


def _quantize(xy: Array, quantum_m: float) -> F32:
    """Round to multiples of ``quantum_m`` (0: no rounding) and cast to float32."""
    out: F32 = (np.round(xy / quantum_m) * quantum_m if quantum_m > 0 else xy).astype(np.float32)
    return out


def _to_actor(points: Array, pose: Array) -> Array:
    """(S, 2) world points, (S, 3) poses -> (S, 2) actor-frame points."""
    c, s = np.cos(pose[:, 2]), np.sin(pose[:, 2])
    dx, dy = points[:, 0] - pose[:, 0], points[:, 1] - pose[:, 1]
    return np.stack([c * dx + s * dy, -s * dx + c * dy], axis=-1)


def _to_actor_pair(p: Array, q: Array, pose: Array) -> tuple[Array, Array]:
    """``(_to_actor(p, pose), _to_actor(q, pose))`` with the pose's cosines and sines computed once."""
    c, s = np.cos(pose[:, 2]), np.sin(pose[:, 2])
    out = []
    for points in (p, q):
        dx, dy = points[:, 0] - pose[:, 0], points[:, 1] - pose[:, 1]
        out.append(np.stack([c * dx + s * dy, -s * dx + c * dy], axis=-1))
    return out[0], out[1]


class MapContextBuilder:
    """A scene's map prepared once (resampled lanes, control segments); :meth:`columns` fills shard rows."""

    def __init__(self, scene: Scene, config: MapContextConfig | None = None) -> None:
        """Resample the lanes and prepare the controls and polygons of ``scene``."""
        self.config = cfg = config or MapContextConfig()
        lanes = scene.lanes
        self.lanes = lanes
        self.box = (-cfg.behind_m, cfg.ahead_m, -cfg.half_width_m, cfg.half_width_m)
        self.reach_m = float(np.hypot(max(cfg.ahead_m, cfg.behind_m), cfg.half_width_m))
        self.points, self.offsets = _resample_lanes(lanes, cfg.lane_spacing_m, cfg.lane_tolerance_m)
        # lane bounding boxes of the resampled points (they lie on the centerline, so within its bbox)
        self.lane_bbox = lanes.bbox
        self._id_bytes, self._id_offsets = encode_strings(lanes.lane_ids)
        self.control_world, self.control_kind = _controls(scene.stop_lines, scene.traffic_lights)
        self.polygons = [(p, PolygonKind.CROSSWALK.value) for p in scene.crosswalks]
        self.polygons += [(p, PolygonKind.DRIVABLE_AREA.value) for p in scene.drivable_areas]
        self.polygon_bbox = np.array(
            [np.concatenate([p.min(axis=0), p.max(axis=0)]) for p, _ in self.polygons], dtype=np.float64
        ).reshape(-1, 4)
        self.polygon_points = np.concatenate([p for p, _ in self.polygons]) if self.polygons else np.zeros((0, 2))
        self.polygon_offsets = np.concatenate([[0], np.cumsum([len(p) for p, _ in self.polygons])]).astype(np.int64)
        self.polygon_kind = np.array([k for _, k in self.polygons], dtype=np.int8)
        self.lights: tuple[TrafficLight, ...] = scene.traffic_lights
        light_lanes = [
            np.array([lanes.index_of[i] for i in light.lane_ids if i in lanes.index_of], dtype=np.int64)
            for light in self.lights
        ]
        # (light, lane) pairs: a lane's rank is the maximum over its lights (np.maximum.at, one call per time)
        self._pair_light = np.repeat(np.arange(len(light_lanes), dtype=np.int64), [len(i) for i in light_lanes])
        self._pair_lane = np.concatenate(light_lanes) if light_lanes else np.zeros(0, np.int64)

    def lane_lights(self, timestamp_us: int) -> NDArray[np.int8]:
        """(N,) int8 LightState of every lane at the time (the most restrictive of its lights; UNKNOWN: none)."""
        rank = np.zeros(len(self.lanes), dtype=np.int64)
        if len(self._pair_lane):
            light_rank = _LIGHT_RANK[[light.state_at(timestamp_us).value for light in self.lights]]
            np.maximum.at(rank, self._pair_lane, light_rank[self._pair_light])
        inverse = np.argsort(_LIGHT_RANK)  # rank -> LightState value
        out: NDArray[np.int8] = inverse[rank].astype(np.int8)
        return out

    def columns(self, poses: Array, timestamps_us: Sequence[int] | NDArray[np.int64]) -> dict[str, pa.Array]:
        """The ``map_*`` shard columns of A rows with world poses (A, 3) ``[x, y, yaw]`` at the given times."""
        pose = np.asarray(poses, dtype=np.float64).reshape(-1, 3)
        ts = np.asarray(timestamps_us, dtype=np.int64).reshape(-1)
        out = self._lane_columns(pose, ts)
        out.update(self._control_columns(pose))
        out.update(self._polygon_columns(pose))
        return out

    def _lane_columns(self, pose: Array, ts: NDArray[np.int64]) -> dict[str, pa.Array]:
        lanes, n_rows = self.lanes, len(pose)
        if len(lanes) and n_rows:
            near = near_boxes(self.lane_bbox, pose, self.reach_m)  # ascending: the pairs stay row-major
            bb = self.lane_bbox[near]
            dx = np.maximum(np.maximum(bb[None, :, 0] - pose[:, None, 0], pose[:, None, 0] - bb[None, :, 2]), 0.0)
            dy = np.maximum(np.maximum(bb[None, :, 1] - pose[:, None, 1], pose[:, None, 1] - bb[None, :, 3]), 0.0)
            row, sub = np.nonzero(dx * dx + dy * dy <= self.reach_m**2)  # (R,) candidate (row, lane) pairs
            lane = near[sub]
        else:
            row = lane = np.zeros(0, np.int64)
        n_seg = self.offsets[lane + 1] - self.offsets[lane] - 1  # segments per pair
        pair = np.repeat(np.arange(len(row)), n_seg)
        seg = np.arange(len(pair)) - np.repeat(np.cumsum(n_seg) - n_seg, n_seg)  # segment index in its lane
        start = self.offsets[lane[pair]] + seg
        p_pose = pose[row[pair]]
        a, b = _to_actor_pair(self.points[start], self.points[start + 1], p_pose)
        t0, t1, hit = clip_segments(a, b, self.box)
        hit &= (t1 - t0) * np.hypot(*(b - a).T) > _MIN_PIECE_M
        k = np.flatnonzero(hit)
        pair_k, seg_k, t0k, t1k = pair[k], seg[k], t0[k], t1[k]
        # a piece continues while consecutive segments of the same (row, lane) pair meet inside the window
        cont = np.zeros(len(k), dtype=bool)
        if len(k) > 1:
            same = (pair_k[1:] == pair_k[:-1]) & (seg_k[1:] == seg_k[:-1] + 1)
            cont[1:] = same & (t1k[:-1] >= 1.0) & (t0k[1:] <= 0.0)
        new = ~cont  # (S',) a piece starts here
        piece_of = np.cumsum(new) - 1
        n_pieces = int(new.sum())
        ends = a[k] + t1k[:, None] * (b[k] - a[k])  # (S', 2)
        firsts = a[k][new] + t0k[new][:, None] * (b[k][new] - a[k][new])  # (n_pieces, 2)
        seg_counts = np.bincount(piece_of, minlength=n_pieces)
        pt_offsets = np.concatenate([[0], np.cumsum(seg_counts + 1)]).astype(np.int64)
        pts = np.zeros((int(pt_offsets[-1]), 2))
        first_pos = pt_offsets[:-1]
        pts[first_pos] = firsts
        pos = np.arange(len(k)) - np.repeat(np.cumsum(seg_counts) - seg_counts, seg_counts) + 1
        pts[first_pos[piece_of] + pos] = ends
        piece_pair = pair_k[new]
        piece_row = row[piece_pair]
        piece_lane = lane[piece_pair]
        row_offsets = np.searchsorted(piece_row, np.arange(n_rows + 1)).astype(np.int64)
        light = np.zeros(n_pieces, dtype=np.int8)
        for t in np.unique(ts[piece_row]).tolist() if n_pieces and self.lights else []:
            sel = ts[piece_row] == t
            light[sel] = self.lane_lights(int(t))[piece_lane[sel]]
        ids = take_strings(self._id_bytes, self._id_offsets, piece_lane)
        lane_xy = pa.ListArray.from_arrays(
            _array(pt_offsets.astype(np.int32)),
            pa.FixedSizeListArray.from_arrays(_array(_quantize(pts, self.config.quantum_m).reshape(-1)), 2),
        )
        ro = _array(row_offsets.astype(np.int32))
        known = lanes.is_intersection & lanes.intersection_known
        return {
            "map_lane_xy": pa.ListArray.from_arrays(ro, lane_xy),
            "map_lane_ids": pa.ListArray.from_arrays(ro, ids),
            "map_lane_type": pa.ListArray.from_arrays(ro, _array(lanes.lane_type[piece_lane].astype(np.int8))),
            "map_lane_is_intersection": pa.ListArray.from_arrays(ro, _array(known[piece_lane])),
            "map_lane_light": pa.ListArray.from_arrays(ro, _array(light)),
        }

    def _control_columns(self, pose: Array) -> dict[str, pa.Array]:
        n_rows = len(pose)
        mid = self.control_world.mean(axis=1)  # (C, 2)
        half = np.hypot(*(self.control_world[:, 1] - self.control_world[:, 0]).T) / 2.0  # (C,)
        d2 = ((mid[None, :, :] - pose[:, None, :2]) ** 2).sum(-1)  # (A, C)
        row, ctl = np.nonzero(d2 <= (self.reach_m + half[None, :]) ** 2)  # row-major: sorted by row
        a = _to_actor(self.control_world[ctl, 0], pose[row])
        b = _to_actor(self.control_world[ctl, 1], pose[row])
        t0, t1, hit = clip_segments(a, b, self.box)
        d = b - a
        seg = np.stack([a + t0[:, None] * d, a + t1[:, None] * d], axis=1)[hit]  # (C', 2, 2)
        offsets = np.searchsorted(row[hit], np.arange(n_rows + 1)).astype(np.int32)
        ro = _array(offsets)
        xy = pa.FixedSizeListArray.from_arrays(
            pa.FixedSizeListArray.from_arrays(_array(_quantize(seg, self.config.quantum_m).reshape(-1)), 2), 2
        )
        return {
            "map_control_xy": pa.ListArray.from_arrays(ro, xy),
            "map_control_kind": pa.ListArray.from_arrays(ro, _array(self.control_kind[ctl[hit]])),
        }

    def _polygon_columns(self, pose: Array) -> dict[str, pa.Array]:
        n_rows = len(pose)
        if self.polygons and n_rows:
            # Sutherland-Hodgman output lies in the polygon's convex hull (so its bounding box) and in the window
            # (within reach_m of the pose): a polygon whose box is farther than reach_m clips to nothing
            near = near_boxes(self.polygon_bbox, pose, self.reach_m)  # ascending: the pairs keep their order
            bb = self.polygon_bbox[near]
            dx = np.maximum(np.maximum(bb[None, :, 0] - pose[:, None, 0], pose[:, None, 0] - bb[None, :, 2]), 0.0)
            dy = np.maximum(np.maximum(bb[None, :, 1] - pose[:, None, 1], pose[:, None, 1] - bb[None, :, 3]), 0.0)
            row, sub = np.nonzero(dx * dx + dy * dy <= self.reach_m**2)  # row-major: rows, then scene order
            poly = near[sub]
        else:
            row = poly = np.zeros(0, np.int64)
        sizes = self.polygon_offsets[poly + 1] - self.polygon_offsets[poly]
        # (row, polygon) pairs in chunks of about CLIP_CHUNK_VERTICES vertices: the clip's temporaries grow with
        # rows x vertices (a large polygon near many rows), the results do not depend on the chunking
        ends = np.cumsum(sizes)
        parts: list[tuple[Array, IntArray]] = []
        start = 0
        while start < len(row):
            base = int(ends[start - 1]) if start else 0
            stop = max(start + 1, int(np.searchsorted(ends, base + CLIP_CHUNK_VERTICES, side="right")))
            r, p, n = row[start:stop], poly[start:stop], sizes[start:stop]
            pair = np.repeat(np.arange(len(r)), n)
            vert = np.arange(len(pair)) - np.repeat(np.cumsum(n) - n, n) + self.polygon_offsets[p[pair]]
            local = _to_actor(self.polygon_points[vert], pose[r[pair]])
            v, off = clip_polygons(local, np.concatenate([[0], np.cumsum(n)]).astype(np.int64), self.box)
            parts.append((v, np.diff(off)))
            start = stop
        verts = np.concatenate([v for v, _ in parts]) if parts else np.zeros((0, 2))
        counts_per_pair = np.concatenate([c for _, c in parts]) if parts else np.zeros(0, np.int64)
        keep = counts_per_pair >= 3
        verts = verts[np.repeat(keep, counts_per_pair)]
        vert_counts = counts_per_pair[keep]
        kinds = self.polygon_kind[poly[keep]]
        counts = np.bincount(row[keep], minlength=n_rows)
        inner = pa.ListArray.from_arrays(
            _array(np.concatenate([[0], np.cumsum(vert_counts)]).astype(np.int32)),
            pa.FixedSizeListArray.from_arrays(_array(_quantize(verts, self.config.quantum_m).reshape(-1)), 2),
        )
        ro = _array(np.concatenate([[0], np.cumsum(counts)]).astype(np.int32))
        return {
            "map_polygon_xy": pa.ListArray.from_arrays(ro, inner),
            "map_polygon_kind": pa.ListArray.from_arrays(ro, _array(kinds.astype(np.int8))),
        }


_STOP_SEGMENTS: list[tuple[Sequence[StopLine], Array, NDArray[np.int8]]] = []
"""The last map's stop-line segments (the scenes of a map share the reader's stop-line tuple)."""


def _controls(stop_lines: Sequence[StopLine], lights: Sequence[TrafficLight]) -> tuple[Array, NDArray[np.int8]]:
    """(C, 2, 2) world segments and (C,) int8 kinds of the stop lines (cached per map), then the lights."""
    if _STOP_SEGMENTS and _STOP_SEGMENTS[0][0] is stop_lines:
        stop_world, stop_kind = _STOP_SEGMENTS[0][1:]
    else:
        stop_world = np.array([stop_line_segment(s) for s in stop_lines], dtype=np.float64).reshape(-1, 2, 2)
        stop_kind = np.array([_KIND_OF_STOP_LINE[s.type].value for s in stop_lines], dtype=np.int8)
        _STOP_SEGMENTS[:] = [(stop_lines, stop_world, stop_kind)]
    light_world = np.array([np.stack([g.position, g.position]) for g in lights], dtype=np.float64).reshape(-1, 2, 2)
    world = np.concatenate([stop_world, light_world])
    kind = np.concatenate([stop_kind, np.full(len(lights), ControlKind.TRAFFIC_LIGHT.value, dtype=np.int8)])
    return world, kind


def quantize(xy: Array, config: MapContextConfig) -> F32:
    """Coordinates as the map context stores them (rounded to ``config.quantum_m``, float32)."""
    return _quantize(np.asarray(xy, dtype=np.float64), config.quantum_m)


# --- reading ----------------------------------------------------------------------------------------------------


@dataclasses.dataclass(frozen=True)
class MapContextBatch:
    """The map context of B rows, flat (struct of arrays; CSR offsets per row), for vectorized drawing.

    Attributes:
        lane_points: (Q, 2) float32 lane points of every lane of every row.
        lane_point_offsets: (L + 1,) lane l is ``lane_points[lane_point_offsets[l]:lane_point_offsets[l + 1]]``.
        lane_offsets: (B + 1,) row b holds lanes ``lane_offsets[b]:lane_offsets[b + 1]``.
        lane_type: (L,) int8.
        lane_is_intersection: (L,) bool.
        lane_light: (L,) int8 LightState value.
        control_xy: (C, 2, 2) float32.
        control_kind: (C,) int8.
        control_offsets: (B + 1,).
        polygon_points: (V, 2) float32.
        polygon_point_offsets: (G + 1,).
        polygon_kind: (G,) int8.
        polygon_offsets: (B + 1,).
    """

    lane_points: F32
    lane_point_offsets: IntArray
    lane_offsets: IntArray
    lane_type: NDArray[np.int8]
    lane_is_intersection: NDArray[np.bool_]
    lane_light: NDArray[np.int8]
    control_xy: F32
    control_kind: NDArray[np.int8]
    control_offsets: IntArray
    polygon_points: F32
    polygon_point_offsets: IntArray
    polygon_kind: NDArray[np.int8]
    polygon_offsets: IntArray


def _array(values: NDArray[np.generic]) -> pa.Array:
    """A 1-D numpy array -> Arrow, equal to ``pa.array(values)``.

    Built from its buffers: ``pa.array`` imports pandas on first use in every build process.
    """
    values = np.asarray(values)
    if values.dtype == np.bool_:
        return bool_array(values.astype(np.bool_, copy=False))
    return numeric_array(values, pa.from_numpy_dtype(values.dtype))


def _points(arr: pa.Array) -> F32:
    """fixed_size_list<float32, 2> array -> (P, 2) float32."""
    out: F32 = column_values(arr.flatten()).astype(np.float32).reshape(-1, 2)
    return out


def nested_points(col: pa.Array | pa.ChunkedArray) -> tuple[IntArray, IntArray, F32]:
    """list<list<point>> -> (row offsets (R + 1,), item offsets (I + 1,), points (P, 2))."""
    row_off, items = list_parts(col)
    item_off = column_values(items.offsets).astype(np.int64)
    pts = _points(items.values.slice(int(item_off[0]), int(item_off[-1] - item_off[0])))
    return row_off, item_off - item_off[0], pts


def _flat(col: pa.Array | pa.ChunkedArray, dtype: type[np.generic]) -> NDArray[np.generic]:
    _, values = list_parts(col)
    return np.asarray(column_values(values), dtype=dtype)


def map_context_batch(table: pa.Table | pa.RecordBatch) -> MapContextBatch:
    """The ``map_*`` columns of every row of ``table`` as flat arrays (no Python loop over rows).

    Raises:
        KeyError: the table has no map context columns (a shard from before schema 1.1).
    """
    lane_off, lane_pt_off, lane_pts = nested_points(table.column("map_lane_xy"))
    poly_off, poly_pt_off, poly_pts = nested_points(table.column("map_polygon_xy"))
    ctl_off, ctl_values = list_parts(table.column("map_control_xy"))
    ctl = column_values(ctl_values.flatten().flatten()).astype(np.float32).reshape(-1, 2, 2)
    return MapContextBatch(
        lane_points=lane_pts,
        lane_point_offsets=lane_pt_off,
        lane_offsets=lane_off,
        lane_type=_flat(table.column("map_lane_type"), np.int8).astype(np.int8),
        lane_is_intersection=_flat(table.column("map_lane_is_intersection"), np.bool_).astype(bool),
        lane_light=_flat(table.column("map_lane_light"), np.int8).astype(np.int8),
        control_xy=ctl,
        control_kind=_flat(table.column("map_control_kind"), np.int8).astype(np.int8),
        control_offsets=ctl_off,
        polygon_points=poly_pts,
        polygon_point_offsets=poly_pt_off,
        polygon_kind=_flat(table.column("map_polygon_kind"), np.int8).astype(np.int8),
        polygon_offsets=poly_off,
    )


def map_context_from_table(table: pa.Table | pa.RecordBatch, row: int) -> MapContext:
    """The :class:`MapContext` of one row of shard rows.

    Raises:
        IndexError: ``row`` is outside the table.
        KeyError: the table has no map context columns.
    """
    if not 0 <= row < table.num_rows:
        raise IndexError(f"map_context_from_table: row {row} outside [0, {table.num_rows})")
    one = table.slice(row, 1)
    m = map_context_batch(one)
    lanes = tuple(
        m.lane_points[m.lane_point_offsets[i] : m.lane_point_offsets[i + 1]].copy() for i in range(len(m.lane_type))
    )
    polys = tuple(
        m.polygon_points[m.polygon_point_offsets[i] : m.polygon_point_offsets[i + 1]].copy()
        for i in range(len(m.polygon_kind))
    )
    ids = one.column("map_lane_ids").to_pylist()[0] or []
    return MapContext(
        lane_xy=lanes,
        lane_ids=tuple(str(i) for i in ids),
        lane_type=m.lane_type,
        lane_is_intersection=m.lane_is_intersection,
        lane_light=m.lane_light,
        control_xy=m.control_xy,
        control_kind=m.control_kind,
        polygon_xy=polys,
        polygon_kind=m.polygon_kind,
    )


__all__ = [
    "ControlKind",
    "clip_segments",
    "LightState",
    "MapContext",
    "MapContextBatch",
    "MapContextBuilder",
    "PolygonKind",
    "empty_map_context",
    "map_context_batch",
    "map_context_from_table",
    "stop_line_segment",
]
