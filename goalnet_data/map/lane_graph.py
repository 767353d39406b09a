"""The lane graph: lane centerlines with connectivity and a spatial index.

Lanes are stored struct-of-arrays: lane ``i`` has id ``lane_ids[i]``, centerline
``points[offsets[i]:offsets[i + 1]]`` (K_i >= 2 points, float64, no repeated points) with arc lengths
``cum_m[...]`` restarting at 0 on every lane, successors ``successor_index[successor_offsets[i]:...]``.
Predecessors are derived from successors, which are the source of truth.

:meth:`LaneGraph.from_specs` builds a graph from raw lane records and repairs what real maps contain:
repeated points are removed; lanes left with fewer than two points are dropped and their predecessors are
linked to their successors; successor ids that name no lane are dropped. Every repair is counted in
:class:`LaneGraphRepairs`.
"""

from __future__ import annotations

import dataclasses
import enum
from collections.abc import Iterable, Sequence

import numpy as np
from numpy.typing import ArrayLike, NDArray

from goalnet_data.geometry.polyline import remove_repeated_points
from goalnet_data.map.spatial_index import NearbyPolylines, SegmentGrid

Array = NDArray[np.float64]
IntArray = NDArray[np.int64]


class LaneType(enum.Enum):
    """What may drive in a lane. Vehicle goal paths use VEHICLE and BUS lanes."""

    VEHICLE = 0
    BIKE = 1
    BUS = 2


@dataclasses.dataclass(frozen=True)
class LaneSpec:
    """One raw lane record, as a source reader produces it.

    Attributes:
        id: lane id, unique in the map.
        centerline: (K, 2) float64 centerline in the direction of travel.
        successors: ids of the lanes that continue this one (ids naming no lane are tolerated and dropped).
        is_intersection: whether the lane lies in an intersection; None when the source does not say.
        lane_type: what may drive in it.
    """

    id: str
    centerline: NDArray[np.float64]
    successors: tuple[str, ...] = ()
    is_intersection: bool | None = None
    lane_type: LaneType = LaneType.VEHICLE

    def __post_init__(self) -> None:
        """Coerce the centerline to (K, 2) float64 and check it."""
        c = np.asarray(self.centerline, dtype=np.float64)
        if c.ndim != 2 or c.shape[1] != 2:
            raise ValueError(f"lane {self.id!r}: centerline must have shape (K, 2), got {c.shape}")
        if not np.isfinite(c).all():
            raise ValueError(f"lane {self.id!r}: centerline contains non-finite coordinates")
        object.__setattr__(self, "centerline", c)
        object.__setattr__(self, "successors", tuple(self.successors))


@dataclasses.dataclass(frozen=True)
class LaneGraphRepairs:
    """What :meth:`LaneGraph.from_specs` repaired.

    Attributes:
        dropped_lanes: ids of lanes with fewer than two distinct centerline points (bridged over).
        repeated_points_removed: number of repeated centerline points removed.
        unknown_successors: number of successor references naming no lane.
    """

    dropped_lanes: tuple[str, ...] = ()
    repeated_points_removed: int = 0
    unknown_successors: int = 0


class LaneGraph:
    """Lanes, their connectivity and a spatial index. Immutable after construction.

    Use :meth:`from_specs` to build one. Attributes (all read-only by convention):

    - ``lane_ids``: tuple of N ids; ``index_of[id]`` gives the index.
    - ``points`` (P, 2), ``offsets`` (N + 1,), ``cum_m`` (P,): centerlines, flat.
    - ``length_m`` (N,): centerline lengths.
    - ``successor_offsets`` / ``successor_index`` and ``predecessor_offsets`` / ``predecessor_index``: CSR.
    - ``is_intersection`` (N,) bool (False where unknown) and ``intersection_known`` (N,) bool.
    - ``lane_type`` (N,) int8, :class:`LaneType` values.
    - ``repairs``: :class:`LaneGraphRepairs`.
    """

    def __init__(
        self,
        lane_ids: Sequence[str],
        centerlines: Sequence[Array],
        successors: Sequence[Sequence[int]],
        is_intersection: ArrayLike,
        intersection_known: ArrayLike,
        lane_type: ArrayLike,
        repairs: LaneGraphRepairs | None = None,
        index_cell_size_m: float = 8.0,
    ) -> None:
        """Build from clean arrays (every centerline >= 2 points, no repeats); prefer :meth:`from_specs`."""
        n = len(lane_ids)
        if not (len(centerlines) == len(successors) == n):
            raise ValueError("LaneGraph: lane_ids, centerlines and successors must have equal lengths")
        self.lane_ids: tuple[str, ...] = tuple(lane_ids)
        self.index_of: dict[str, int] = {lid: i for i, lid in enumerate(self.lane_ids)}
        if len(self.index_of) != n:
            raise ValueError("LaneGraph: lane ids must be unique")
        counts = np.array([len(c) for c in centerlines], dtype=np.int64)
        if (counts < 2).any():
            bad = self.lane_ids[int(np.argmax(counts < 2))]
            raise ValueError(f"LaneGraph: lane {bad!r} has fewer than 2 centerline points")
        self.offsets: IntArray = np.concatenate([[0], np.cumsum(counts)]).astype(np.int64)
        self.points: Array = (
            np.concatenate([np.asarray(c, dtype=np.float64) for c in centerlines]) if n else np.zeros((0, 2))
        )
        # arc length restarts at each lane, computed per lane so that it depends on the lane alone
        self.cum_m: Array = (
            np.concatenate([np.concatenate([[0.0], np.cumsum(np.hypot(*np.diff(c, axis=0).T))]) for c in centerlines])
            if n
            else np.zeros(0)
        )
        self.length_m: Array = self.cum_m[self.offsets[1:] - 1] if n else np.zeros(0)
        # flat_arc_m: one increasing coordinate over all lanes (lane i starts at lane_base_m[i]; lanes are
        # 1 m apart), so one np.interp samples any lane at any arc length: interp(base + s, flat_arc_m, x).
        self.lane_base_m: Array = np.concatenate([[0.0], np.cumsum(self.length_m + 1.0)[:-1]]) if n else np.zeros(0)
        self.flat_arc_m: Array = self.cum_m + np.repeat(self.lane_base_m, counts) if n else np.zeros(0)
        succ_lists = [sorted(set(int(s) for s in ss)) for ss in successors]
        for i, ss in enumerate(succ_lists):
            if any(s < 0 or s >= n for s in ss):
                raise ValueError(f"LaneGraph: lane {self.lane_ids[i]!r} has a successor index out of range")
        self.successor_offsets, self.successor_index = _csr(succ_lists)
        preds: list[list[int]] = [[] for _ in range(n)]
        for i, ss in enumerate(succ_lists):
            for s in ss:
                preds[s].append(i)
        self.predecessor_offsets, self.predecessor_index = _csr(preds)
        self.is_intersection = np.asarray(is_intersection, dtype=bool).reshape(n)
        self.intersection_known = np.asarray(intersection_known, dtype=bool).reshape(n)
        self.lane_type = np.asarray(lane_type, dtype=np.int8).reshape(n)
        self.repairs = repairs or LaneGraphRepairs()
        self._grid = SegmentGrid(self.points, self.offsets, self.cum_m, index_cell_size_m)
        # lane-level bounding boxes (N, 4) [xmin, ymin, xmax, ymax] for coarse filters
        if n:
            self.bbox: Array = np.stack(
                [
                    np.minimum.reduceat(self.points[:, 0], self.offsets[:-1]),
                    np.minimum.reduceat(self.points[:, 1], self.offsets[:-1]),
                    np.maximum.reduceat(self.points[:, 0], self.offsets[:-1]),
                    np.maximum.reduceat(self.points[:, 1], self.offsets[:-1]),
                ],
                axis=-1,
            )
        else:
            self.bbox = np.zeros((0, 4))

    @classmethod
    def from_specs(cls, specs: Iterable[LaneSpec], index_cell_size_m: float = 8.0) -> LaneGraph:
        """Build a graph from raw lane records, repairing what real maps contain (see module docstring).

        Raises:
            ValueError: duplicate lane ids.
        """
        specs = list(specs)
        ids = [s.id for s in specs]
        if len(set(ids)) != len(ids):
            seen: set[str] = set()
            dup = next(i for i in ids if i in seen or seen.add(i))  # type: ignore[func-returns-value]
            raise ValueError(f"LaneGraph: duplicate lane id {dup!r}")
        known = set(ids)
        unknown = 0
        succ: dict[str, list[str]] = {}
        for s in specs:
            kept = [x for x in s.successors if x in known]
            unknown += len(s.successors) - len(kept)
            succ[s.id] = kept
        cleaned: dict[str, Array] = {}
        removed = 0
        for s in specs:
            c = remove_repeated_points(s.centerline)
            removed += len(s.centerline) - len(c)
            cleaned[s.id] = c
        dropped = [s.id for s in specs if len(cleaned[s.id]) < 2]
        if dropped:
            succ = _bridge(ids, succ, set(dropped))
        kept_specs = [s for s in specs if len(cleaned[s.id]) >= 2]
        index = {s.id: i for i, s in enumerate(kept_specs)}
        return cls(
            lane_ids=[s.id for s in kept_specs],
            centerlines=[cleaned[s.id] for s in kept_specs],
            successors=[[index[x] for x in succ[s.id] if x in index] for s in kept_specs],
            is_intersection=[bool(s.is_intersection) for s in kept_specs],
            intersection_known=[s.is_intersection is not None for s in kept_specs],
            lane_type=[s.lane_type.value for s in kept_specs],
            repairs=LaneGraphRepairs(tuple(dropped), removed, unknown),
            index_cell_size_m=index_cell_size_m,
        )

    def __len__(self) -> int:
        """Number of lanes."""
        return len(self.lane_ids)

    def centerline(self, i: int) -> Array:
        """(K, 2) centerline of lane ``i`` (a read-only view)."""
        view = self.points[self.offsets[i] : self.offsets[i + 1]]
        view.flags.writeable = False
        return view

    def successors(self, i: int) -> IntArray:
        """Successor lane indices of lane ``i``, ascending."""
        return self.successor_index[self.successor_offsets[i] : self.successor_offsets[i + 1]]

    def predecessors(self, i: int) -> IntArray:
        """Predecessor lane indices of lane ``i``, ascending."""
        return self.predecessor_index[self.predecessor_offsets[i] : self.predecessor_offsets[i + 1]]

    def lanes_within(self, x: float, y: float, radius_m: float) -> NearbyPolylines:
        """Lanes whose centerline passes within ``radius_m`` (inclusive) of ``(x, y)``.

        Returns:
            :class:`NearbyPolylines` sorted by lane index, with the distance and the arc length of the
            closest centerline point of each lane.
        """
        return self._grid.query(x, y, radius_m)

    def lanes_within_many(self, xy: ArrayLike, radius_m: float) -> tuple[IntArray, NearbyPolylines]:
        """:meth:`lanes_within` for (R, 2) points at once: ``(query index (K,), results)``, sorted by query."""
        return self._grid.query_many(np.asarray(xy, dtype=np.float64), radius_m)

    def heading_at(self, i: int, along_m: float) -> float:
        """Direction of lane ``i``'s centerline (rad) at arc length ``along_m`` (clamped to the lane)."""
        lo, hi = int(self.offsets[i]), int(self.offsets[i + 1])
        k = int(np.searchsorted(self.cum_m[lo:hi], along_m, side="right")) - 1
        k = min(max(k, 0), hi - lo - 2)
        d = self.points[lo + k + 1] - self.points[lo + k]
        return float(np.arctan2(d[1], d[0]))


def _bridge(ids: Sequence[str], succ: dict[str, list[str]], drop: set[str]) -> dict[str, list[str]]:
    """Successors with the dropped lanes bridged over.

    A kept lane's successors become the kept lanes reachable from it through dropped lanes only (never itself
    through a dropped lane; a direct self-successor stays).

    Iterative, no recursion: the dropped subgraph's strongly connected components (Tarjan, explicit stack) are
    visited in reverse topological order, so each component's reachable kept set is built once from its
    members' kept successors and the sets of the components it leads to. O(lanes + links + output).
    """
    reach: dict[str, frozenset[str]] = {}  # dropped lane -> kept lanes reachable through dropped lanes
    index: dict[str, int] = {}
    low: dict[str, int] = {}
    on_stack: set[str] = set()
    stack: list[str] = []
    for root in (d for d in ids if d in drop):
        if root in index:
            continue
        work: list[tuple[str, int]] = [(root, 0)]
        index[root] = low[root] = len(index)
        stack.append(root)
        on_stack.add(root)
        while work:
            node, k = work[-1]
            nexts = succ[node]
            while k < len(nexts) and (nexts[k] not in drop or nexts[k] in index):
                nxt = nexts[k]
                if nxt in on_stack:
                    low[node] = min(low[node], index[nxt])
                k += 1
            if k < len(nexts):  # descend into an unvisited dropped successor
                work[-1] = (node, k + 1)
                nxt = nexts[k]
                index[nxt] = low[nxt] = len(index)
                stack.append(nxt)
                on_stack.add(nxt)
                work.append((nxt, 0))
                continue
            work.pop()
            if work:
                parent = work[-1][0]
                low[parent] = min(low[parent], low[node])
            if low[node] == index[node]:  # node roots a component: pop it, its successors are all done
                members: list[str] = []
                while True:
                    m = stack.pop()
                    on_stack.discard(m)
                    members.append(m)
                    if m == node:
                        break
                member_set = set(members)
                out: set[str] = set()
                for m in members:
                    for nxt in succ[m]:
                        if nxt not in drop:
                            out.add(nxt)
                        elif nxt not in member_set:
                            out |= reach[nxt]
                frozen = frozenset(out)
                for m in members:
                    reach[m] = frozen
    bridged = dict(succ)
    for lid in ids:
        if lid in drop:
            continue
        new: list[str] = []
        for nxt in succ[lid]:
            if nxt in drop:
                new.extend(sorted(reach[nxt] - {lid}))
            else:
                new.append(nxt)
        bridged[lid] = list(dict.fromkeys(new))
    return bridged


def _csr(lists: Sequence[Sequence[int]]) -> tuple[IntArray, IntArray]:
    counts = np.array([len(x) for x in lists], dtype=np.int64)
    offsets = np.concatenate([[0], np.cumsum(counts)]).astype(np.int64)
    flat = np.array([v for x in lists for v in x], dtype=np.int64)
    return offsets, flat
