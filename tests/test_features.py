"""compute_frame_features end to end on a toy grid city."""

from __future__ import annotations

import numpy as np
import pytest

from goalnet_data.config import FeatureConfig
from goalnet_data.features import compute_frame_features
from goalnet_data.geometry import path_from_world, world_from_path
from goalnet_data.raster import RasterChannel
from goalnet_data.testing import toy_scene


@pytest.fixture(scope="module")
def features():  # type: ignore[no-untyped-def]
    scene = toy_scene(3, 3, num_agents=30, num_frames=30, seed=3)
    return scene, compute_frame_features(scene, 6, np.arange(30))


def test_shapes_and_offsets(features) -> None:  # type: ignore[no-untyped-def]
    _, f = features
    p = f.goals.num_paths
    assert p > 30
    assert f.rasters.shape == (p, 8, 80, 4)
    assert f.rollout_ac.shape == (p, 12, 2) and f.future_ac.shape == (p, 12, 2)
    assert f.future_xy.shape == (30, 12, 2) and f.history_xy.shape == (30, 5, 2)
    assert f.labels.target_probs.shape == (p + 30,)
    assert np.isfinite(f.rasters).all() and np.isfinite(f.future_ac).all()
    sums = np.add.reduceat(f.labels.target_probs, f.labels.target_offsets[:-1])
    np.testing.assert_allclose(sums, 1.0)


def test_path_frame_features_are_projections(features) -> None:  # type: ignore[no-untyped-def]
    _, f = features
    g = f.goals
    fut = path_from_world(f.future_xy[g.actor], g.points, g.valid, extend_ends=True)
    np.testing.assert_allclose(f.future_ac[..., 0], fut.along_m)
    np.testing.assert_allclose(f.future_ac[..., 1], fut.cross_m)
    paper = path_from_world(f.future_xy[g.actor], g.points, g.valid)  # the paper's operator, clamped at the ends
    sampled_length = (g.valid.sum(axis=1) - 1.0)[:, None] * g.spacing_m  # the last valid sample's along-track
    inside_path = (paper.along_m > 1e-6) & (paper.along_m < sampled_length - 1e-6)
    np.testing.assert_allclose(f.future_ac[..., 0][inside_path], paper.along_m[inside_path])
    np.testing.assert_allclose(f.future_ac[..., 1][inside_path], paper.cross_m[inside_path], atol=1e-9)
    past_end = fut.along_m > sampled_length + 0.5
    assert past_end.any()
    np.testing.assert_allclose(paper.along_m[past_end], np.broadcast_to(sampled_length, past_end.shape)[past_end])
    roll = path_from_world(f.rollout_xy[g.actor], g.points, g.valid, extend_ends=True)
    np.testing.assert_allclose(f.rollout_ac[..., 1], roll.cross_m)
    # followed paths: the path frame maps the future back to the world, past the path's end too
    inside = (f.future_ac[..., 0] > 0.5) & f.future_valid[g.actor]
    back = world_from_path(f.future_ac[..., 0], f.future_ac[..., 1], g.points, g.valid)
    sel = inside & f.labels.followed[:, None]
    assert sel.sum() > 100
    err = np.hypot(*(back[sel] - f.future_xy[g.actor][sel]).T)
    # exact wherever the closest path point is unique; near a polyline vertex on the inner side of a turn two
    # segments compete and the paper's operator is not invertible there
    assert (err < 1e-6).mean() > 0.99
    assert err.max() < 0.5


def test_lane_following_cars_follow_a_goal(features) -> None:  # type: ignore[no-untyped-def]
    _, f = features
    counts = f.goals.counts()
    has_goal = counts > 0
    followed_any = np.add.reduceat(f.labels.followed.astype(int), f.goals.path_offsets[:-1])[has_goal] > 0
    assert followed_any.mean() > 0.9


def test_neighbours_appear_and_target_does_not(features) -> None:  # type: ignore[no-untyped-def]
    _, f = features
    occ = f.rasters[:, RasterChannel.ACTOR_OCCUPANCY]
    assert occ.any()
    # the actor itself sits at along 0 on its own path: with no other car there, its first cells are empty
    xy = f.states.xy
    for p in range(f.goals.num_paths):
        a = f.goals.actor[p]
        d = np.hypot(*(xy - xy[a]).T)
        d[a] = np.inf
        if d.min() > 10.0:
            assert not occ[p, :3].any()


def test_custom_config_changes_goal_count() -> None:
    scene = toy_scene(3, 3, num_agents=10, num_frames=20, seed=1)
    f = compute_frame_features(scene, 5, np.arange(10), FeatureConfig())
    assert f.goal_stats.actors == 10
    with pytest.raises(ValueError, match="not valid"):
        bad = scene.tracks.valid.copy()
        bad[0, 5] = False
        from dataclasses import replace

        compute_frame_features(replace(scene, tracks=replace(scene.tracks, valid=bad)), 5, [0])


def test_rows_from_many_frames_equal_per_frame_features() -> None:
    from goalnet_data.features import compute_features

    scene = toy_scene(3, 3, num_agents=12, num_frames=30, seed=5)
    frames = np.repeat([3, 9, 21], 12)
    agents = np.tile(np.arange(12), 3)
    batched = compute_features(scene, frames, agents)
    assert batched.frames.tolist() == frames.tolist()
    off = batched.goals.path_offsets
    for i, fr in enumerate([3, 9, 21]):
        single = compute_frame_features(scene, fr, np.arange(12))
        rows = slice(off[12 * i], off[12 * (i + 1)])
        np.testing.assert_array_equal(batched.goals.points[rows], single.goals.points)
        np.testing.assert_array_equal(batched.rasters[rows], single.rasters)  # lights at each row's own time
        np.testing.assert_array_equal(batched.labels.followed[rows], single.labels.followed)
        np.testing.assert_allclose(batched.future_ac[rows], single.future_ac)
        np.testing.assert_array_equal(batched.history_xy[12 * i : 12 * (i + 1)], single.history_xy)
    lights = batched.rasters[:, 5:8].sum(axis=(1, 2, 3))
    assert lights.any()
    with pytest.raises(ValueError, match="sorted by frame"):
        compute_features(scene, [5, 3], [0, 1])


def test_label_cross_track_is_the_papers_operator() -> None:
    # the labels' max |c| must use the clamped (paper) projection, also for points past a path's end
    from goalnet_data.features import compute_features

    scene = toy_scene(3, 3, num_agents=20, num_frames=40, seed=2)
    frames = np.repeat(np.arange(0, 28, 3), 20)
    f = compute_features(scene, frames, np.tile(np.arange(20), len(frames) // 20))
    g = f.goals
    paper = path_from_world(f.future_xy[g.actor], g.points, g.valid)
    c = np.where(f.future_valid[g.actor], np.abs(paper.cross_m), -np.inf).max(axis=1)
    ok = f.labels.label_valid[g.actor]
    np.testing.assert_allclose(f.labels.max_cross_track_m[ok], c[ok], atol=1e-9)
    ext = path_from_world(f.future_xy[g.actor], g.points, g.valid, extend_ends=True)
    past = (np.abs(ext.along_m - paper.along_m) > 1.0) & f.future_valid[g.actor]
    assert past.any()  # some futures do run past a path end, where the two operators differ
