"""Goal proposal (Sec. 3.1, App. A.2): lane-following goal paths for each actor.

For an actor with box centroid p:

1. Starting lanes are the lanes of an allowed type (``GoalConfig.lane_types``) whose centerline passes within
   r of p (``search_radius_m``; optional heading filter, off by default as in the paper).
2. Each path starts at p's projection onto its starting lane (the closest centerline point) and follows
   successors depth-first until it covers ``(num_points - 1) * spacing`` metres, the along-track of its last
   sample (79 m for d = 80 m at 1 m). Every root-to-leaf lane sequence is one goal path (the paper's "all paths
   from any root to a leaf" within d). The walk goes by distance, not by lane visits: a lane appears again when
   the road leads back to it (a ring, a lane that is its own successor), and the distance bound ends every walk.
3. A sequence ends early only at a lane with no successors (the map's end). Such a path keeps its true length;
   samples past it are marked invalid (and extrapolated straight, so arrays stay finite).
4. Paths with fewer than two valid samples are dropped, exact duplicates (same samples) are removed, the
   rest are put in a canonical geometric order (so renaming or reordering lanes changes nothing) and capped at
   ``max_paths`` per actor. An actor whose paths were cut (the cap, the enumeration limit of
   ``_ENUMERATION_FACTOR * max_paths`` leaves, or the walk bounds against degenerate maps) is flagged in
   ``GoalPaths.capped`` and counted in ``GoalStats.truncated_actors``.

Zero goals is a valid outcome. Samples lie at along-track ``j * spacing``, j = 0 .. num_points - 1.
"""

from __future__ import annotations

import dataclasses
import itertools
from typing import NamedTuple

import numpy as np
from numpy.typing import ArrayLike, NDArray

from goalnet_data.config import GoalConfig
from goalnet_data.geometry.transforms import wrap_angle
from goalnet_data.map.lane_graph import LaneGraph

Array = NDArray[np.float64]
IntArray = NDArray[np.int64]

_ENUMERATION_FACTOR = 4
"""DFS enumerates up to this many times ``max_paths`` leaves before the canonical order and the cap."""

_NODE_BUDGET_FACTOR = 16
"""A walk from one starting lane visits at most this many times its leaf limit of lane nodes (bounds the work
on adversarial graphs, e.g. dense ladders of very short lanes)."""

_MAX_PATH_LANES = 256
"""A path following more lanes than this ends there (lanes averaging under 31 cm over 80 m: degenerate maps,
e.g. a micrometre lane that is its own successor); its actor is flagged capped."""


@dataclasses.dataclass(frozen=True)
class GoalPaths:
    """Goal paths of A actors, flattened to P paths sorted by actor.

    Attributes:
        points: (P, L, 2) float64 world points, point j at along-track j * spacing.
        valid: (P, L) bool, a prefix of at least 2 points.
        length_m: (P,) true path length from its start (may exceed the last valid sample by < spacing).
        actor: (P,) int64, index of the actor (0..A-1) the path belongs to, ascending.
        path_offsets: (A + 1,) int64, actor a owns paths ``path_offsets[a]:path_offsets[a + 1]``.
        lane_offsets: (P + 1,) int64 CSR into ``lane_index`` / ``lane_start_m``.
        lane_index: (sum K_p,) int64 lane indices (into the LaneGraph) of each path, in order.
        lane_start_m: (sum K_p,) along-track where each lane begins on the path (< 0 for the first lane).
        spacing_m: along-track distance between consecutive points.
        capped: (A,) bool, the actor's paths were cut by ``GoalConfig.max_paths`` or a walk bound (some of its
            root-to-leaf paths are missing).
    """

    points: Array
    valid: NDArray[np.bool_]
    length_m: Array
    actor: IntArray
    path_offsets: IntArray
    lane_offsets: IntArray
    lane_index: IntArray
    lane_start_m: Array
    spacing_m: float
    capped: NDArray[np.bool_]

    @property
    def num_paths(self) -> int:
        """P."""
        return len(self.actor)

    def counts(self) -> IntArray:
        """(A,) goal paths per actor."""
        out: IntArray = np.diff(self.path_offsets)
        return out

    def lanes_of(self, path: int) -> IntArray:
        """Lane indices of path ``path``, in driving order."""
        return self.lane_index[self.lane_offsets[path] : self.lane_offsets[path + 1]]

    def lane_ids_of(self, path: int, graph: LaneGraph) -> list[str]:
        """Lane ids of path ``path``, in driving order."""
        return [graph.lane_ids[int(i)] for i in self.lanes_of(path)]


@dataclasses.dataclass
class GoalStats:
    """Counters over one or more :func:`propose_goals` calls (mutable, additive)."""

    actors: int = 0
    paths: int = 0
    zero_goal_actors: int = 0
    truncated_actors: int = 0
    cycle_stops: int = 0  # kept for the manifest's counters: walks follow loops by distance, so always 0
    duplicates_removed: int = 0
    short_paths_dropped: int = 0

    def add(self, other: GoalStats) -> None:
        """Accumulate ``other`` into this."""
        for f in dataclasses.fields(self):
            setattr(self, f.name, getattr(self, f.name) + getattr(other, f.name))


class _Walk(NamedTuple):
    """The lane graph's lengths and successor CSR as Python lists (fast scalar access in the walk)."""

    length: list[float]
    succ_off: list[int]
    succ_idx: list[int]


def _enumerate_sequences(
    walk: _Walk, start: int, start_along_m: float, need_m: float, limit: int
) -> tuple[list[list[int]], bool]:
    """Root-to-leaf lane sequences from ``start`` covering ``need_m`` metres, depth first, walked by distance.

    A successor is followed even when it is already on the sequence (rings, a lane that is its own successor):
    the distance bound ends every walk. Iterative, with parent pointers (no per-node copies of the sequence).

    Returns:
        ``(sequences, capped)``: at most ``limit`` sequences in depth-first order (first successor first);
        ``capped`` when the walk was cut short by ``limit``, the node budget or the lane bound.
    """
    length, succ_off, succ_idx = walk
    node_lane: list[int] = [start]
    node_parent: list[int] = [-1]
    node_depth: list[int] = [1]
    budget = _NODE_BUDGET_FACTOR * limit + _MAX_PATH_LANES
    out_leaves: list[int] = []
    capped = False
    stack: list[tuple[int, float]] = [(0, length[start] - start_along_m)]
    while stack:
        if len(out_leaves) >= limit:
            capped = True
            break
        node, covered = stack.pop()
        lane = node_lane[node]
        lo, hi = succ_off[lane], succ_off[lane + 1]
        if covered >= need_m or lo == hi:
            out_leaves.append(node)
            continue
        depth = node_depth[node]
        if depth >= _MAX_PATH_LANES or len(node_lane) + (hi - lo) > budget:
            out_leaves.append(node)  # ends short of d: kept with its true length, the actor is flagged
            capped = True
            continue
        for s in reversed(succ_idx[lo:hi]):  # reversed so that the first successor is explored first
            stack.append((len(node_lane), covered + length[s]))
            node_lane.append(s)
            node_parent.append(node)
            node_depth.append(depth + 1)
    out: list[list[int]] = []
    for leaf in out_leaves:
        seq: list[int] = []
        n = leaf
        while n >= 0:
            seq.append(node_lane[n])
            n = node_parent[n]
        seq.reverse()
        out.append(seq)
    return out, capped


_SAMPLE_BLOCK = 1024
"""Paths sampled together in :func:`_sample`: every (paths, points) temporary of a block stays cache-sized
(a whole ladder batch is 10k paths; its fresh temporaries cost more in page faults than in arithmetic)."""


def _sample(
    graph: LaneGraph, seqs: list[list[int]], start_along: Array, num_points: int, spacing_m: float
) -> tuple[Array, NDArray[np.bool_], Array, Array]:
    """Sample every sequence at along-track j * spacing; returns points, valid, length, lane starts (padded).

    Row by row the same operations as one call over all sequences (each row depends only on its own sequence),
    a block of :data:`_SAMPLE_BLOCK` rows at a time. ``lane_start[p, k]`` is defined for k < len(seqs[p]).
    """
    n_paths = len(seqs)
    if n_paths <= _SAMPLE_BLOCK:
        return _sample_block(graph, seqs, start_along, num_points, spacing_m, None)[:4]
    pts = np.empty((n_paths, num_points, 2))
    valid = np.empty((n_paths, num_points), dtype=bool)
    total = np.empty(n_paths)
    lane_start = np.zeros((n_paths, max(len(q) for q in seqs)))
    blocks = [(lo, min(n_paths, lo + _SAMPLE_BLOCK)) for lo in range(0, n_paths, _SAMPLE_BLOCK)]
    plain: list[tuple[int, int]] = []
    for lo, hi in blocks:
        *out, overshoot = _sample_block(graph, seqs[lo:hi], start_along[lo:hi], num_points, spacing_m, None)
        pts[lo:hi], valid[lo:hi], total[lo:hi] = out[:3]
        lane_start[lo:hi, : out[3].shape[1]] = out[3]
        if not overshoot:
            plain.append((lo, hi))
    if len(plain) < len(blocks):  # one call adds the (zero) overshoot everywhere once any point has one: the
        for lo, hi in plain:  # sign of a -0.0 coordinate may change with it, so do exactly that
            pts[lo:hi] = _sample_block(graph, seqs[lo:hi], start_along[lo:hi], num_points, spacing_m, True)[0]
    return pts, valid, total, lane_start


def _sample_block(
    graph: LaneGraph,
    seqs: list[list[int]],
    start_along: Array,
    num_points: int,
    spacing_m: float,
    add_overshoot: bool | None,
) -> tuple[Array, NDArray[np.bool_], Array, Array, bool]:
    """:func:`_sample` of a few sequences in one array program; also whether a sample overshot its path's end.

    ``add_overshoot``: None adds the straight continuation past a path's end where a sample overshoots; True
    adds it (zero where nothing overshoots) even when none does.
    """
    n_paths = len(seqs)
    k_max = max(len(s) for s in seqs)
    n_lanes = np.array([len(s) for s in seqs], dtype=np.int64)
    flat_lanes = np.fromiter(itertools.chain.from_iterable(seqs), dtype=np.int64, count=int(n_lanes.sum()))
    used = np.arange(k_max)[None, :] < n_lanes[:, None]
    seq_pad = np.zeros((n_paths, k_max), dtype=np.int64)
    lane_len = np.zeros((n_paths, k_max))
    seq_pad[used] = flat_lanes  # row-major: each row's lanes in order
    lane_len[used] = graph.length_m[flat_lanes]
    # lane_start[p, k]: along-track on path p where its k-th lane begins
    lane_start = np.concatenate([np.zeros((n_paths, 1)), np.cumsum(lane_len, axis=1)[:, :-1]], axis=1)
    lane_start -= start_along[:, None]
    total = np.where(used, lane_start + lane_len, -np.inf).max(axis=1)  # (P,)
    along = spacing_m * np.arange(num_points, dtype=np.float64)  # (L,)
    # k[p, j] = (number of used lane starts <= along[j]) - 1, without a (P, L, K) comparison: a start s is
    # <= along[j] exactly for j >= searchsorted(along, s, "left"), so count those first indices and accumulate
    first_j = np.searchsorted(along, lane_start[used], side="left")  # (sum K,)
    flat = np.nonzero(used)[0] * (num_points + 1) + first_j
    hist = np.bincount(flat, minlength=n_paths * (num_points + 1)).reshape(n_paths, num_points + 1)
    k = np.cumsum(hist[:, :num_points], axis=1) - 1  # (P, L)
    k = np.clip(k, 0, n_lanes[:, None] - 1)
    lane = np.take_along_axis(seq_pad, k, axis=1)
    local = along[None, :] - np.take_along_axis(lane_start, k, axis=1)
    lane_length = graph.length_m[lane]
    overshoot = np.maximum(local - lane_length, 0.0)
    local = np.clip(local, 0.0, lane_length)
    # segment lookup on the flat arc coordinate, interpolation in the lane's own arc length: the result
    # depends only on the lane's points, never on where the lane sits in the graph (order-invariant, exact)
    first, last = np.take(graph.offsets[:-1], lane), np.take(graph.offsets[1:] - 1, lane)
    seg = np.searchsorted(graph.flat_arc_m, np.take(graph.lane_base_m, lane) + local, side="right") - 1
    seg = np.clip(seg, first, last - 1)
    for _ in range(2):  # exact rule on local arc length: the last segment with cum_m[seg] <= local
        up = (seg + 1 < last) & (np.take(graph.cum_m, np.minimum(seg + 1, last)) <= local)
        seg = np.where(up, seg + 1, seg)
        down = (seg > first) & (np.take(graph.cum_m, seg) > local)
        seg = np.where(down, seg - 1, seg)
        if not (up.any() or down.any()):  # nothing moved: another pass computes the same (the usual case)
            break
    c0, c1 = np.take(graph.cum_m, seg), np.take(graph.cum_m, seg + 1)
    frac = np.clip((local - c0) / (c1 - c0), 0.0, 1.0)
    # p0 + frac * (p1 - p0) per coordinate, gathered from contiguous coordinate columns (the same operations)
    pts = np.empty(lane.shape + (2,))
    for c in range(2):
        col = np.ascontiguousarray(graph.points[:, c])
        p0 = np.take(col, seg)
        pts[..., c] = p0 + frac * (np.take(col, seg + 1) - p0)
    overshot = bool((overshoot > 0).any())
    if overshot or add_overshoot:  # each lane's end direction once (the same values as per sample)
        ends = graph.offsets[1:] - 1
        d = graph.points[ends] - graph.points[ends - 1]
        d /= np.hypot(d[..., 0], d[..., 1])[..., None]
        for c in range(2):
            pts[..., c] = pts[..., c] + overshoot * np.take(np.ascontiguousarray(d[:, c]), lane)
    valid = along[None, :] <= total[:, None] + 1e-9
    return pts, valid, total, lane_start, overshot


def propose_goals(
    graph: LaneGraph, centroids: ArrayLike, yaws: ArrayLike, config: GoalConfig | None = None
) -> tuple[GoalPaths, GoalStats]:
    """Goal paths for A actors.

    Args:
        graph: the lane graph.
        centroids: (A, 2) box centroids, world frame.
        yaws: (A,) headings (used only by the optional heading filter).
        config: goal parameters; defaults to the paper's.

    Returns:
        ``(paths, stats)``.
    """
    cfg = config or GoalConfig()
    xy = np.asarray(centroids, dtype=np.float64).reshape(-1, 2)
    yaw = np.asarray(yaws, dtype=np.float64).reshape(-1)
    if len(yaw) != len(xy):
        raise ValueError(f"propose_goals: {len(xy)} centroids but {len(yaw)} yaws")
    if not (np.isfinite(xy).all() and np.isfinite(yaw).all()):
        raise ValueError("propose_goals: centroids and yaws must be finite")
    n_points = cfg.num_points
    need = (n_points - 1) * cfg.point_spacing_m
    allowed = np.isin(graph.lane_type, [t.value for t in cfg.lane_types])
    limit = _ENUMERATION_FACTOR * cfg.max_paths
    stats = GoalStats(actors=len(xy))
    walk_capped = np.zeros(len(xy), dtype=bool)
    walk = _Walk(graph.length_m.tolist(), graph.successor_offsets.tolist(), graph.successor_index.tolist())
    per_actor_seqs: list[list[list[int]]] = []
    per_actor_start: list[list[float]] = []
    query, near_all = graph.lanes_within_many(xy, cfg.search_radius_m)
    bounds = np.searchsorted(query, np.arange(len(xy) + 1))
    lanes_all, along_all = near_all.indices.tolist(), near_all.along_m.tolist()
    for a in range(len(xy)):
        seqs: list[list[int]] = []
        starts: list[float] = []
        lo, hi = int(bounds[a]), int(bounds[a + 1])
        for lane, along in zip(lanes_all[lo:hi], along_all[lo:hi], strict=True):
            if not allowed[lane]:
                continue
            if cfg.heading_filter_rad is not None:
                diff = abs(float(wrap_angle(graph.heading_at(lane, along) - yaw[a])))
                if diff > cfg.heading_filter_rad:
                    continue
            if len(seqs) >= limit:  # another starting lane, but no room left for its paths
                walk_capped[a] = True
                break
            found, cut = _enumerate_sequences(walk, lane, along, need, limit - len(seqs))
            seqs.extend(found)
            starts.extend([along] * len(found))
            walk_capped[a] |= cut
        per_actor_seqs.append(seqs)
        per_actor_start.append(starts)
    all_seqs = [s for seqs in per_actor_seqs for s in seqs]
    owner = np.repeat(np.arange(len(xy), dtype=np.int64), [len(s) for s in per_actor_seqs])
    if all_seqs:
        start_along = np.array([v for st in per_actor_start for v in st])
        pts, valid, total, lane_start = _sample(graph, all_seqs, start_along, n_points, cfg.point_spacing_m)
    else:
        pts = np.zeros((0, n_points, 2))
        valid = np.zeros((0, n_points), dtype=bool)
        total = np.zeros(0)
        lane_start = np.zeros((0, 1))
    # drop paths with < 2 valid samples, put each actor's paths in canonical order, drop duplicates, cap
    n_valid = valid.sum(axis=1)
    good = n_valid >= 2
    stats.short_paths_dropped += int((~good).sum())
    order = _canonical_order(pts, n_valid, owner)
    order = order[good[order]]
    keep: list[int] = []
    counts = np.zeros(len(xy), dtype=np.int64)
    capped = np.zeros(len(xy), dtype=bool)
    seen: set[bytes] = set()
    prev_owner = -1
    for r in order.tolist():
        a = int(owner[r])
        if a != prev_owner:
            seen.clear()
            prev_owner = a
        key = pts[r, : n_valid[r]].tobytes()
        if key in seen:
            stats.duplicates_removed += 1
            continue
        seen.add(key)
        if counts[a] >= cfg.max_paths:
            capped[a] = True
            continue
        counts[a] += 1
        keep.append(r)
    capped |= walk_capped
    stats.truncated_actors += int(capped.sum())
    stats.paths = len(keep)
    stats.zero_goal_actors = int((counts == 0).sum())
    keep_idx = np.array(keep, dtype=np.int64)
    lane_counts = np.array([len(all_seqs[r]) for r in keep], dtype=np.int64)
    lane_offsets = np.concatenate([[0], np.cumsum(lane_counts)]).astype(np.int64)
    n_lanes = int(lane_counts.sum())
    lane_index = np.fromiter(itertools.chain.from_iterable(all_seqs[r] for r in keep), dtype=np.int64, count=n_lanes)
    # each kept path's lane starts, row-major: the concatenation of the rows' used prefixes
    used = np.arange(lane_start.shape[1])[None, :] < lane_counts[:, None]
    lane_start_flat = lane_start[keep_idx][used] if keep else np.zeros(0)
    paths = GoalPaths(
        points=pts[keep_idx] if len(keep_idx) else np.zeros((0, n_points, 2)),
        valid=valid[keep_idx] if len(keep_idx) else np.zeros((0, n_points), dtype=bool),
        length_m=total[keep_idx] if len(keep_idx) else np.zeros(0),
        actor=np.repeat(np.arange(len(xy), dtype=np.int64), counts),
        path_offsets=np.concatenate([[0], np.cumsum(counts)]).astype(np.int64),
        lane_offsets=lane_offsets,
        lane_index=lane_index,
        lane_start_m=lane_start_flat,
        spacing_m=cfg.point_spacing_m,
        capped=capped,
    )
    return paths, stats


def _canonical_order(pts: Array, n_valid: IntArray, owner: IntArray) -> IntArray:
    """Row order: by actor, then by geometry alone (last valid point, middle point, second point; y before x)."""
    if len(owner) == 0:
        return np.zeros(0, dtype=np.int64)
    rows = np.arange(len(owner))
    last = np.maximum(n_valid - 1, 0)
    end = pts[rows, last]
    mid = pts[rows, last // 2]
    second = pts[:, 1]
    keys = np.round(np.stack([second[:, 0], second[:, 1], mid[:, 0], mid[:, 1], end[:, 0], end[:, 1]]), 6)
    out: IntArray = np.lexsort(tuple(keys) + (owner,))
    return out
