from __future__ import annotations

import numpy as np
import pytest

from goalnet_data.map import LaneGraph, LaneSpec, LaneType, LightState, StopLine, StopLineType, TrafficLight
from goalnet_data.map.builders import straight
from goalnet_data.testing import grid_city


def brute_force_within(graph: LaneGraph, x: float, y: float, r: float) -> dict[int, float]:
    out = {}
    for i in range(len(graph)):
        c = graph.centerline(i)
        a, b = c[:-1], c[1:]
        v = b - a
        t = np.clip(((x - a[:, 0]) * v[:, 0] + (y - a[:, 1]) * v[:, 1]) / (v**2).sum(1), 0, 1)
        d = np.hypot(x - (a[:, 0] + t * v[:, 0]), y - (a[:, 1] + t * v[:, 1])).min()
        if d <= r:
            out[i] = float(d)
    return out


def test_spatial_index_matches_brute_force() -> None:
    graph = grid_city(3, 3).graph()
    rng = np.random.default_rng(0)
    lo, hi = graph.points.min(0) - 5, graph.points.max(0) + 5
    for _ in range(300):
        x, y = rng.uniform(lo, hi)
        r = float(rng.choice([0.5, 2.0, 7.5, 20.0]))
        got = graph.lanes_within(x, y, r)
        want = brute_force_within(graph, x, y, r)
        assert got.indices.tolist() == sorted(want)
        np.testing.assert_allclose(got.distance_m, [want[i] for i in sorted(want)], atol=1e-9)
        assert (np.diff(got.indices) > 0).all()


def test_query_reports_arc_length_of_closest_point() -> None:
    graph = LaneGraph.from_specs([LaneSpec("a", straight([0.0, 0.0], [50.0, 0.0]))])
    near = graph.lanes_within(12.3, 1.0, 2.0)
    assert near.indices.tolist() == [0]
    assert near.along_m[0] == pytest.approx(12.3)
    assert near.distance_m[0] == pytest.approx(1.0)
    assert len(graph.lanes_within(12.3, 2.5, 2.0).indices) == 0
    assert graph.lanes_within(12.3, 2.0, 2.0).indices.tolist() == [0]  # inclusive radius


def test_connectivity_and_predecessors() -> None:
    specs = [
        LaneSpec("a", straight([0, 0], [10, 0]), ("b", "c")),
        LaneSpec("b", straight([10, 0], [20, 0]), ()),
        LaneSpec("c", straight([10, 0], [20, 5]), ("b",)),
    ]
    g = LaneGraph.from_specs(specs)
    ids = g.lane_ids
    assert [ids[i] for i in g.successors(g.index_of["a"])] == ["b", "c"]
    assert sorted(ids[i] for i in g.predecessors(g.index_of["b"])) == ["a", "c"]
    assert g.length_m[g.index_of["a"]] == pytest.approx(10.0)
    assert g.heading_at(g.index_of["c"], 3.0) == pytest.approx(np.arctan2(5, 10))


def test_repairs_repeated_points_one_point_lanes_and_unknown_successors() -> None:
    specs = [
        LaneSpec("a", np.array([[0, 0], [5, 0], [5, 0], [10, 0]]), ("stub", "ghost")),
        LaneSpec("stub", np.array([[10, 0], [10, 0]]), ("b",)),  # one distinct point
        LaneSpec("b", straight([10, 0], [20, 0]), ()),
    ]
    g = LaneGraph.from_specs(specs)
    assert g.repairs.dropped_lanes == ("stub",)
    assert g.repairs.repeated_points_removed == 2
    assert g.repairs.unknown_successors == 1
    assert "stub" not in g.index_of
    assert [g.lane_ids[i] for i in g.successors(g.index_of["a"])] == ["b"]  # bridged over the stub
    assert len(g.centerline(g.index_of["a"])) == 3


def test_lane_graph_records_types_and_intersections() -> None:
    g = LaneGraph.from_specs(
        [
            LaneSpec("car", straight([0, 0], [10, 0]), is_intersection=True),
            LaneSpec("bike", straight([0, 3], [10, 3]), lane_type=LaneType.BIKE),
        ]
    )
    assert g.is_intersection.tolist() == [True, False]
    assert g.intersection_known.tolist() == [True, False]
    assert g.lane_type.tolist() == [LaneType.VEHICLE.value, LaneType.BIKE.value]


@pytest.mark.parametrize(
    ("specs", "message"),
    [
        ([LaneSpec("a", straight([0, 0], [1, 0])), LaneSpec("a", straight([0, 1], [1, 1]))], "duplicate lane id"),
    ],
)
def test_lane_graph_errors(specs: list[LaneSpec], message: str) -> None:
    with pytest.raises(ValueError, match=message):
        LaneGraph.from_specs(specs)


@pytest.mark.parametrize(
    ("centerline", "message"),
    [(np.zeros((3, 3)), "shape"), (np.array([[0.0, np.nan], [1.0, 0.0]]), "non-finite")],
)
def test_lane_spec_errors(centerline: np.ndarray, message: str) -> None:
    with pytest.raises(ValueError, match=message):
        LaneSpec("x", centerline)


def test_traffic_light_state_over_time() -> None:
    light = TrafficLight(
        "l", [1.0, 2.0], ("a",), np.array([0, 10, 20]), np.array([LightState.RED.value, LightState.GREEN.value, 2])
    )
    assert light.state_at(-1) is LightState.UNKNOWN
    assert light.state_at(0) is LightState.RED
    assert light.state_at(15) is LightState.GREEN
    assert light.state_at(25) is LightState.YELLOW
    with pytest.raises(ValueError, match="ascending"):
        TrafficLight("l", [0, 0], (), np.array([5, 1]), np.array([1, 1]))
    with pytest.raises(ValueError, match="LightState"):
        TrafficLight("l", [0, 0], (), np.array([1]), np.array([9]))
    with pytest.raises(ValueError, match="polygon"):
        StopLine("s", np.zeros((2, 3)), StopLineType.STOP_SIGN)


def test_batched_query_equals_single_queries() -> None:
    graph = grid_city(3, 3).graph()
    rng = np.random.default_rng(1)
    lo, hi = graph.points.min(0) - 5, graph.points.max(0) + 5
    pts = np.concatenate([rng.uniform(lo, hi, (150, 2)), graph.points[rng.integers(len(graph.points), size=150)]])
    for r in (0.0, 2.0, 9.0):
        query, near = graph.lanes_within_many(pts, r)
        assert (np.diff(query) >= 0).all()
        for i, (x, y) in enumerate(pts):
            single = graph.lanes_within(x, y, r)
            sel = query == i
            assert near.indices[sel].tolist() == single.indices.tolist()
            np.testing.assert_array_equal(near.distance_m[sel], single.distance_m)
            np.testing.assert_array_equal(near.along_m[sel], single.along_m)
