"""nuScenes map expansion ``ped_crossing`` and ``drivable_area`` -> Scene crosswalk and drivable-area polygons.

- **Crosswalks**: one polygon per ``ped_crossing`` record, the exterior of its ``polygon_token``.
- **Drivable area**: every polygon of every ``drivable_area`` record's ``polygon_tokens`` (the only
  multi-polygon layer). Real drivable areas have holes (the non-drivable blocks inside a road network:
  nuScenes-mini's onenorth map has 135), and :class:`~goalnet_data.scene.scene.Scene` polygons are single
  rings, so each hole is joined to its exterior by a two-way bridge (:func:`bridge_holes`): the ring goes out
  to the hole, around it and back the same way. Filled with the even-odd rule (OpenCV ``fillPoly``, which the
  rasters and renders use) the bridges cancel and the ring covers the exterior minus its holes; clipping to a
  window (Sutherland-Hodgman, :mod:`goalnet_data.geometry.polygon`) keeps that property (it keeps every inside
  point's winding number). A drivable-area ring wider or taller than :data:`TILE_M` is cut into pieces no
  larger than that (:func:`tile_ring`, halving with the same clip), once per map: a real map's drivable area is
  a few rings of thousands of vertices covering the whole map, and clipping those for every row cost more than
  the rest of the build; the pieces fill the same area.
- Rings with fewer than 3 nodes (exterior or hole) are dropped; a layer missing from the file means none (the
  lane reader does not need these layers); a polygon token listed twice in the drivable area is taken once.
  A hole reaching outside its exterior's bounding box is dropped with a warning (under the even-odd fill it
  would add area). Dangling polygon or node tokens raise :class:`~goalnet_data.errors.SourceFormatError`
  naming the file, record and field; one polygon's vertices
  are bounded by ``InputLimits.max_polygon_points``, all polygons' together, and the tiled pieces', by
  ``max_map_points`` (node coordinates are checked against ``max_coordinate_m`` when the map's nodes are read).
"""

from __future__ import annotations

import logging
from pathlib import Path
from typing import Any

import numpy as np
from numpy.typing import NDArray

from goalnet_data.errors import InputLimitError, SourceFormatError
from goalnet_data.geometry.polygon import clip_polygon
from goalnet_data.limits import DEFAULT_LIMITS, InputLimits, check_at_most
from goalnet_data.sources.nuscenes.records import RecordReader

Array = NDArray[np.float64]

log = logging.getLogger(__name__)

TILE_M = 128.0
"""Grid cell of :func:`tile_ring` (the map-context window is 56 x 56 m by default)."""


TILE_MIN_VERTICES = 64
"""A piece with at most this many vertices is not cut further (clipping it per row is already cheap)."""

MAX_BRIDGE_WORK = 50_000_000
"""Bound on (exterior vertices searched) x (holes) when choosing bridge ends (a coarser search beyond it)."""


def tile_ring(
    ring: Array, cell_m: float = TILE_M, min_vertices: int = TILE_MIN_VERTICES, max_work: int | None = None
) -> list[Array]:
    """The ring cut into pieces no wider or taller than ``cell_m`` (or of at most ``min_vertices`` vertices).

    Pieces are halved at the middle of their longer side, recursively, with the same clip as the map context;
    each half keeps every inside point's winding number, so the pieces' even-odd fills together cover what the
    ring's fill covers. A ring that needs no cut is returned as it is. Work is about (vertices) x
    log2(extent / cell_m) for real rings, but a ring whose every cut line crosses many of its edges (a zigzag of
    thin strips) keeps that many vertices in both halves: ``max_work`` bounds the vertices of all the halves
    made (intermediate ones included).

    Raises:
        ValueError: the halves made would exceed ``max_work`` vertices.
    """
    out: list[Array] = []
    todo = [ring]
    inf = float("inf")
    work = 0
    while todo:
        piece = todo.pop()
        lo, hi = piece.min(axis=0), piece.max(axis=0)
        size = hi - lo
        if size.max() <= cell_m or len(piece) <= min_vertices:
            out.append(piece)
            continue
        axis = int(np.argmax(size))
        mid = float(lo[axis] + size[axis] / 2)
        if axis == 0:
            halves = ((-inf, mid, -inf, inf), (mid, inf, -inf, inf))
        else:
            halves = ((-inf, inf, -inf, mid), (-inf, inf, mid, inf))
        for box in reversed(halves):
            half = clip_polygon(piece, box)
            work += len(half)
            if max_work is not None and work > max_work:
                raise ValueError(f"tiling makes more than {max_work} vertices")
            if len(half) >= 3:
                todo.append(half)
    return out


def bridge_holes(exterior: Array, holes: list[Array]) -> Array:
    """One ring: ``exterior`` with every hole joined to it by a two-way bridge (see the module docstring).

    Each hole is attached at the exterior vertex nearest its first vertex and entered at its vertex nearest
    that exterior vertex; the ring visits the hole once around and returns along the same bridge. The even-odd
    fill of the result is the exterior minus the holes whatever the bridges cross.
    """
    ext = np.asarray(exterior, dtype=np.float64).reshape(-1, 2)
    attached: dict[int, list[Array]] = {}
    stride = max(1, len(ext) * len(holes) // MAX_BRIDGE_WORK)  # 1 on real maps; any vertex is correct
    candidates = ext[::stride]
    for hole in holes:
        h = np.asarray(hole, dtype=np.float64).reshape(-1, 2)
        if len(h) < 3 or len(ext) == 0:
            continue
        i = stride * int(np.argmin(((candidates - h[0]) ** 2).sum(axis=1)))
        k = int(np.argmin(((h - ext[i]) ** 2).sum(axis=1)))
        attached.setdefault(i, []).append(np.concatenate([np.roll(h, -k, axis=0), h[k : k + 1], ext[i : i + 1]]))
    if not attached:
        return ext
    parts: list[Array] = []
    start = 0
    for i in sorted(attached):
        parts.append(ext[start : i + 1])
        parts.extend(attached[i])
        start = i + 1
    parts.append(ext[start:])
    return np.concatenate(parts)


class _Polygons:
    """Polygon and node lookups of one map file (exterior and holes, coordinates checked)."""

    def __init__(
        self, path: Path, data: dict[str, Any], nodes: dict[str, tuple[float, float]], limits: InputLimits
    ) -> None:
        self.path = str(path)
        self.rd = RecordReader(path)
        self.limits = limits
        self.records: dict[str, tuple[int, dict[str, Any]]] = {}
        for i, rec in enumerate(data.get("polygon") or []):
            r = self.rd.obj(rec, i)
            self.records[self.rd.str_(r, i, "token")] = (i, r)
        self.nodes = nodes
        self.vertices = 0
        self.tiled = 0  # vertices of the drivable-area pieces (and the halves made on the way), all rings
        self.seen: set[str] = set()  # drivable-area polygons already taken (a token listed twice adds nothing)
        self.bad_holes = 0

    def _ring(self, token: str, field: str, node_tokens: list[str]) -> Array:
        pts = []
        for n in node_tokens:
            xy = self.nodes.get(n)
            if xy is None:
                raise SourceFormatError(self.path, token, field, f"dangling node token {n!r}")
            pts.append(xy)
        return np.array(pts, dtype=np.float64).reshape(-1, 2)

    def ring(self, token: str, layer: str, owner: str, *, holes: bool) -> Array | None:
        """The polygon ``token`` as one ring (holes bridged in when ``holes``); None when it has < 3 nodes."""
        found = self.records.get(token)
        if found is None:
            raise SourceFormatError(self.path, owner, f"{layer}.polygon_token", f"dangling token {token!r}")
        i, rec = found
        ext = self._ring(token, "exterior_node_tokens", self.rd.str_list(rec, i, "exterior_node_tokens"))
        if len(ext) < 3:
            return None
        inner: list[Array] = []
        raw_holes = (rec.get("holes") or []) if holes else []
        if not isinstance(raw_holes, list):
            raise SourceFormatError(self.path, token, "holes", "expected a list of {node_tokens: [...]}")
        lo, hi = ext.min(axis=0), ext.max(axis=0)
        for j, h in enumerate(raw_holes):
            nodes = h.get("node_tokens") if isinstance(h, dict) else None
            if not isinstance(nodes, list) or not all(isinstance(n, str) for n in nodes):
                raise SourceFormatError(self.path, token, f"holes[{j}].node_tokens", "expected a list of node tokens")
            hole = self._ring(token, f"holes[{j}].node_tokens", nodes)
            if len(hole) and not ((hole >= lo).all() and (hole <= hi).all()):
                # a hole reaching outside its exterior's box would add area under the even-odd fill: dropped
                self.bad_holes += 1
                log.warning("%s: polygon %s holes[%d] lies outside its exterior: dropped", self.path, token, j)
                continue
            inner.append(hole)
        size = len(ext) + sum(len(h) + 2 for h in inner)  # the bridged ring's size
        check_at_most(size, self.limits.max_polygon_points, self.path, token, layer, "polygon vertices")
        self.vertices += size
        check_at_most(self.vertices, self.limits.max_map_points, self.path, token, layer, "polygon vertices")
        return bridge_holes(ext, inner)

    def tiles(self, token: str, owner: str) -> list[Array]:
        """The drivable-area polygon ``token`` as :func:`tile_ring` pieces; none when taken before or < 3 nodes."""
        if token in self.seen:
            return []
        self.seen.add(token)
        ring = self.ring(token, "drivable_area", owner, holes=True)
        if ring is None:
            return []
        budget = self.limits.max_map_points - self.tiled
        try:
            pieces = tile_ring(ring, max_work=budget)
        except ValueError:
            raise InputLimitError(
                self.path, token, "drivable_area", f"tiling the drivable area makes more than {budget} vertices"
            ) from None
        self.tiled += sum(len(p) for p in pieces)
        return pieces


def _layer(path: Path, data: dict[str, Any], layer: str) -> list[Any]:
    records = data.get(layer)
    if records is None:
        return []
    if not isinstance(records, list):
        raise SourceFormatError(str(path), "-", layer, "expected a JSON list")
    return records


def load_polygons(
    path: Path,
    data: dict[str, Any],
    nodes: dict[str, tuple[float, float]],
    limits: InputLimits = DEFAULT_LIMITS,
) -> tuple[tuple[Array, ...], tuple[Array, ...]]:
    """(crosswalks, drivable areas) of a parsed map expansion file, as world-frame rings (module docstring).

    ``nodes`` are the file's ``node`` records, token -> (x, y), coordinates already checked against the limits.

    Raises:
        SourceFormatError: a malformed record, a dangling polygon or node token.
        InputLimitError: more polygon vertices than ``limits.max_map_points``, a coordinate beyond the limit.
    """
    polys = _Polygons(path, data, nodes, limits)
    rd = polys.rd
    crosswalks: list[Array] = []
    for i, rec in enumerate(_layer(path, data, "ped_crossing")):
        r = rd.obj(rec, i)
        ring = polys.ring(rd.str_(r, i, "polygon_token"), "ped_crossing", rd.str_(r, i, "token"), holes=False)
        if ring is not None:
            crosswalks.append(ring)
    drivable: list[Array] = []
    for i, rec in enumerate(_layer(path, data, "drivable_area")):
        r = rd.obj(rec, i)
        owner = rd.str_(r, i, "token")
        for tok in rd.str_list(r, i, "polygon_tokens"):
            drivable.extend(polys.tiles(tok, owner))
    return tuple(crosswalks), tuple(drivable)
