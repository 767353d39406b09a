"""A uniform-grid index over polyline segments: "which polylines pass within r of p".

Every segment is registered in each grid cell that the bounding box of one of its pieces (cell-sized cuts of
the segment) touches, so memory grows with the total length, not with the segments' bounding-box areas. A query
gathers the segments of the cells that the query disc's bounding box touches and measures exact point-to-segment
distances, so results are exact whatever the cell size; the cell size only trades memory for candidates per query.
"""

from __future__ import annotations

from typing import NamedTuple

import numpy as np
from numpy.typing import NDArray

Array = NDArray[np.float64]
IntArray = NDArray[np.int64]

_KEY_STRIDE = np.int64(1 << 31)
_MAX_CELL_INDEX = 1 << 29
"""Cell indices stay well inside the key stride (at 8 m cells: coordinates up to 4.3e9 m)."""


class NearbyPolylines(NamedTuple):
    """Polylines within a radius of a query point, sorted by polyline index.

    Attributes:
        indices: (K,) int64 polyline indices.
        distance_m: (K,) distance from the point to the polyline.
        along_m: (K,) arc length of the closest point along the polyline (first closest segment on ties).
    """

    indices: IntArray
    distance_m: Array
    along_m: Array


class SegmentGrid:
    """Grid index over the segments of many polylines stored flat (CSR).

    Args:
        points: (P, 2) float64, all polylines' points concatenated.
        offsets: (N + 1,) int64, polyline i is ``points[offsets[i]:offsets[i + 1]]`` (at least 2 points each).
        cum_m: (P,) arc length of each point within its polyline.
        cell_size_m: grid cell edge.
    """

    def __init__(self, points: Array, offsets: IntArray, cum_m: Array, cell_size_m: float = 8.0) -> None:
        """Build the index in O(total segments) numpy work."""
        if not cell_size_m > 0:
            raise ValueError(f"SegmentGrid: cell_size_m must be > 0, got {cell_size_m}")
        self.cell_size_m = float(cell_size_m)
        counts = np.diff(offsets)
        if (counts < 2).any():
            raise ValueError("SegmentGrid: every polyline needs at least 2 points")
        # segment j runs from point j to point j + 1, excluding the last point of every polyline
        is_start = np.ones(len(points), dtype=bool)
        is_start[offsets[1:] - 1] = False
        start_idx = np.flatnonzero(is_start)
        self._a = points[start_idx]
        self._v = points[start_idx + 1] - self._a
        self._len2 = np.maximum(np.einsum("ij,ij->i", self._v, self._v), 1e-24)
        self._seg_poly = np.repeat(np.arange(len(counts), dtype=np.int64), counts - 1)
        self._seg_cum = cum_m[start_idx]
        self._n_polylines = len(counts)
        cs = self.cell_size_m
        if len(points) and not np.abs(points).max() <= _MAX_CELL_INDEX * cs:
            raise ValueError(f"SegmentGrid: coordinates beyond +-{_MAX_CELL_INDEX * cs:.3g} m cannot be indexed")
        # Each segment is cut into pieces no longer than a cell, and registered in the cells of each piece's
        # bounding box: memory is linear in the total length / cell size (a long diagonal segment's own bounding
        # box would cover (length / cell)^2 cells).
        seg_len = np.sqrt(np.einsum("ij,ij->i", self._v, self._v))
        pieces = np.maximum(np.ceil(seg_len / cs), 1).astype(np.int64)
        piece_seg = np.repeat(np.arange(len(self._a), dtype=np.int64), pieces)
        k = np.arange(len(piece_seg), dtype=np.int64) - np.repeat(np.cumsum(pieces) - pieces, pieces)
        n = pieces[piece_seg].astype(np.float64)
        p0 = self._a[piece_seg] + (k / n)[:, None] * self._v[piece_seg]
        p1 = self._a[piece_seg] + ((k + 1) / n)[:, None] * self._v[piece_seg]
        lo = np.floor(np.minimum(p0, p1) / cs).astype(np.int64)
        hi = np.floor(np.maximum(p0, p1) / cs).astype(np.int64)
        del p0, p1, k, n
        nx = hi[:, 0] - lo[:, 0] + 1
        ny = hi[:, 1] - lo[:, 1] + 1
        n_cells = nx * ny
        piece_rep = np.repeat(np.arange(len(piece_seg), dtype=np.int64), n_cells)
        seg_rep = piece_seg[piece_rep]
        first = np.repeat(np.cumsum(n_cells) - n_cells, n_cells)
        local = np.arange(len(piece_rep), dtype=np.int64) - first
        ny_rep = ny[piece_rep]
        cx = lo[piece_rep, 0] + local // ny_rep
        cy = lo[piece_rep, 1] + local % ny_rep
        keys = self._key(cx, cy)
        order = np.lexsort((seg_rep, keys))
        keys, seg_rep = keys[order], seg_rep[order]
        distinct = np.ones(len(keys), dtype=bool)  # adjacent pieces of one segment share cells: register once
        distinct[1:] = (keys[1:] != keys[:-1]) | (seg_rep[1:] != seg_rep[:-1])
        keys = keys[distinct]
        self._cell_segments = seg_rep[distinct]
        cell_keys, cell_start = np.unique(keys, return_index=True)
        cell_end = np.append(cell_start[1:], len(keys))[: len(cell_start)]  # no cells: no ends
        self._cell_keys, self._cell_start, self._cell_end = cell_keys, cell_start, cell_end
        self._cell_dict: dict[int, IntArray] | None = None

    @property
    def _cells(self) -> dict[int, IntArray]:
        """Cell key -> its segments, for single-point queries (built on the first: batch queries never need it)."""
        if self._cell_dict is None:
            segs = self._cell_segments
            self._cell_dict = {
                int(k): segs[a:b]
                for k, a, b in zip(
                    self._cell_keys.tolist(), self._cell_start.tolist(), self._cell_end.tolist(), strict=True
                )
            }
        return self._cell_dict

    @staticmethod
    def _key(cx: IntArray, cy: IntArray) -> IntArray:
        return (cx + _KEY_STRIDE // 2) * _KEY_STRIDE + (cy + _KEY_STRIDE // 2)

    @property
    def num_segments(self) -> int:
        """Number of indexed segments."""
        return len(self._a)

    def _candidates(self, x: float, y: float, radius_m: float) -> IntArray:
        cs = self.cell_size_m
        x0, x1 = int(np.floor((x - radius_m) / cs)), int(np.floor((x + radius_m) / cs))
        y0, y1 = int(np.floor((y - radius_m) / cs)), int(np.floor((y + radius_m) / cs))
        half = int(_KEY_STRIDE // 2)
        stride = int(_KEY_STRIDE)
        found = [
            arr
            for cx in range(x0, x1 + 1)
            for cy in range(y0, y1 + 1)
            if (arr := self._cells.get((cx + half) * stride + (cy + half))) is not None
        ]
        if not found:
            return np.zeros(0, dtype=np.int64)
        if len(found) == 1:
            return found[0]
        return np.unique(np.concatenate(found))

    def query(self, x: float, y: float, radius_m: float) -> NearbyPolylines:
        """Polylines whose nearest point is within ``radius_m`` (inclusive) of ``(x, y)``.

        Args:
            x: query x, metres.
            y: query y, metres.
            radius_m: search radius, >= 0.

        Returns:
            :class:`NearbyPolylines`, one entry per polyline, sorted by index.
        """
        if not radius_m >= 0:
            raise ValueError(f"SegmentGrid.query: radius_m must be >= 0, got {radius_m}")
        seg = self._candidates(float(x), float(y), float(radius_m))
        if len(seg) == 0:
            empty = np.zeros(0)
            return NearbyPolylines(np.zeros(0, dtype=np.int64), empty, empty)
        a, v = self._a[seg], self._v[seg]
        dx, dy = x - a[:, 0], y - a[:, 1]
        t = np.minimum(np.maximum((dx * v[:, 0] + dy * v[:, 1]) / self._len2[seg], 0.0), 1.0)
        ex, ey = dx - t * v[:, 0], dy - t * v[:, 1]
        dist = np.sqrt(ex * ex + ey * ey)
        hit = dist <= radius_m
        if not hit.any():
            empty = np.zeros(0)
            return NearbyPolylines(np.zeros(0, dtype=np.int64), empty, empty)
        seg, dist, t = seg[hit], dist[hit], t[hit]
        poly = self._seg_poly[seg]
        # per polyline keep the closest segment; on ties the earliest segment (segments are in path order)
        order = np.lexsort((seg, dist, poly))
        poly, seg, dist, t = poly[order], seg[order], dist[order], t[order]
        first = np.ones(len(poly), dtype=bool)
        first[1:] = poly[1:] != poly[:-1]
        seg, dist, t = seg[first], dist[first], t[first]
        along = self._seg_cum[seg] + t * np.sqrt(self._len2[seg])
        return NearbyPolylines(poly[first], dist, along)

    def query_many(self, xy: Array, radius_m: float) -> tuple[IntArray, NearbyPolylines]:
        """:meth:`query` for many points at once.

        Args:
            xy: (R, 2) query points.
            radius_m: search radius, >= 0.

        Returns:
            ``(point, nearby)``: (K,) int64 query index of each result and the results, sorted by query point,
            then polyline index; each (point, polyline) pair once, as :meth:`query` gives it.
        """
        if not radius_m >= 0:
            raise ValueError(f"SegmentGrid.query_many: radius_m must be >= 0, got {radius_m}")
        pts = np.asarray(xy, dtype=np.float64).reshape(-1, 2)
        empty = (np.zeros(0, dtype=np.int64), NearbyPolylines(np.zeros(0, dtype=np.int64), np.zeros(0), np.zeros(0)))
        if len(pts) == 0 or len(self._cell_keys) == 0:
            return empty
        cs = self.cell_size_m
        lo = np.floor((pts - radius_m) / cs).astype(np.int64)
        hi = np.floor((pts + radius_m) / cs).astype(np.int64)
        nx, ny = hi[:, 0] - lo[:, 0] + 1, hi[:, 1] - lo[:, 1] + 1
        n_cells = nx * ny
        q_rep = np.repeat(np.arange(len(pts), dtype=np.int64), n_cells)
        local = np.arange(len(q_rep), dtype=np.int64) - np.repeat(np.cumsum(n_cells) - n_cells, n_cells)
        keys = self._key(lo[q_rep, 0] + local // ny[q_rep], lo[q_rep, 1] + local % ny[q_rep])
        pos = np.minimum(np.searchsorted(self._cell_keys, keys), len(self._cell_keys) - 1)
        found = self._cell_keys[pos] == keys
        q_rep, pos = q_rep[found], pos[found]
        counts = self._cell_end[pos] - self._cell_start[pos]
        q_seg = np.repeat(q_rep, counts)
        first = np.repeat(self._cell_start[pos] - (np.cumsum(counts) - counts), counts)
        seg = self._cell_segments[first + np.arange(len(q_seg), dtype=np.int64)]
        if len(seg) == 0:
            return empty
        # a segment can sit in several cells of a query; sort + mask is np.unique's result, without its hash
        # table (25x slower on these nearly sorted keys with numpy 2.4)
        pair = np.sort(q_seg * np.int64(len(self._a)) + seg)
        pair = pair[np.concatenate([[True], pair[1:] != pair[:-1]])]
        q_seg, seg = pair // len(self._a), pair % len(self._a)
        a, v = self._a[seg], self._v[seg]
        dx, dy = pts[q_seg, 0] - a[:, 0], pts[q_seg, 1] - a[:, 1]
        t = np.minimum(np.maximum((dx * v[:, 0] + dy * v[:, 1]) / self._len2[seg], 0.0), 1.0)
        ex, ey = dx - t * v[:, 0], dy - t * v[:, 1]
        dist = np.sqrt(ex * ex + ey * ey)
        hit = dist <= radius_m
        q_seg, seg, dist, t = q_seg[hit], seg[hit], dist[hit], t[hit]
        poly = self._seg_poly[seg]
        order = np.lexsort((seg, dist, poly, q_seg))
        q_seg, poly, seg, dist, t = q_seg[order], poly[order], seg[order], dist[order], t[order]
        keep = np.ones(len(poly), dtype=bool)
        keep[1:] = (poly[1:] != poly[:-1]) | (q_seg[1:] != q_seg[:-1])
        seg, dist, t = seg[keep], dist[keep], t[keep]
        along = self._seg_cum[seg] + t * np.sqrt(self._len2[seg])
        return q_seg[keep], NearbyPolylines(poly[keep], dist, along)
