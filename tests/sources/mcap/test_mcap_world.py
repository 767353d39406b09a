"""A synthetic world written as MCAP builds into the same samples as the nuScenes build of that world."""

from __future__ import annotations

from pathlib import Path

import numpy as np
import pytest

from goalnet_data.pipeline.build import build_dataset
from goalnet_data.pipeline.config import PipelineConfig
from goalnet_data.shards.dataset import open_dataset
from goalnet_data.shards.manifest import read_manifest
from goalnet_data.sources.mcap.build_source import McapConfig, McapSource
from goalnet_data.sources.synthetic.mcap_writer import write_world_mcap

synthetic_world = pytest.importorskip("goalnet_data.sources.synthetic.world")
nuscenes_writer = pytest.importorskip("goalnet_data.sources.synthetic.nuscenes_writer")
nuscenes_source = pytest.importorskip("goalnet_data.sources.nuscenes.build_source")

SKIP = {"scene_id", "sample_id", "split", "frame_index", "goal_rasters", "map_lane_light"}
POLYGONS = {"map_polygon_xy", "map_polygon_kind"}  # the nuScenes map has crosswalks / drivable area, MCAP none
LIGHT_CHANNELS = 5  # raster channels 5..7 are light states: the MCAP logs carry the simulated ones


def rows(path: Path) -> dict[tuple[int, str], dict[str, object]]:
    return {(int(r["timestamp_us"]), str(r["actor_id"])): r for r in open_dataset(str(path)).read_all().to_pylist()}


def close(a: object, b: object) -> bool:
    if isinstance(a, list) or isinstance(b, list):
        return isinstance(a, list) and isinstance(b, list) and len(a) == len(b) and all(map(close, a, b))
    if isinstance(a, float) and isinstance(b, float):
        return a == b or abs(a - b) <= 1e-4 + 1e-5 * abs(a)
    return a == b


@pytest.fixture(scope="module")
def world(tmp_path_factory: pytest.TempPathFactory) -> Path:
    root = tmp_path_factory.mktemp("world")
    # a seed whose calibrated world has traffic lights near its actors (asserted below)
    cfg = synthetic_world.WorldConfig(num_scenes=1, seed=1, keyframes=20)
    nuscenes_writer.write_nuscenes(cfg, root / "nusc")
    stats = write_world_mcap(cfg, root / "mcap")
    assert stats["scenes"] == 1 and len(stats["files"]) == 1
    write_world_mcap(cfg, root / "n2m", variant="nuscenes2mcap")
    with pytest.raises(ValueError, match="not empty"):
        write_world_mcap(cfg, root / "n2m", variant="nuscenes2mcap")
    return root


def test_mcap_of_a_world_builds_the_samples_of_its_nuscenes_build(world: Path) -> None:
    nusc = nuscenes_source.NuScenesSource(world / "nusc", "v1.0-trainval")
    build_dataset(nusc, world / "out-nusc", PipelineConfig(), workers=1)
    build_dataset(McapSource.from_inputs([world / "mcap"]), world / "out-mcap", PipelineConfig(), workers=2)
    a, b = rows(world / "out-nusc"), rows(world / "out-mcap")
    assert len(a) > 50 and a.keys() == b.keys()
    for k, ra in a.items():
        rb = b[k]
        bad = [c for c in ra if c not in SKIP | POLYGONS and not close(ra[c], rb[c])]
        assert not bad, (k, bad)
        assert rb["map_polygon_xy"] == [] and rb["map_polygon_kind"] == []
        ga, gb = np.asarray(ra["goal_rasters"]), np.asarray(rb["goal_rasters"])
        assert ga.shape == gb.shape
        if ga.size:
            np.testing.assert_allclose(ga[:, :LIGHT_CHANNELS], gb[:, :LIGHT_CHANNELS], atol=1e-5)
    # where the nuScenes build has lights (UNKNOWN, no states), the MCAP build has their simulated states
    lit_a = sum(float(np.asarray(r["goal_rasters"])[:, 7].sum()) for r in a.values() if r["num_goals"])
    lit_b = sum(float(np.asarray(r["goal_rasters"])[:, 5:].sum()) for r in b.values() if r["num_goals"])
    assert lit_a == lit_b
    # per-lane light states likewise: UNKNOWN everywhere in the nuScenes build, the simulated states in the MCAP one
    assert all(v == 0 for r in a.values() for v in r["map_lane_light"])
    # the polygons only the nuScenes map expansion carries (the MCAP lane-map contract has no such layer)
    assert {k for r in a.values() for k in r["map_polygon_kind"]} == {0, 1}
    assert lit_b > 0, "the test world must have traffic lights near its actors"
    assert any(v != 0 for r in b.values() for v in r["map_lane_light"])


def test_nuscenes2mcap_variant_builds_with_map_root(world: Path) -> None:
    src = McapSource.from_inputs([world / "n2m"], McapConfig(map_root=str(world / "n2m" / "maps")))
    assert all(k.startswith("nuscenes-scene-") for k in src.scene_keys())
    build_dataset(src, world / "out-n2m", PipelineConfig(), workers=1)
    m = read_manifest(world / "out-n2m").raw
    assert m["skipped"] == [] and m["rows"] > 0
    for rep in m["ingest_reports"].values():
        assert rep["map"]["source"].startswith("nuScenes map expansion")
        assert {c["topic"] for c in rep["channels_skipped"]} == {"/semantic_map"}
        assert rep["tracks"]["id_collisions"]["snapshots_with_collisions"] >= 0
