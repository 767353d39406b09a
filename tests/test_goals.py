"""Goal proposal on hand-built maps (Sec. 3.1, App. A.2)."""

from __future__ import annotations

import math
from pathlib import Path

import numpy as np
import pytest
from hand_maps import (
    circular_lane,
    crossover_ladder,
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


def _seqs(paths: GoalPaths, graph: LaneGraph) -> list[tuple[str, ...]]:
    return sorted(tuple(paths.lane_ids_of(p, graph)) for p in range(paths.num_paths))


def test_ring_roundabout_80m_path_goes_around_and_continues() -> None:
    # a 62.8 m ring (r = 10 m) of four quarters, an exit at the end of each: the walk goes by distance, so the
    # 80 m paths pass ring_0 a second time and leave by exit_0 or continue on ring_1
    graph = LaneGraph.from_specs(roundabout(radius_m=10.0))
    quarter = graph.length_m[graph.index_of["ring_0"]]
    assert 4 * quarter == pytest.approx(20 * math.pi, abs=0.05)
    start = graph.centerline(graph.index_of["ring_0"])[6]  # 3 m into ring_0: no other lane within 2 m
    paths, stats = propose_goals(graph, start[None], np.array([math.pi / 2]))
    ring = ("ring_0", "ring_1", "ring_2", "ring_3")
    assert _seqs(paths, graph) == sorted(
        [
            ("ring_0", "exit_0"),
            ("ring_0", "ring_1", "exit_1"),
            ("ring_0", "ring_1", "ring_2", "exit_2"),
            ring + ("exit_3",),
            ring + ("ring_0", "exit_0"),  # 75.5 m of ring before this exit: under 79 m, so it is followed
            ring + ("ring_0", "ring_1"),  # around and on: covers 79 m on the ring
        ]
    )
    assert stats.truncated_actors == 0 and not paths.capped.any()
    assert paths.valid.all()  # every path reaches d = 80 m (exits are 100 m long)
    around = [p for p in range(paths.num_paths) if paths.lane_ids_of(p, graph) == list(ring + ("ring_0", "ring_1"))]
    pts = paths.points[around[0]]
    np.testing.assert_allclose(np.hypot(pts[:, 0], pts[:, 1]), 10.0, atol=0.01)  # stays on the ring
    # it passes its own start again one circumference (62.8 m) later: sample 63 is 0.17 m of arc past it
    assert np.hypot(*(pts[63] - start)) < 0.2


def test_closed_loop_without_exits_goes_around_to_80m() -> None:
    ring = [s for s in roundabout(radius_m=8.0) if s.id.startswith("ring")]
    ring = [LaneSpec(s.id, s.centerline, (s.successors[0],)) for s in ring]  # 50.3 m ring, no way out
    graph = LaneGraph.from_specs(ring)
    start = graph.centerline(graph.index_of["ring_0"])[6]
    s0 = graph.cum_m[graph.offsets[graph.index_of["ring_0"]] + 6]
    paths, stats = propose_goals(graph, start[None], np.array([math.pi / 2]))
    assert paths.num_paths == 1 and stats.cycle_stops == 0 and not paths.capped.any()
    lanes = paths.lane_ids_of(0, graph)
    assert lanes == ["ring_0", "ring_1", "ring_2", "ring_3", "ring_0", "ring_1", "ring_2"]
    covered = graph.length_m.sum() + 3 * graph.length_m[0] - s0  # quarters are equal
    assert covered >= 79.0 and paths.length_m[0] == pytest.approx(covered)
    assert paths.valid[0].all()
    np.testing.assert_allclose(np.hypot(*paths.points[0].T), 8.0, atol=0.01)


def test_lane_that_is_its_own_successor_repeats_until_80m() -> None:
    graph = LaneGraph.from_specs(circular_lane(radius_m=5.0))  # 31.4 m around
    loop_len = float(graph.length_m[0])
    paths, _ = propose_goals(graph, np.array([[5.3, 0.0]]), np.array([math.pi / 2]))  # projects onto its start
    assert paths.num_paths == 1 and not paths.capped.any()
    assert paths.lane_ids_of(0, graph) == ["loop", "loop", "loop"]  # 31.4 + 31.4 + 31.4 >= 79 m
    assert paths.valid[0].all() and paths.length_m[0] == pytest.approx(3 * loop_len)
    np.testing.assert_allclose(np.hypot(*paths.points[0].T), 5.0, atol=0.01)
    chords = np.hypot(*np.diff(paths.points[0], axis=0).T)
    assert (chords > 0.99).all() and (chords <= 1.0 + 1e-9).all()  # 1 m of arc per sample, across the joints


def test_tiny_self_loop_ends_at_the_lane_bound_and_is_flagged() -> None:
    # adversarial: a 2 cm lane that is its own successor would need 3,950 repeats to reach 80 m
    specs = [LaneSpec("tiny", np.array([[0.0, 0.0], [0.02, 0.0]]), ("tiny",))]
    graph = LaneGraph.from_specs(specs)
    paths, stats = propose_goals(graph, np.array([[0.0, 0.0]]), np.array([0.0]))
    assert paths.capped.tolist() == [True] and stats.truncated_actors == 1
    assert paths.num_paths == 1 and len(paths.lanes_of(0)) == 256
    assert paths.valid[0].sum() == 6  # 256 x 2 cm = 5.12 m: samples at 0..5 m
    assert np.isfinite(paths.points).all()


def test_crossover_ladder_gives_2_to_the_k_paths_up_to_the_cap() -> None:
    # from 4.5 m before the end of a_0, 8 more sections (each straight or crossing) are needed to cover 79 m
    graph = LaneGraph.from_specs(crossover_ladder(sections=12))
    xy = np.array([[5.5, -1.0]])
    paths, stats = propose_goals(graph, xy, np.zeros(1))
    assert paths.num_paths == 2**8 and not paths.capped.any() and stats.truncated_actors == 0
    seqs = _seqs(paths, graph)
    assert len(set(seqs)) == 2**8 and all(len(s) == 9 and s[0] == "a_0" for s in seqs)
    assert paths.valid.all()
    capped, stats_c = propose_goals(graph, xy, np.zeros(1), GoalConfig(max_paths=100))
    assert capped.num_paths == 100 and capped.capped.tolist() == [True] and stats_c.truncated_actors == 1
    # the cap keeps a prefix of the canonical order (enumeration limit 4 x 100 of 256 leaves is not reached)
    keep = {tuple(capped.points[p].round(9).ravel()) for p in range(100)}
    order = [tuple(paths.points[p].round(9).ravel()) for p in range(paths.num_paths)]
    assert keep == set(order[:100])


def test_ladder_enumeration_limit_flags_the_actor() -> None:
    graph = LaneGraph.from_specs(crossover_ladder(sections=12))
    paths, stats = propose_goals(graph, np.array([[5.5, -1.0]]), np.zeros(1), GoalConfig(max_paths=16))
    assert paths.num_paths == 16 and paths.capped.tolist() == [True] and stats.truncated_actors == 1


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


def test_capped_rows_are_flagged_in_the_shards_and_counted(tmp_path: Path) -> None:
    from goalnet_data.config import FeatureConfig
    from goalnet_data.pipeline.build import build_dataset
    from goalnet_data.pipeline.config import PipelineConfig
    from goalnet_data.shards.dataset import open_dataset
    from goalnet_data.shards.manifest import read_manifest
    from goalnet_data.testing import ToySource

    cfg = PipelineConfig(features=FeatureConfig(goals=GoalConfig(max_paths=1)))
    build_dataset(ToySource(2), tmp_path / "ds", cfg, workers=1)
    table = open_dataset(str(tmp_path / "ds")).read_all()
    flag = np.asarray(table.column("goals_capped").to_pylist())
    n_goals = np.asarray(table.column("num_goals").to_pylist())
    assert flag.any() and not flag.all()
    assert (n_goals[flag] == 1).all()  # capped at one path
    # the flag is exactly "the actor has more than one distinct goal path", recomputed without the cap
    lanes = ToySource(2).load("toy-0").scene.lanes
    sel = np.flatnonzero(np.asarray(table.column("scene_id").to_pylist()) == "toy-0")
    poses = np.asarray(table.column("world_from_actor").to_pylist())[sel]
    full, _ = propose_goals(lanes, poses[:, :2], poses[:, 2])
    np.testing.assert_array_equal(flag[sel], full.counts() > 1)
    st = read_manifest(tmp_path / "ds").raw["statistics"]
    assert st["goals_capped_rows"] == int(flag.sum()) == st["goal_paths_truncated_actors"]


@pytest.mark.parametrize("block", [1, 3, 7])
def test_blocked_sampling_is_bit_identical_to_one_call(block: int, monkeypatch: pytest.MonkeyPatch) -> None:
    """_sample in blocks of rows equals one array program over all rows, byte for byte, when some blocks
    overshoot a path's end and others do not: one call adds the (zero) continuation to every sample once any
    overshoots, which turns a -0.0 coordinate into +0.0 where its lane's last segment points to +x."""
    from goalnet_data import goals

    specs = crossover_ladder(sections=12)
    specs += [
        LaneSpec("dead_end", straight([0.0, 50.0], [30.0, 50.0]), successors=[]),
        LaneSpec("nz_1", np.array([[-0.0, -20.0], [-5.0, -15.0], [10.0, -10.0]]), successors=["nz_2"]),
        LaneSpec("nz_2", np.array([[10.0, -10.0], [90.0, -10.0]])),
    ]
    graph = LaneGraph.from_specs(specs)
    walk = goals._Walk(graph.length_m.tolist(), graph.successor_offsets.tolist(), graph.successor_index.tolist())
    seqs: list[list[int]] = []
    starts: list[float] = []
    for x, y in [(5.5, -1.0), (0.0, -20.0), (2.0, 50.0), (40.0, 3.5), (0.0, -20.0)]:
        _, near = graph.lanes_within_many(np.array([[x, y]]), 2.0)
        for lane, along in zip(near.indices.tolist(), near.along_m.tolist(), strict=True):
            found, _ = goals._enumerate_sequences(walk, lane, along, 79.0, 1024)
            seqs += found
            starts += [along] * len(found)
    start = np.array(starts)
    nz = [i for i, q in enumerate(seqs) if graph.lane_ids[q[0]] == "nz_1"]
    alone = goals._sample_block(graph, [seqs[nz[0]]], start[nz[:1]], 80, 1.0, None)
    assert not alone[4] and np.signbit(alone[0][0, 0, 0])  # on its own: no overshoot, x = -0.0 kept
    ref = goals._sample_block(graph, seqs, start, 80, 1.0, None)
    assert ref[4] and not np.signbit(ref[0][nz[0], 0, 0])  # with the dead end in the same call: +0.0
    monkeypatch.setattr(goals, "_SAMPLE_BLOCK", block)
    got = goals._sample(graph, seqs, start, 80, 1.0)
    for a, b in zip(got[:3], ref[:3], strict=True):
        assert a.dtype == b.dtype and a.shape == b.shape and a.tobytes() == b.tobytes()
    used = np.arange(ref[3].shape[1])[None, :] < np.array([len(q) for q in seqs])[:, None]
    assert got[3][used].tobytes() == ref[3][used].tobytes()
