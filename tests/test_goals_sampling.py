"""The goal-path sampler against main's implementation (tests/goals_reference.py), bit for bit."""

from __future__ import annotations

import itertools

import numpy as np
import pytest
from goals_reference import old_sample_block
from hand_maps import circular_lane, crossover_ladder, fan_out_tree, lane_that_ends, roundabout, star_intersection
from hypothesis import given, settings
from hypothesis import strategies as st

from goalnet_data import goals
from goalnet_data.map import LaneGraph, LaneSpec
from goalnet_data.map.builders import straight


def _sequences(graph: LaneGraph, points: np.ndarray, radius: float) -> tuple[list[list[int]], np.ndarray]:
    walk = goals._Walk(graph.length_m.tolist(), graph.successor_offsets.tolist(), graph.successor_index.tolist())
    seqs: list[list[int]] = []
    starts: list[float] = []
    for xy in points:
        _, near = graph.lanes_within_many(xy[None], radius)
        for lane, along in zip(near.indices.tolist(), near.along_m.tolist(), strict=True):
            found, _ = goals._enumerate_sequences(walk, lane, along, 79.0, 64)
            seqs += found
            starts += [along] * len(found)
    return seqs, np.array(starts)


def _assert_same(graph: LaneGraph, seqs: list[list[int]], start: np.ndarray, spacing: float) -> None:
    for add in (None, True):
        got = goals._sample_block(graph, seqs, start, 80, spacing, add)
        ref = old_sample_block(graph, seqs, start, 80, spacing, add)
        assert got[4] == ref[4]
        for a, b in zip(got[:4], ref[:4], strict=True):
            assert a.dtype == b.dtype and a.shape == b.shape and a.tobytes() == b.tobytes()


MAPS = {
    "ladder": lambda: crossover_ladder(sections=8),
    "roundabout": lambda: roundabout(),
    "fan": lambda: fan_out_tree(depth=4),
    "ends": lambda: lane_that_ends(),  # samples past the map's end: the straight continuation
    "ring": lambda: circular_lane(),
    "star": lambda: star_intersection(4),
    "signed_zero": lambda: [  # -0.0 coordinates, a dead end, duplicate-free but very uneven spacing
        LaneSpec("nz_1", np.array([[-0.0, -20.0], [-5.0, -15.0], [10.0, -10.0]]), successors=["nz_2"]),
        LaneSpec("nz_2", np.array([[10.0, -10.0], [10.0 + 1e-6, -10.0], [90.0, -10.0]])),
        LaneSpec("dead_end", straight([0.0, 50.0], [30.0, 50.0]), successors=[]),
    ],
}


@pytest.mark.parametrize("name", sorted(MAPS))
def test_sampler_equals_mains_on_hand_maps(name: str) -> None:
    graph = LaneGraph.from_specs(MAPS[name]())
    rng = np.random.default_rng(3)
    lo, hi = graph.points.min(axis=0), graph.points.max(axis=0)
    pts = np.concatenate([rng.uniform(lo, hi, size=(12, 2)), graph.points[:: max(1, len(graph.points) // 8)]])
    seqs, start = _sequences(graph, pts, 3.0)
    assert seqs, name
    for spacing in (1.0, 0.37, 7.0):
        _assert_same(graph, seqs, start, spacing)
        _assert_same(graph, seqs[:1], start[:1], spacing)  # one path: its own overshoot decision


@settings(max_examples=40, deadline=None)
@given(st.integers(0, 2**32 - 1), st.integers(2, 12), st.sampled_from([1.0, 1e-3, 250.0]))
def test_sampler_equals_mains_on_random_chains(seed: int, n_lanes: int, scale: float) -> None:
    """Random lane chains with random successors (loops, self-loops, dead ends), uneven point spacing."""
    rng = np.random.default_rng(seed)
    specs = []
    for i in range(n_lanes):
        n = int(rng.integers(2, 9))
        steps = rng.uniform(0.05, 3.0, size=(n - 1, 1)) * np.array([[np.cos(a), np.sin(a)] for a in
                                                                     rng.uniform(-0.6, 0.6, n - 1)])  # fmt: skip
        pts = np.concatenate([rng.uniform(-20, 20, size=(1, 2)), steps]).cumsum(axis=0) * scale
        succ = [f"l{j}" for j in rng.choice(n_lanes, size=int(rng.integers(0, 3)), replace=False).tolist()]
        specs.append(LaneSpec(f"l{i}", pts, successors=succ))
    graph = LaneGraph.from_specs(specs)
    seqs, start = _sequences(graph, graph.points[rng.integers(0, len(graph.points), size=6)], 0.5 * scale)
    if seqs:
        _assert_same(graph, seqs, start, 1.0 * scale)


@pytest.mark.parametrize("name", ["ladder", "fan", "ends", "ring"])
def test_lane_csr_of_kept_paths_matches_their_sequences(name: str) -> None:
    """GoalPaths' lane CSR (gathered with one mask, not per path): each kept path's lanes run from the lane
    under its first point, and its lane starts are the running sums of the lane lengths from -start, bit for bit."""
    from goalnet_data.config import GoalConfig

    graph = LaneGraph.from_specs(MAPS[name]())
    rng = np.random.default_rng(5)
    xy = graph.points[rng.integers(0, len(graph.points), size=10)]
    paths, _ = goals.propose_goals(graph, xy, np.zeros(len(xy)), GoalConfig(max_paths=5))
    assert paths.num_paths and len(paths.lane_index) == len(paths.lane_start_m) == paths.lane_offsets[-1]
    for p in range(paths.num_paths):
        lanes = paths.lanes_of(p)
        starts = paths.lane_start_m[paths.lane_offsets[p] : paths.lane_offsets[p + 1]]
        assert len(lanes) >= 1 and starts[0] <= 0.0
        expect = np.concatenate([[0.0], np.cumsum(graph.length_m[lanes])[:-1]]) - (-starts[0])
        assert expect.tobytes() == starts.tobytes()
        for a, b in itertools.pairwise(lanes.tolist()):  # consecutive lanes are successors
            assert b in graph.successor_index[graph.successor_offsets[a] : graph.successor_offsets[a + 1]]
