from __future__ import annotations

import json
from pathlib import Path

import pytest

from goalnet_data.map import LaneType
from goalnet_data.pipeline.config import PipelineConfig, PipelineConfigError, kinematics_of, load_pipeline


def test_paper_pipeline_file_equals_the_code_defaults() -> None:
    p = load_pipeline("goalnet-paper")
    assert p.name == "goalnet-paper"
    assert p.config_hash() == PipelineConfig().config_hash()
    assert p.features.goals.lane_types == (LaneType.VEHICLE, LaneType.BUS)


def test_hash_changes_with_any_value(tmp_path: Path) -> None:
    f = tmp_path / "p.toml"
    f.write_text('name = "wide"\n[goals]\nsearch_radius_m = 3.0\n')
    p = load_pipeline(f)
    assert p.features.goals.search_radius_m == 3.0 and p.name == "wide"
    assert p.config_hash() != PipelineConfig().config_hash()


@pytest.mark.parametrize(
    ("text", "message"),
    [
        ("[goals]\nradius = 2\n", "unknown key 'radius'"),
        ("[nope]\n", "unknown section"),
        ("[goals]\nsearch_radius_m = -1\n", "search_radius_m"),
        ("[goals]\nlane_types = ['TRAM']\n", "unknown lane type"),
        ("[raster]\nalong_cells = 40\n", "shard schema"),
        ("[goals\n", "invalid TOML"),
    ],
)
def test_bad_pipeline_files_name_file_and_key(tmp_path: Path, text: str, message: str) -> None:
    f = tmp_path / "bad.toml"
    f.write_text(text)
    with pytest.raises(PipelineConfigError, match=message) as exc:
        load_pipeline(f)
    assert str(f) in str(exc.value)


def test_missing_pipeline() -> None:
    with pytest.raises(PipelineConfigError, match="not found"):
        load_pipeline("no-such-pipeline")


def test_tracked_pipeline_is_the_paper_pipeline_with_a_fitted_acceleration() -> None:
    import dataclasses
    import tomllib

    tracked, paper = load_pipeline("goalnet-tracked"), load_pipeline("goalnet-paper")
    assert tracked.features.kinematics.acceleration_fit_s == 2.0
    assert dataclasses.replace(tracked.features, kinematics=paper.features.kinematics) == paper.features
    assert tracked.build == paper.build
    root = Path(__file__).resolve().parents[2]
    experiment = tomllib.loads((root / "pipelines" / "experiment_cities.toml").read_text())
    assert experiment["data"]["pipeline"] == "goalnet-tracked"  # the paper experiment builds with it


def test_kinematics_of_a_manifest_config_round_trips_and_is_checked() -> None:
    tracked = load_pipeline("goalnet-tracked")
    got = kinematics_of("m.json", json.loads(json.dumps(tracked.to_dict())))
    assert got == tracked.features.kinematics and got.acceleration_fit_s is not None
    assert kinematics_of("m.json", load_pipeline().to_dict()).acceleration_fit_s is None
    assert kinematics_of("m.json", {"features": {}}) == load_pipeline().features.kinematics
    for bad in ({"features": {"kinematics": {"window": 1}}}, {"features": {"kinematics": {"window_s": -1.0}}},
                {"features": []}, {"features": {"kinematics": 3}}):  # fmt: skip
        with pytest.raises(PipelineConfigError, match=r"^m\.json"):
            kinematics_of("m.json", bad)
