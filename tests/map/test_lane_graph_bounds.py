"""Lane graphs from hostile maps: bridging over dropped lanes without recursion, and a spatial index whose memory
grows with lane length, not with the area of a segment's bounding box."""

from __future__ import annotations

import random
import time
import tracemalloc

import numpy as np
import pytest

from goalnet_data.map import LaneGraph, LaneSpec
from goalnet_data.map.spatial_index import SegmentGrid


def _bridge_oracle(specs: list[LaneSpec], dropped: set[str]) -> dict[str, set[str]]:
    """The old rule, as an obvious recursive search: kept lanes reached through dropped lanes only."""
    succ = {s.id: list(s.successors) for s in specs}

    def resolve(lane: str, seen: frozenset[str]) -> list[str]:
        if lane not in dropped:
            return [lane]
        out: list[str] = []
        for nxt in succ[lane]:
            if nxt not in seen:
                out.extend(resolve(nxt, seen | {nxt}))
        return out

    result = {}
    for s in specs:
        if s.id in dropped:
            continue
        new: list[str] = []
        for nxt in succ[s.id]:
            new.extend(resolve(nxt, frozenset({s.id, nxt})))
        result[s.id] = set(new)
    return result


def _line(x: float, length: float) -> np.ndarray:
    return np.array([[x, 0.0], [x, length]])


@pytest.mark.parametrize("seed", range(40))
def test_bridging_matches_the_recursive_rule_on_random_graphs(seed: int) -> None:
    rng = random.Random(seed)
    n = rng.randint(2, 12)
    ids = [f"l{i}" for i in range(n)]
    dropped = {i for i in ids if rng.random() < 0.5}
    specs = [
        LaneSpec(
            lid,
            _line(float(k), 0.0 if lid in dropped else 5.0),
            tuple(rng.sample(ids, rng.randint(0, 3))),
        )
        for k, lid in enumerate(ids)
    ]
    graph = LaneGraph.from_specs(specs)
    want = _bridge_oracle(specs, dropped)
    assert set(graph.repairs.dropped_lanes) == dropped
    for lid, succ in want.items():
        got = {graph.lane_ids[j] for j in graph.successors(graph.index_of[lid])}
        assert got == {s for s in succ if s in graph.index_of}, (seed, lid)


def test_a_long_chain_of_zero_length_lanes_is_bridged_without_recursion() -> None:
    n = 50_000  # the recursive rule hit Python's recursion limit (or hung) on such chains
    specs = [LaneSpec("start", _line(0.0, 5.0), ("d0",))]
    specs += [LaneSpec(f"d{i}", np.zeros((1, 2)), (f"d{i + 1}",)) for i in range(n)]
    specs += [LaneSpec(f"d{n}", _line(1.0, 5.0), ("d0",))]  # a kept end that loops back into the chain
    t0 = time.perf_counter()
    graph = LaneGraph.from_specs(specs)
    assert time.perf_counter() - t0 < 20
    assert len(graph) == 2
    assert [graph.lane_ids[j] for j in graph.successors(graph.index_of["start"])] == [f"d{n}"]
    assert graph.successors(graph.index_of[f"d{n}"]).tolist() == []  # itself only through dropped lanes


def test_every_lane_zero_length_gives_an_empty_graph() -> None:
    specs = [LaneSpec(f"l{i}", np.zeros((1, 2)), (f"l{(i + 1) % 2000}",)) for i in range(2000)]
    graph = LaneGraph.from_specs(specs)
    assert len(graph) == 0 and len(graph.repairs.dropped_lanes) == 2000


def test_a_long_diagonal_lane_indexes_in_memory_linear_in_its_length() -> None:
    pts = np.array([[0.0, 0.0], [1e5, 1e5]])
    tracemalloc.start()
    try:
        grid = SegmentGrid(pts, np.array([0, 2]), np.array([0.0, float(np.hypot(1e5, 1e5))]), 8.0)
        _, peak = tracemalloc.get_traced_memory()
    finally:
        tracemalloc.stop()
    assert peak < 64 * 2**20, peak  # the bounding-box rule asked for 1.2 GiB here
    # still exact: a point beside the middle of the segment, and one far from it
    near = grid.query(5e4 + 1.0, 5e4 - 1.0, 2.0)
    assert near.indices.tolist() == [0] and near.distance_m[0] == pytest.approx(np.sqrt(2.0))
    assert grid.query(5e4 + 10.0, 5e4 - 10.0, 2.0).indices.tolist() == []
    q, many = grid.query_many(np.array([[5e4 + 1.0, 5e4 - 1.0], [1.0, 90.0]]), 2.0)
    assert q.tolist() == [0] and many.indices.tolist() == [0]


@pytest.mark.parametrize("seed", range(10))
def test_piecewise_registration_finds_what_brute_force_finds(seed: int) -> None:
    rng = np.random.default_rng(seed)
    lines = [np.cumsum(rng.normal(0, 30, size=(rng.integers(2, 6), 2)), axis=0) for _ in range(8)]
    counts = [len(c) for c in lines]
    offsets = np.concatenate([[0], np.cumsum(counts)])
    pts = np.concatenate(lines)
    cum = np.concatenate([np.concatenate([[0.0], np.cumsum(np.hypot(*np.diff(c, axis=0).T))]) for c in lines])
    grid = SegmentGrid(pts, offsets, cum, 4.0)
    for x, y in rng.uniform(-100, 100, size=(50, 2)):
        r = 6.0
        want = []
        for i, c in enumerate(lines):
            a, b = c[:-1], c[1:]
            v = b - a
            t = np.clip(((np.array([x, y]) - a) * v).sum(1) / np.maximum((v * v).sum(1), 1e-24), 0, 1)
            d = np.hypot(*(a + t[:, None] * v - [x, y]).T).min()
            if d <= r:
                want.append(i)
        assert grid.query(x, y, r).indices.tolist() == want


def test_coordinates_beyond_the_index_range_are_refused() -> None:
    pts = np.array([[0.0, 0.0], [1e300, 0.0]])
    with pytest.raises(ValueError, match="cannot be indexed"):
        SegmentGrid(pts, np.array([0, 2]), np.array([0.0, 1e300]))
