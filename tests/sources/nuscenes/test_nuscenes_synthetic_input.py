"""The reader on datasets written by the synthetic source's nuScenes writer (skipped if that is unavailable)."""

from __future__ import annotations

import json
from pathlib import Path

import numpy as np
import pytest

from goalnet_data.sources.nuscenes import NuScenesReader

synthetic = pytest.importorskip("goalnet_data.sources.synthetic")
writer = pytest.importorskip("goalnet_data.sources.synthetic.nuscenes_writer")


@pytest.fixture(scope="module")
def root(tmp_path_factory: pytest.TempPathFactory) -> Path:
    out = tmp_path_factory.mktemp("synth") / "nuscenes"
    writer.write_nuscenes(synthetic.WorldConfig(num_scenes=3, seed=1), out, version="mini")
    return out


def test_generated_dataset_reads_back(root: Path) -> None:
    reader = NuScenesReader(root, "v1.0-mini")
    anns = json.loads((root / "v1.0-mini" / "sample_annotation.json").read_text())
    scenes = [reader.load_scene(info.token) for info in reader.scenes()]
    assert len(scenes) == len(json.loads((root / "v1.0-mini" / "scene.json").read_text()))
    assert sum(int(ns.scene.tracks.valid[~ns.scene.tracks.is_ego].sum()) for ns in scenes) == len(anns)
    for ns in scenes:
        tr = ns.scene.tracks
        assert ns.has_ego and tr.valid[tr.is_ego].all()
        assert len(ns.scene.lanes) > 0
    for split in ("train", "train_val", "val"):
        reader.prediction_tokens(split)  # every listed (instance, sample) resolves


def test_generated_map_has_controls(root: Path) -> None:
    reader = NuScenesReader(root, "v1.0-mini")
    for name in reader.map_names():
        m = reader.map(name)
        assert m.lanes.repairs.unknown_successors == 0
        assert m.lanes.intersection_known.all()
        assert np.asarray(m.lanes.is_intersection)[len(m.lane_tokens) :].all()
        if m.traffic_lights:
            assert any(light.lane_ids for light in m.traffic_lights)
