"""A small default synthetic world moves like real nuScenes-mini: the calibration bands of issue #15."""

from __future__ import annotations

import os
from pathlib import Path

import numpy as np
import pytest

from goalnet_data.pipeline.build import build_dataset
from goalnet_data.pipeline.config import load_pipeline
from goalnet_data.realism.bands import check, reference_statistics, scene_goal_range
from goalnet_data.realism.features import dataset_features
from goalnet_data.shards.dataset import open_dataset
from goalnet_data.sources.nuscenes.build_source import NuScenesSource
from goalnet_data.sources.synthetic import WorldConfig
from goalnet_data.sources.synthetic.calibration import REAL_GOALS_RANGE, REAL_TARGETS
from goalnet_data.sources.synthetic.network import CityStyle
from goalnet_data.sources.synthetic.nuscenes_writer import write_nuscenes

REPO = Path(__file__).resolve().parents[3]
REALDATA_MINI = Path(os.environ.get("GOALNET_NUSCENES_MINI", REPO.parent / "shared" / "realdata" / "nuscenes-mini"))

SCENES = 8
SLACK = 1.5
"""8 scenes (~900 evaluation rows) instead of the 24 the results use: the bands are widened by half."""


@pytest.mark.slow
@pytest.mark.parametrize("style", [CityStyle.GRID, CityStyle.ORGANIC])
def test_small_default_world_is_inside_the_bands(tmp_path: Path, style: CityStyle) -> None:
    """Both cities (the default grid and City 2, organic) stay inside the bands."""
    write_nuscenes(WorldConfig(style=style, num_scenes=SCENES, seed=0), tmp_path / "raw", version="trainval")
    build_dataset(NuScenesSource(tmp_path / "raw", "v1.0-trainval"), tmp_path / "ds", load_pipeline(None), workers=1)
    f = dataset_features(open_dataset(str(tmp_path / "ds")))
    assert f.eval_rows > 500
    results = check(f.values, REAL_TARGETS, REAL_GOALS_RANGE, slack=SLACK)
    assert len(results) == 7
    outside = [f"{r.name} {r.value:.3f} not in [{r.low:.3f}, {r.high:.3f}]" for r in results if not r.ok]
    assert not outside, "; ".join(outside)


def test_bands_fail_for_a_slow_queue() -> None:
    slow = {"speed_mps": np.full(100, 1.0), "stopped": np.r_[np.ones(45), np.zeros(55)],
            "displacement_6s_m": np.full(100, 8.0), "turning": np.zeros(100), "num_goals": np.full(100, 2.0)}
    bad = {r.name for r in check(slow, REAL_TARGETS, REAL_GOALS_RANGE, slack=SLACK) if not r.ok}
    assert bad == set(REAL_TARGETS)


@pytest.mark.realdata
@pytest.mark.skipif(not (REALDATA_MINI / "v1.0-mini" / "scene.json").is_file(), reason="no ../shared/realdata")
def test_targets_are_the_real_figures(tmp_path: Path) -> None:
    """The targets written in the calibration docs are what the real nuScenes-mini copy measures."""
    build_dataset(NuScenesSource(REALDATA_MINI, "v1.0-mini"), tmp_path / "ds", load_pipeline(None), workers=1)
    f = dataset_features(open_dataset(str(tmp_path / "ds")))
    real = reference_statistics(f.values)
    for name, value in REAL_TARGETS.items():
        assert real[name] == pytest.approx(value, rel=1e-3, abs=1e-4), name
    assert scene_goal_range(f.values["num_goals"], f.eval_scene_ids) == pytest.approx(REAL_GOALS_RANGE, abs=1e-3)
