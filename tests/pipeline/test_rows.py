"""Shard rows: a prepared map reused across the scenes of one map gives the rows a fresh one gives."""

from __future__ import annotations

import dataclasses

from goalnet_data.config import MapContextConfig
from goalnet_data.pipeline import rows as R
from goalnet_data.pipeline.build import scene_table
from goalnet_data.pipeline.config import PipelineConfig
from goalnet_data.pipeline.source import SourceScene, default_targets
from goalnet_data.testing import lane_following_tracks, toy_scene


def _table(scene):  # type: ignore[no-untyped-def]
    ids = tuple(f"{scene.scene_id}@{t}" for t in scene.tracks.timestamps_us)
    table, _ = scene_table(SourceScene(scene, ids, default_targets(scene), "train"), PipelineConfig())
    return table


def test_scenes_of_one_map_share_its_builder_and_get_the_rows_a_fresh_builder_gives() -> None:
    first = toy_scene(num_agents=6, num_frames=20, seed=1)
    other_tracks = lane_following_tracks(first.lanes, 5, 20, seed=2)
    second = dataclasses.replace(first, scene_id="second", tracks=other_tracks)  # the same map objects
    cfg = PipelineConfig().features.map_context
    R._BUILDERS.clear()
    b1 = R.map_context_builder(first, cfg)
    assert R.map_context_builder(second, cfg) is b1  # reused: same lanes, controls and polygons
    assert R.map_context_builder(first, dataclasses.replace(cfg, ahead_m=cfg.ahead_m + 1)) is not b1
    reused = _table(second)  # the cache holds first's builder
    R._BUILDERS.clear()
    fresh = _table(second)
    assert reused.num_rows > 0 and reused.equals(fresh)
    assert any(n.startswith("map_lane") for n in reused.column_names)


def test_another_map_object_gets_its_own_builder() -> None:
    scene = toy_scene(num_agents=4, num_frames=12)
    cfg = MapContextConfig()
    moved = dataclasses.replace(scene, stop_lines=scene.stop_lines[:-1])  # one map field differs
    R._BUILDERS.clear()
    a = R.map_context_builder(scene, cfg)
    b = R.map_context_builder(moved, cfg)
    assert a is not b and len(b.control_kind) == len(a.control_kind) - 1
    for i in range(R._MAX_BUILDERS + 2):  # bounded: old maps are dropped
        R.map_context_builder(dataclasses.replace(scene, stop_lines=scene.stop_lines[: -(i + 2)]), cfg)
    assert len(R._BUILDERS) == R._MAX_BUILDERS
    assert all(isinstance(k[0], type(scene.lanes)) for k, _, _ in R._BUILDERS)


def test_scenes_sharing_a_maps_polygons_share_its_builder() -> None:
    import numpy as np

    square = np.array([[0.0, 0.0], [10.0, 0.0], [10.0, 10.0], [0.0, 10.0]])
    polygons = (square, square + 20.0)  # what a reader caches per map and hands to every scene of it
    first = dataclasses.replace(toy_scene(num_agents=4, num_frames=12), crosswalks=polygons, drivable_areas=polygons)
    second = dataclasses.replace(first, scene_id="second", crosswalks=polygons, drivable_areas=polygons)
    assert second.crosswalks is polygons and second.drivable_areas is polygons  # Scene keeps the given tuple
    cfg = MapContextConfig()
    R._BUILDERS.clear()
    assert R.map_context_builder(second, cfg) is R.map_context_builder(first, cfg)


def test_goal_lane_ids_equal_the_per_path_lists() -> None:
    """The flat construction of ``goal_lane_ids`` is the array ``string_lists`` makes from ``lane_ids_of``."""
    import numpy as np

    from goalnet_data.goals import propose_goals
    from goalnet_data.shards.tensors import string_lists

    scene = toy_scene(num_agents=8, num_frames=4)
    tracks = scene.tracks
    xy, yaw = tracks.xy()[:, 0], tracks.yaw[:, 0]
    for sel in (np.arange(len(xy)), np.arange(0), np.arange(3)):
        goals, _ = propose_goals(scene.lanes, xy[sel], yaw[sel])
        got = R._goal_lane_ids(goals, scene)
        want = string_lists([goals.lane_ids_of(p, scene.lanes) for p in range(goals.num_paths)])
        assert got.equals(want) and got.type == want.type
        assert [b.to_pybytes() if b else None for b in got.buffers()] == [
            b.to_pybytes() if b else None for b in want.buffers()
        ]
        if len(sel) == len(xy):
            assert goals.num_paths > len(sel)  # some actors have several paths
