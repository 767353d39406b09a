"""The project's own nuScenes reader reads back what the generator wrote (write -> read -> equal)."""

from pathlib import Path

import numpy as np
import pytest

from goalnet_data.sources.synthetic import CityStyle, WorldConfig, generate_world
from goalnet_data.sources.synthetic.nuscenes_writer import write_nuscenes

reader_mod = pytest.importorskip("goalnet_data.sources.nuscenes.reader")


@pytest.mark.slow
@pytest.mark.parametrize("style", [CityStyle.GRID, CityStyle.ORGANIC])
def test_reader_gets_the_generated_scenes_back(tmp_path: Path, style: CityStyle) -> None:
    config = WorldConfig(style=style, num_scenes=2, seed=21)
    write_nuscenes(config, tmp_path / "ds", version="mini")
    world = generate_world(config)
    reader = reader_mod.NuScenesReader(tmp_path / "ds", "v1.0-mini", centerline_resolution_m=1.0)
    infos = reader.scenes()
    assert [i.name for i in infos] == [s.name for s in world.scenes]
    for info, sc in zip(infos, world.scenes, strict=True):
        got = reader.load_scene(info.token).scene
        want = sc.scene.tracks
        ids = {str(i): k for k, i in enumerate(want.ids)}
        tr = got.tracks
        matched = 0
        for k, i in enumerate(tr.ids):
            j = ids.get(str(i))
            if j is None:
                assert tr.is_ego[k]  # the reader names the ego itself
                j = int(np.flatnonzero(want.is_ego)[0])
            v = tr.valid[k]
            np.testing.assert_array_equal(v, want.valid[j])
            np.testing.assert_array_equal(tr.x[k][v], want.x[j][v])
            np.testing.assert_array_equal(tr.y[k][v], want.y[j][v])
            dyaw = np.mod(tr.yaw[k][v] - want.yaw[j][v] + np.pi, 2 * np.pi) - np.pi
            assert np.abs(dyaw).max() < 1e-9
            assert tr.category[k] == want.category[j]
            matched += 1
        assert matched == want.num_agents
        np.testing.assert_array_equal(tr.timestamps_us, want.timestamps_us)
        lanes, mine = got.lanes, sc.scene.lanes
        assert set(lanes.lane_ids) == set(mine.lane_ids)
        for lid in mine.lane_ids[::7]:
            a, b = lanes.centerline(lanes.index_of[lid]), mine.centerline(mine.index_of[lid])
            np.testing.assert_allclose(a, b, atol=1e-9)
            assert {lanes.lane_ids[x] for x in lanes.successors(lanes.index_of[lid])} == {
                mine.lane_ids[x] for x in mine.successors(mine.index_of[lid])
            }
        assert len(got.stop_lines) == len(sc.scene.stop_lines)
