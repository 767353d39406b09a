"""Agreement with nuscenes-devkit 1.2.0, run in its own virtualenv (numpy < 2) through devkit_reference.py.

Compared for prediction-split tokens and every annotation of one scene: box yaw against quaternion_yaw
(to 1e-12) and, exactly, PredictHelper past (2 s, 20 s) and future (6 s). Also exactly:
get_prediction_challenge_split for all five splits; discretize_lanes at 1 m for every lane and lane
connector (bit-equal); connectivity outgoing lists; the scene-split lists.
Skipped when the devkit venv is missing (``scripts/ci-devkit-venv.sh`` creates it).
"""

from __future__ import annotations

import json
import subprocess
from pathlib import Path
from typing import Any

import numpy as np
import pytest
from nuscenes_handmade import make_dataroot
from nuscenes_paths import DEVKIT_SCRIPT, REALDATA_MINI, devkit_python, has_realdata

from goalnet_data.sources.nuscenes import NuScenesReader, discretize_lane, load_map, yaw_from_quaternion
from goalnet_data.sources.nuscenes.splits import PREDICTION_SPLITS, split_scene_names

DEVKIT = devkit_python()
needs_devkit = pytest.mark.skipif(
    DEVKIT is None, reason="nuscenes-devkit venv missing: run scripts/ci-devkit-venv.sh (or set GOALNET_DEVKIT_PYTHON)"
)
pytestmark = [needs_devkit]


def run_devkit(*args: str) -> None:
    assert DEVKIT is not None
    out = subprocess.run([str(DEVKIT), str(DEVKIT_SCRIPT), *args], capture_output=True, text=True, timeout=300)
    assert out.returncode == 0, out.stdout + out.stderr


def reference(dataroot: Path, out: Path) -> dict[str, Any]:
    run_devkit("reference", str(dataroot), "v1.0-mini", str(out), "--resolution", "1.0")
    data: dict[str, Any] = json.loads(out.read_text())
    return data


@pytest.fixture(scope="module")
def realdata_ref(tmp_path_factory: pytest.TempPathFactory) -> dict[str, Any]:
    if not has_realdata():
        pytest.skip(f"nuScenes-mini not found at {REALDATA_MINI}")
    return reference(REALDATA_MINI, tmp_path_factory.mktemp("devkit") / "ref.json")


def compare(reader: NuScenesReader, ref: dict[str, Any]) -> dict[str, int]:
    """Assert equality everywhere; return how much was compared."""
    for split in PREDICTION_SPLITS:
        ours = ["_".join(p) for v in reader.prediction_tokens(split, present_only=False).values() for p in v]
        assert ours == ref["splits"][split], split
    for agent in ref["agents"]:
        inst, sample = agent["instance"], agent["sample"]
        ann = reader.annotation_index(inst, sample)
        rotation = reader.tables.annotations.rotation[ann]
        assert float(yaw_from_quaternion(rotation)) == pytest.approx(agent["yaw"], abs=1e-12)
        for ours, theirs in (
            (reader.past_for_agent(inst, sample, 2), agent["past_2s"]),
            (reader.future_for_agent(inst, sample, 6), agent["future_6s"]),
            (reader.past_for_agent(inst, sample, 20), agent["past_20s"]),
        ):
            np.testing.assert_array_equal(ours, np.array(theirs, dtype=np.float64).reshape(-1, 2))
        assert agent["past_shape"] == ([0] if len(agent["past_2s"]) == 0 else [len(agent["past_2s"]), 2])
    n_lanes = n_points = 0
    for name, m in ref["maps"].items():
        ours_map = load_map(reader.dataroot, name)
        assert set(m["lanes"]) == set(ours_map.arclines)
        for token, poses in m["lanes"].items():
            mine = discretize_lane(ours_map.arclines[token], m["resolution"])
            theirs = np.array(poses, dtype=np.float64).reshape(-1, 3)
            assert np.array_equal(mine, theirs), token  # bit for bit
            n_lanes += 1
            n_points += len(theirs)
        assert {t: list(v) for t, v in ours_map.outgoing.items() if t in m["outgoing"]} == m["outgoing"]
    return {"agents": len(ref["agents"]), "lanes": n_lanes, "points": n_points}


@pytest.mark.realdata
def test_agrees_with_devkit_on_nuscenes_mini(realdata_ref: dict[str, Any]) -> None:
    counts = compare(NuScenesReader(REALDATA_MINI, "v1.0-mini"), realdata_ref)
    assert counts["agents"] > 1000 and counts["lanes"] == 2754


def test_agrees_with_devkit_on_the_hand_made_dataroot(tmp_path: Path) -> None:
    make_dataroot(tmp_path / "root")
    ref = reference(tmp_path / "root", tmp_path / "ref.json")
    counts = compare(NuScenesReader(tmp_path / "root"), ref)
    assert counts["lanes"] == 3 and counts["agents"] >= 6


def test_scene_split_lists_equal_the_devkit(tmp_path: Path) -> None:
    run_devkit("splits", str(tmp_path / "splits.json"))
    theirs = json.loads((tmp_path / "splits.json").read_text())
    assert {k: list(v) for k, v in split_scene_names().items()} == {k: v for k, v in theirs.items() if k != "_comment"}
