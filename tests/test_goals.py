"""Goal proposal on hand-built maps (Sec. 3.1, App. A.2)."""

from __future__ import annotations

import math

import numpy as np
import pytest
from hand_maps import (
    fan_out_tree,
    lane_that_ends,
    right_turn_only_approach,
    roundabout,
    star_intersection,
    straight_road,
)
from hypothesis import given, settings
from hypothesis import strategies as st

from goalnet_data.config import GoalConfig
from goalnet_data.goals import GoalPaths, propose_goals
from goalnet_data.map import LaneGraph, LaneSpec, LaneType
from goalnet_data.map.builders import straight


def goals_for(
    specs: list[LaneSpec], xy: tuple[float, float], yaw: float = 0.0, **cfg: object
) -> tuple[GoalPaths, LaneGraph]:
    graph = LaneGraph.from_specs(specs)
    paths, _ = propose_goals(graph, np.array([xy]), np.array([yaw]), GoalConfig(**cfg))  # type: ignore[arg-type]
    return paths, graph


def test_straight_road_one_full_path_at_one_metre() -> None:
    paths, graph = goals_for(straight_road(), (10.3, 0.8))
    assert paths.num_paths == 1
    assert paths.points.shape == (1, 80, 2)
    assert paths.valid.all()
    np.testing.assert_allclose(paths.points[0, :, 0], 10.3 + np.arange(80.0), atol=1e-9)
    np.testing.assert_allclose(paths.points[0, :, 1], 0.0, atol=1e-12)
    assert paths.lane_ids_of(0, graph) == ["a"]


def test_lane_that_ends_keeps_true_length_and_valid_mask() -> None:
    paths, _ = goals_for(lane_that_ends(30.0), (9.5, 0.0))
    assert paths.num_paths == 1
    assert paths.length_m[0] == pytest.approx(20.5)
    assert paths.valid[0].sum() == 21  # samples at 0..20 m
    assert not paths.valid[0, 21:].any()
    assert np.isfinite(paths.points).all()
    spacing = np.hypot(*np.diff(paths.points[0], axis=0).T)
    np.testing.assert_allclose(spacing, 1.0, atol=1e-9)  # extrapolated straight past the end


@pytest.mark.parametrize(("arms", "expected"), [(3, 2), (4, 3), (5, 4), (6, 5)])
def test_n_way_intersection_gives_one_goal_per_exit(arms: int, expected: int) -> None:
    specs = star_intersection(arms)
    graph = LaneGraph.from_specs(specs)
    start = graph.centerline(graph.index_of["in_0"])[60]  # 60 m into arm 0's incoming lane
    paths, _ = propose_goals(graph, start[None], np.array([math.pi]))
    assert paths.num_paths == expected
    ends = {tuple(paths.lane_ids_of(p, graph))[-1] for p in range(paths.num_paths)}
    assert ends == {f"out_{j}" for j in range(1, arms)}
    for p in range(paths.num_paths):
        assert paths.lane_ids_of(p, graph)[0] == "in_0"
        # 1 m of centerline arc length between samples; on curves the chord is slightly shorter
        chords = np.hypot(*np.diff(paths.points[p], axis=0).T)
        assert (chords <= 1.0 + 1e-9).all() and (chords > 0.99).all()


def test_right_turn_only_lane_has_only_the_right_turn() -> None:
    specs = right_turn_only_approach()
    paths, graph = goals_for(specs, (-40.0, -5.25))
    assert [paths.lane_ids_of(p, graph) for p in range(paths.num_paths)] == [["in_right_only", "c_right_3", "out_3"]]
    inner, graph = goals_for(specs, (-40.0, -1.75))
    assert sorted(tuple(inner.lane_ids_of(p, graph)) for p in range(inner.num_paths)) == [
        ("in_inner", "c_inner_0", "out_0"),
        ("in_inner", "c_inner_1", "out_1"),
    ]


def test_roundabout_terminates_on_the_loop_and_counts_cycles() -> None:
    graph = LaneGraph.from_specs(roundabout(radius_m=8.0))
    start = graph.centerline(graph.index_of["ring_0"])[2]
    paths, stats = propose_goals(graph, start[None], np.array([0.0]))
    seqs = [paths.lane_ids_of(p, graph) for p in range(paths.num_paths)]
    assert ["ring_0", "exit_0"] in seqs
    assert ["ring_0", "ring_1", "ring_2", "ring_3", "exit_3"] in seqs
    assert stats.cycle_stops >= 1  # ring_3 -> ring_0 closes the loop; only the exit is followed
    assert all(len(set(s)) == len(s) for s in seqs)  # no lane twice in a path


def test_closed_loop_without_exits_ends_where_it_closes() -> None:
    ring = [s for s in roundabout(radius_m=8.0) if s.id.startswith("ring")]
    ring = [LaneSpec(s.id, s.centerline, (s.successors[0],)) for s in ring]
    graph = LaneGraph.from_specs(ring)
    start = graph.centerline(graph.index_of["ring_0"])[6]
    s0 = graph.cum_m[graph.offsets[graph.index_of["ring_0"]] + 6]
    paths, stats = propose_goals(graph, start[None], np.array([math.pi / 2]))
    assert paths.num_paths == 1 and stats.cycle_stops == 1
    assert paths.lane_ids_of(0, graph) == ["ring_0", "ring_1", "ring_2", "ring_3"]
    assert paths.length_m[0] == pytest.approx(graph.length_m.sum() - s0)
    assert paths.valid[0].sum() == int(np.floor(graph.length_m.sum() - s0)) + 1


def test_fan_out_is_capped_and_counted() -> None:
    graph = LaneGraph.from_specs(fan_out_tree(depth=9))
    paths, stats = propose_goals(graph, np.array([[0.5, 0.0]]), np.array([0.0]), GoalConfig(max_paths=16))
    assert paths.num_paths == 16
    assert stats.truncated_actors == 1
    uncapped, stats2 = propose_goals(graph, np.array([[0.5, 0.0]]), np.array([0.0]), GoalConfig(max_paths=200))
    assert uncapped.num_paths == 128 and stats2.truncated_actors == 0


def test_exact_duplicates_removed_and_zero_goals_valid() -> None:
    line = straight([0.0, 0.0], [100.0, 0.0])
    specs = [LaneSpec("a", line), LaneSpec("a_copy", line.copy())]
    paths, stats = propose_goals(LaneGraph.from_specs(specs), np.array([[5.0, 0.0], [50.0, 40.0]]), np.zeros(2))
    assert paths.counts().tolist() == [1, 0]
    assert stats.duplicates_removed == 1 and stats.zero_goal_actors == 1
    assert paths.path_offsets.tolist() == [0, 1, 1]


def test_search_radius_is_two_metres_inclusive() -> None:
    paths, _ = goals_for(straight_road(), (10.0, 2.0))
    assert paths.num_paths == 1
    paths, _ = goals_for(straight_road(), (10.0, 2.01))
    assert paths.num_paths == 0


def test_heading_filter_is_optional() -> None:
    specs = [LaneSpec("east", straight([0, -1], [100, -1])), LaneSpec("west", straight([100, 1], [0, 1]))]
    both, _ = goals_for(specs, (50.0, 0.0), yaw=0.0)
    assert both.num_paths == 2  # the paper's default: no heading filter
    one, graph = goals_for(specs, (50.0, 0.0), yaw=0.0, heading_filter_rad=math.pi / 2)
    assert [one.lane_ids_of(0, graph)] == [["east"]]


def test_bike_lanes_are_not_goals_for_vehicles() -> None:
    specs = [LaneSpec("bike", straight([0, 0], [100, 0]), lane_type=LaneType.BIKE)]
    paths, _ = goals_for(specs, (10.0, 0.0))
    assert paths.num_paths == 0


@settings(max_examples=30, deadline=None)
@given(st.permutations(list(range(len(star_intersection(5))))), st.integers(0, 2**16))
def test_goal_proposal_unchanged_by_renaming_or_reordering_lanes(order: list[int], salt: int) -> None:
    specs = star_intersection(5)
    rename = {s.id: f"lane-{(hash(s.id) ^ salt) & 0xFFFFFF:06x}-{i}" for i, s in enumerate(specs)}
    shuffled = [
        LaneSpec(rename[specs[i].id], specs[i].centerline, tuple(rename[x] for x in specs[i].successors)) for i in order
    ]
    xy = np.array([[90.0 * math.cos(0.0), 1.75], [0.5, 0.5], [-30.0, 30.0]])
    base, _ = propose_goals(LaneGraph.from_specs(specs), xy, np.zeros(3))
    other, _ = propose_goals(LaneGraph.from_specs(shuffled), xy, np.zeros(3))
    np.testing.assert_array_equal(base.points, other.points)
    np.testing.assert_array_equal(base.valid, other.valid)
    np.testing.assert_array_equal(base.path_offsets, other.path_offsets)


def test_goal_config_validation() -> None:
    with pytest.raises(ValueError, match="search_radius_m"):
        GoalConfig(search_radius_m=0.0)
    with pytest.raises(ValueError, match="max_paths"):
        GoalConfig(max_paths=0)
    assert GoalConfig().num_points == 80
