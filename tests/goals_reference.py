"""main's goal-sampling array program (``goals._sample_block`` before the per-coordinate gathers), kept verbatim
as the oracle of tests/test_goals_sampling.py."""

from __future__ import annotations

import itertools

import numpy as np
from numpy.typing import NDArray

from goalnet_data.map.lane_graph import LaneGraph

Array = NDArray[np.float64]


def old_sample_block(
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
    first, last = graph.offsets[lane], graph.offsets[lane + 1] - 1
    seg = np.searchsorted(graph.flat_arc_m, graph.lane_base_m[lane] + local, side="right") - 1
    seg = np.clip(seg, first, last - 1)
    for _ in range(2):  # exact rule on local arc length: the last segment with cum_m[seg] <= local
        seg = np.where((seg + 1 < last) & (graph.cum_m[np.minimum(seg + 1, last)] <= local), seg + 1, seg)
        seg = np.where((seg > first) & (graph.cum_m[seg] > local), seg - 1, seg)
    c0, c1 = graph.cum_m[seg], graph.cum_m[seg + 1]
    frac = np.clip((local - c0) / (c1 - c0), 0.0, 1.0)[..., None]
    pts = graph.points[seg] + frac * (graph.points[seg + 1] - graph.points[seg])
    overshot = bool((overshoot > 0).any())
    if overshot or add_overshoot:
        d = graph.points[last] - graph.points[last - 1]
        d /= np.hypot(d[..., 0], d[..., 1])[..., None]
        pts = pts + overshoot[..., None] * d
    valid = along[None, :] <= total[:, None] + 1e-9
    return pts, valid, total, lane_start, overshot
