"""Snapshots -> tracks: id collisions never merge objects, splits, frame cadence, /tf frames, the ego."""

from __future__ import annotations

from pathlib import Path

import numpy as np
from hypothesis import given, settings
from hypothesis import strategies as st
from mcap_logs import T0_NS, Box, Log, moving_cars, straight_lanes, write_log

from goalnet_data.scene.categories import AgentCategory
from goalnet_data.sources.mcap.build_source import McapSource
from goalnet_data.sources.mcap.reader import read_log
from goalnet_data.sources.mcap.tracks import TrackConfig, _associate, build_tracks, select_frames
from goalnet_data.sources.mcap.writer import write_scene_mcap
from goalnet_data.testing import toy_scene


def _owner_per_track(
    got_x: np.ndarray, got_y: np.ndarray, valid: np.ndarray, want_x: np.ndarray, want_y: np.ndarray
) -> list[set[int]]:
    """For each output track, the set of input agents its observations come from (exact positions)."""
    owners = []
    for a in range(len(got_x)):
        s = set()
        for f in np.flatnonzero(valid[a]):
            hit = np.flatnonzero(
                (np.abs(want_x[:, f] - got_x[a, f]) < 1e-9) & (np.abs(want_y[:, f] - got_y[a, f]) < 1e-9)
            )
            assert len(hit) >= 1
            s.update(hit.tolist())
        owners.append(s)
    return owners


def test_four_character_ids_collide_and_are_never_merged(tmp_path: Path) -> None:
    scene = toy_scene(3, 3, 20, 30, seed=5)  # ids car_0 .. car_19: all become "car_" when cut to 4 characters
    path = write_scene_mcap(tmp_path / "n2m.mcap", scene, variant="nuscenes2mcap")
    c = read_log(path)
    assert c.snapshots.ids == ("car_",)
    res, core = build_tracks(c.snapshots, c.transforms, TrackConfig())
    col = res.report["id_collisions"]
    assert col["colliding_ids"] == 1 and col["snapshots_with_collisions"] == scene.tracks.num_frames
    assert col["entities_in_collisions"] == int(scene.tracks.valid.sum())
    got, want = res.tracks, scene.tracks
    assert core.all() and got.num_frames == want.num_frames
    assert int(got.valid.sum()) == int(want.valid.sum())  # every box kept
    owners = _owner_per_track(got.x, got.y, got.valid, want.x, want.y)
    assert all(len(o) == 1 for o in owners), owners  # never two objects in one track
    assert want.num_agents <= got.num_agents <= 3 * want.num_agents  # fragmented at worst, not shredded
    assert all(i.startswith("car_#") for i in got.ids)


def test_unique_id_splits_on_jumps_and_category_changes(tmp_path: Path) -> None:
    snaps = []
    for k in range(12):
        t = T0_NS + k * 500_000_000
        x = 10 + 5 * k if k < 6 else 900 + 5 * k  # 'a' teleports at k = 6 (id reused far away)
        cat = "vehicle.car" if k < 8 else "vehicle.truck"  # 'b' changes category at k = 8
        snaps.append((t, [Box("a", x, 0.0), Box("b", 20 + 5 * k, 3.5, category=cat)]))
    path = write_log(tmp_path / "split.mcap", Log(snapshots=snaps, lane_map=straight_lanes()))
    c = read_log(path)
    res, _ = build_tracks(c.snapshots, c.transforms, TrackConfig())
    tr = res.tracks
    assert sorted(tr.ids) == ["a#1", "a#2", "b#1", "b#2"]
    frames = {i: np.flatnonzero(tr.valid[k]).tolist() for k, i in enumerate(tr.ids)}
    assert frames["a#1"] == list(range(6)) and frames["a#2"] == list(range(6, 12))
    cats = {i: AgentCategory(int(tr.category[k])) for k, i in enumerate(tr.ids)}
    assert cats["b#1"] is AgentCategory.CAR and cats["b#2"] is AgentCategory.TRUCK
    assert res.report["id_collisions"]["colliding_ids"] == 0
    assert res.report["id_collisions"]["ids_split_into_several_tracks"] == 2


def test_ten_hertz_snapshots_give_two_hertz_frames(tmp_path: Path) -> None:
    path = write_log(tmp_path / "fast.mcap", Log(snapshots=moving_cars(50, rate_hz=10.0), lane_map=straight_lanes()))
    loaded = McapSource.from_inputs([path]).load("fast")
    tr = loaded.scene.tracks
    np.testing.assert_array_equal(np.diff(tr.timestamps_us), 500_000)
    assert tr.num_frames == 10 and loaded.targets.sum() == 20
    assert loaded.sample_ids[0] == f"fast@{T0_NS // 1000}"
    a = list(tr.ids).index("a")
    np.testing.assert_allclose(tr.x[a], 10 + 10 * 0.5 * np.arange(10))  # as recorded, not interpolated
    assert loaded.report["tracks"]["snapshots"] == 50  # type: ignore[index]


def test_select_frames_on_jittery_times() -> None:
    t = np.cumsum([0, 480_000, 520_000, 499_000, 100_000, 400_000, 460_000])
    np.testing.assert_array_equal(select_frames(t, 500_000, 50_000), [1, 1, 1, 1, 0, 1, 1])


def test_entity_timestamps_parked_flags_and_frames_through_tf(tmp_path: Path) -> None:
    snaps = []
    tfs = []
    for k in range(8):
        t = T0_NS + k * 500_000_000
        stamp = t - 20_000_000  # entity timestamps 20 ms before the message
        boxes = [
            Box("world", 10.0 + k, 0.0, timestamp_ns=stamp, parked="true"),
            Box("local", 2.0, 0.0, yaw=0.0, frame_id="base_link", timestamp_ns=stamp, parked="maybe"),
            Box("lost", 1.0, 1.0, frame_id="lidar_top", timestamp_ns=stamp),
        ]
        snaps.append((t, boxes))
    for j in range(8 * 20):  # ego at 20 Hz driving north from (100, 0), heading +y
        t = T0_NS - 100_000_000 + j * 25_000_000
        tfs.append((t, "map", "base_link", (100.0, 4.0 * (t - T0_NS) / 1e9, 0.0), np.pi / 2))
    path = write_log(tmp_path / "frames.mcap", Log(snapshots=snaps, transforms=tfs, lane_map=straight_lanes()))
    c = read_log(path)
    res, _ = build_tracks(c.snapshots, c.transforms, TrackConfig())
    tr = res.tracks
    np.testing.assert_array_equal(tr.timestamps_us, (T0_NS + np.arange(8) * 500_000_000 - 20_000_000) // 1000)
    ids = list(tr.ids)
    w, loc, ego = ids.index("world"), ids.index("local"), ids.index("ego")
    assert tr.parked[w].all() and not tr.parked[loc].any()
    assert c.counters["entities_bad_parked_value"] == 8
    assert "lost" not in ids and res.report["unresolved_frames"] == {"lidar_top": 8}
    times_s = (tr.timestamps_us * 1000 - T0_NS) / 1e9
    np.testing.assert_allclose(tr.x[ego], 100.0, atol=1e-9)
    np.testing.assert_allclose(tr.y[ego], 4.0 * times_s, atol=1e-6)  # interpolated between 20 Hz transforms
    np.testing.assert_allclose(tr.yaw[ego], np.pi / 2, atol=1e-9)
    # 'local' is 2 m ahead of the ego: north of it, heading north
    np.testing.assert_allclose(tr.x[loc], 100.0, atol=1e-6)
    np.testing.assert_allclose(tr.y[loc], 4.0 * times_s + 2.0, atol=1e-6)
    np.testing.assert_allclose(tr.yaw[loc], np.pi / 2, atol=1e-9)
    assert tr.is_ego.tolist() == [i == ego for i in range(len(ids))]


@settings(max_examples=40, deadline=None)
@given(
    n=st.integers(2, 6),
    seed=st.integers(0, 10_000),
    step_s=st.sampled_from([0.1, 0.5]),
    drop=st.sampled_from([0.0, 0.0, 0.1, 0.3]),
)
def test_association_never_merges_separated_objects(n: int, seed: int, step_s: float, drop: float) -> None:
    rng = np.random.default_rng(seed)
    start = np.stack([np.arange(n) * 8.0, rng.uniform(-1, 1, n)], axis=1)  # >= 6 m apart
    vel = np.zeros((n, 2))
    # one speed: a convoy keeping its 8 m spacing, moving up to 7 m per 0.5 s step (a convoy moving about its
    # spacing per step aliases onto itself: there the tracks fragment)
    vel[:, 0] = rng.uniform(0.0, 14.0)
    t_us, xy, owner = [], [], []
    for k in range(20):
        for i in range(n):
            if rng.random() < drop:
                continue
            t_us.append(int(k * step_s * 1e6))
            xy.append(start[i] + vel[i] * k * step_s + rng.normal(0, 0.05, 2))
            owner.append(i)
    m = len(t_us)
    zeros = np.zeros(m, np.int64)
    labels = _associate(np.array(t_us, np.int64), np.array(xy), np.zeros(m), zeros, np.ones(m, bool), TrackConfig())
    times = np.array(t_us)
    for lab in np.unique(labels):  # hard guarantee: two entities of one snapshot never share a track
        ts = times[labels == lab]
        assert len(ts) == len(np.unique(ts))
    if drop == 0.0:  # fully observed, moving less than the spacing per step: no track ever holds two objects
        for lab in np.unique(labels):
            assert len({owner[j] for j in np.flatnonzero(labels == lab)}) == 1
        assert len(np.unique(labels)) == n  # and nothing fragments


def test_sub_track_names_stay_unique(tmp_path: Path) -> None:
    snaps = []
    for k in range(6):
        t = T0_NS + k * 500_000_000
        boxes = [Box("x", 10 + k, 0.0), Box("x", 10 + k, 20.0), Box("x#1", 50 + k, 40.0)]
        snaps.append((t, boxes))
    c = read_log(write_log(tmp_path / "names.mcap", Log(snapshots=snaps)))
    res, _ = build_tracks(c.snapshots, c.transforms, TrackConfig())
    assert sorted(res.tracks.ids) == ["x#1", "x#1~2", "x#2"]
