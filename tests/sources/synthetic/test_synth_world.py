import numpy as np
import pytest

from goalnet_data.scene import AgentCategory
from goalnet_data.sources.synthetic import CityStyle, World, WorldConfig, generate_world


@pytest.fixture(scope="module", params=[CityStyle.GRID, CityStyle.ORGANIC])
def world(request: pytest.FixtureRequest) -> World:
    return generate_world(WorldConfig(style=request.param, num_scenes=8, seed=1))


def _lane_distance(world: World, xy: np.ndarray) -> np.ndarray:
    graph = world.lane_graph
    out = np.empty(len(xy))
    for i, (x, y) in enumerate(xy):
        near = graph.lanes_within(float(x), float(y), 6.0)
        out[i] = near.distance_m.min() if len(near.indices) else np.inf
    return out


def test_same_config_same_world() -> None:
    a = generate_world(WorldConfig(num_scenes=2, seed=5))
    b = generate_world(WorldConfig(num_scenes=2, seed=5))
    c = generate_world(WorldConfig(num_scenes=2, seed=6))
    for sa, sb in zip(a.scenes, b.scenes, strict=True):
        for f in ("ids", "x", "y", "yaw", "valid", "timestamps_us"):
            np.testing.assert_array_equal(getattr(sa.scene.tracks, f), getattr(sb.scene.tracks, f))
    assert not np.array_equal(a.scenes[0].scene.tracks.x[0], c.scenes[0].scene.tracks.x[0])


def test_scene_timeline_is_nuscenes_like(world: World) -> None:
    for sc in world.scenes:
        tr = sc.scene.tracks
        assert tr.num_frames == 40
        dt = np.diff(tr.timestamps_us) / 1e6
        assert np.all(np.abs(dt - 0.5) < 0.01)
        assert tr.is_ego.sum() == 1 and tr.valid[tr.is_ego].all()
        assert len(set(tr.ids.tolist())) == tr.num_agents
        assert sc.scene.map_name == world.network.map_name
    assert {sc.split for sc in world.scenes} == {"train", "train_val", "val"}
    assert len({sc.name for sc in world.scenes}) == len(world.scenes)


def test_agent_mix(world: World) -> None:
    cats: set[AgentCategory] = set()
    parked = 0
    for sc in world.scenes:
        cats |= set(sc.scene.tracks.categories())
        parked += int(sc.scene.tracks.parked.any(axis=1).sum())
    assert {AgentCategory.CAR, AgentCategory.PEDESTRIAN, AgentCategory.BICYCLE} <= cats
    assert parked > 0
    mean_ann = np.mean([s.scene.tracks.valid.sum() / s.scene.tracks.num_frames for s in world.scenes])
    assert mean_ann > 12  # annotated agents per keyframe


def test_moving_vehicles_follow_lanes_unless_marked(world: World) -> None:
    on, off_max, n_moving, n_off = [], [], 0, 0
    for sc in world.scenes:
        tr, info = sc.scene.tracks, sc.info
        for a in range(tr.num_agents):
            cat = AgentCategory(int(tr.category[a]))
            if not cat.is_vehicle or tr.parked[a].any() or tr.is_ego[a]:
                continue
            v = tr.valid[a]
            xy = tr.xy()[a][v]
            if len(xy) < 4 or np.hypot(*(xy[-1] - xy[0])) < 3.0:
                continue
            n_moving += 1
            d = _lane_distance(world, xy)
            if info.map_compliant[a]:
                on.append(d)
            else:
                n_off += 1
                off_max.append(d.max())
    d_on = np.concatenate(on)
    assert np.mean(d_on < 0.4) > 0.93  # on a centerline up to annotation noise ...
    assert d_on.max() < 3.5 / 2 + 0.3  # ... or between two lanes while changing lanes
    assert n_moving > 50
    assert 0.02 <= n_off / n_moving <= 0.15
    assert np.median(off_max) > 1.0  # they do leave the lane graph


def test_annotation_noise_is_a_few_centimetres(world: World) -> None:
    jitter = []
    for sc in world.scenes:
        tr = sc.scene.tracks
        for a in np.flatnonzero(tr.parked.any(axis=1)):
            v = tr.valid[a]
            if v.sum() >= 5:
                jitter.append(np.std(tr.x[a][v]))
    assert 0.015 < float(np.median(jitter)) < 0.08


def test_speeds_are_plausible(world: World) -> None:
    for sc in world.scenes:
        tr = sc.scene.tracks
        both = tr.valid[:, 1:] & tr.valid[:, :-1]
        speed = np.hypot(np.diff(tr.x, axis=1), np.diff(tr.y, axis=1)) / 0.5
        assert speed[both].max() < 22.0


def test_scene_names_follow_the_devkit_split_lists_then_overflow() -> None:
    from goalnet_data.sources.synthetic.world import scene_names

    names = scene_names(1400)
    assert len({n for n, _ in names}) == 1400
    assert names[:3] == [("scene-0301", "train"), ("scene-0001", "train_val"), ("scene-0003", "val")]
    splits = [s for _, s in names]
    assert splits.count("train") == 1000 and splits.count("val") == 200
    overflow = [n for n, s in names if s == "val"][150:]
    assert overflow and all(n.startswith("scene-1") and len(n) == 11 for n in overflow)
