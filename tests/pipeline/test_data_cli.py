"""goalnet-data inspect / validate / render through the CLI entry point."""

from __future__ import annotations

import json
from pathlib import Path

import pytest

from goalnet_data.cli import main
from goalnet_data.pipeline.build import build_dataset
from goalnet_data.pipeline.config import BuildOptions, PipelineConfig
from goalnet_data.testing import ToySource


@pytest.fixture(scope="module")
def dataset(tmp_path_factory: pytest.TempPathFactory) -> Path:
    out = tmp_path_factory.mktemp("cli") / "ds"
    build_dataset(ToySource(2), out, PipelineConfig(build=BuildOptions(shard_max_rows=200)))
    return out


def test_inspect_json(dataset: Path, capsys: pytest.CaptureFixture[str]) -> None:
    assert main(["inspect", str(dataset), "--json", "--rows", "2"]) == 0
    info = json.loads(capsys.readouterr().out)
    assert info["rows"] > 0 and info["shards"] >= 1
    assert info["schema"]["name"] == "goalnet.actor_sample"
    assert len(info["rows_preview"]) == 2 and "goals_per_actor_mean" in info["statistics"]


def test_inspect_text_and_missing_dataset(dataset: Path, tmp_path: Path, capsys: pytest.CaptureFixture[str]) -> None:
    assert main(["inspect", str(dataset)]) == 0
    assert "goals_per_actor_mean" in capsys.readouterr().out
    assert main(["inspect", str(tmp_path)]) == 1
    assert "no manifest" in capsys.readouterr().err


def test_validate_exit_codes(dataset: Path, tmp_path: Path, capsys: pytest.CaptureFixture[str]) -> None:
    import shutil

    assert main(["validate", str(dataset)]) == 0
    assert "OK" in capsys.readouterr().out
    copy = tmp_path / "copy"
    shutil.copytree(dataset, copy)
    next((copy / "shards").glob("*.arrow")).unlink()
    assert main(["validate", str(copy)]) == 1
    assert "missing" in capsys.readouterr().out


def test_render_png(dataset: Path, tmp_path: Path, capsys: pytest.CaptureFixture[str]) -> None:
    import cv2

    out = tmp_path / "r.png"
    assert main(["render", str(dataset), "--sample", "toy-0-s8", "--actor", "car_3", "--out", str(out)]) == 0
    img = cv2.imread(str(out))
    assert img is not None and img.shape[0] > 100 and img.shape[1] > 100
    assert (img != 255).any()
    assert main(["render", str(dataset), "--sample", "nope", "--out", str(out)]) == 1
    assert "no row with sample_id" in capsys.readouterr().err


def test_inspect_prints_the_dataset_id_and_validate_pins_it(dataset: Path, capsys: pytest.CaptureFixture[str]) -> None:
    from goalnet_data.shards.manifest import read_manifest

    dataset_id = read_manifest(dataset).dataset_id
    assert main(["inspect", str(dataset)]) == 0
    assert f"dataset id  {dataset_id}" in capsys.readouterr().out
    assert main(["inspect", str(dataset), "--json"]) == 0
    assert json.loads(capsys.readouterr().out)["dataset_id"] == dataset_id
    assert main(["validate", str(dataset), "--expect-id", dataset_id]) == 0
    assert dataset_id in capsys.readouterr().out
    assert main(["validate", str(dataset), "--expect-id", "gds-" + "0" * 32]) == 1
    assert "FAIL" in capsys.readouterr().out


def test_build_allow_empty_flag(
    tmp_path: Path, capsys: pytest.CaptureFixture[str], monkeypatch: pytest.MonkeyPatch
) -> None:
    from goalnet_data.sources import registry

    # every source the build CLI creates (through the registry) is a toy whose only scene is broken
    monkeypatch.setattr(registry.SourcePlugin, "create", lambda self, options: ToySource(1, broken=(0,)))
    out = tmp_path / "e"
    assert main(["build", "--source", "nuscenes", "--out", str(out), "--workers", "1"]) == 1
    err = capsys.readouterr().err
    assert "0 rows" in err and "deliberately broken" in err and len(err.strip().splitlines()) == 1
    assert main(["build", "--source", "nuscenes", "--out", str(out), "--workers", "1", "--allow-empty"]) == 0
    assert (out / "manifest.json").is_file()
