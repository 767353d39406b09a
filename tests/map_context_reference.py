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


# --- MapContextBuilder._lane_columns as it was (every lane's bbox against every row; lane ids one by one) --------

from typing import Any  # noqa: E402

import pyarrow as pa  # noqa: E402

import goalnet_data.map_context as mc  # noqa: E402
from goalnet_data.geometry.polygon import clip_polygons  # noqa: E402
from goalnet_data.map_context import _MIN_PIECE_M, _array, _quantize, _to_actor, clip_segments  # noqa: E402
from goalnet_data.shards.tensors import string_array  # noqa: E402


def lane_columns_reference(self: Any, pose: Array, ts: Any) -> dict[str, pa.Array]:
    """``MapContextBuilder._lane_columns`` before the block prefilter and the gathered lane ids (the oracle)."""
    lanes, n_rows = self.lanes, len(pose)
    if len(lanes) and n_rows:
        bb = self.lane_bbox
        dx = np.maximum(np.maximum(bb[None, :, 0] - pose[:, None, 0], pose[:, None, 0] - bb[None, :, 2]), 0.0)
        dy = np.maximum(np.maximum(bb[None, :, 1] - pose[:, None, 1], pose[:, None, 1] - bb[None, :, 3]), 0.0)
        row, lane = np.nonzero(dx * dx + dy * dy <= self.reach_m**2)  # (R,) candidate (row, lane) pairs
    else:
        row = lane = np.zeros(0, np.int64)
    n_seg = self.offsets[lane + 1] - self.offsets[lane] - 1  # segments per pair
    pair = np.repeat(np.arange(len(row)), n_seg)
    seg = np.arange(len(pair)) - np.repeat(np.cumsum(n_seg) - n_seg, n_seg)  # segment index in its lane
    start = self.offsets[lane[pair]] + seg
    p_row = row[pair]
    a = _to_actor(self.points[start], pose[p_row])
    b = _to_actor(self.points[start + 1], pose[p_row])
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
    ids = string_array([lanes.lane_ids[i] for i in piece_lane.tolist()])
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


def polygon_columns_reference(self: Any, pose: Array) -> dict[str, pa.Array]:
    """``MapContextBuilder._polygon_columns`` before the block prefilter (the oracle)."""
    n_rows = len(pose)
    if self.polygons and n_rows:
        # Sutherland-Hodgman output lies in the polygon's convex hull (so its bounding box) and in the window
        # (within reach_m of the pose): a polygon whose box is farther than reach_m clips to nothing
        bb = self.polygon_bbox
        dx = np.maximum(np.maximum(bb[None, :, 0] - pose[:, None, 0], pose[:, None, 0] - bb[None, :, 2]), 0.0)
        dy = np.maximum(np.maximum(bb[None, :, 1] - pose[:, None, 1], pose[:, None, 1] - bb[None, :, 3]), 0.0)
        row, poly = np.nonzero(dx * dx + dy * dy <= self.reach_m**2)  # row-major: rows, then scene order
    else:
        row = poly = np.zeros(0, np.int64)
    sizes = self.polygon_offsets[poly + 1] - self.polygon_offsets[poly]
    # (row, polygon) pairs in chunks of about mc.CLIP_CHUNK_VERTICES vertices: the clip's temporaries grow with
    # rows x vertices (a large polygon near many rows), the results do not depend on the chunking
    ends = np.cumsum(sizes)
    parts: list[tuple[Array, Array]] = []
    start = 0
    while start < len(row):
        base = int(ends[start - 1]) if start else 0
        stop = max(start + 1, int(np.searchsorted(ends, base + mc.CLIP_CHUNK_VERTICES, side="right")))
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
