"""``goalnet-data compare`` end to end, and the report on the real nuScenes-mini copy."""

from __future__ import annotations

import json
import os
from pathlib import Path

import pytest

from goalnet_data.cli import main
from goalnet_data.pipeline.build import build_dataset
from goalnet_data.pipeline.config import BuildOptions, PipelineConfig
from goalnet_data.realism.features import FEATURES
from goalnet_data.testing import ToySource

REPO = Path(__file__).resolve().parents[2]
REALDATA_MINI = Path(os.environ.get("GOALNET_NUSCENES_MINI", REPO.parent / "shared" / "realdata" / "nuscenes-mini"))


@pytest.fixture(scope="module")
def two(tmp_path_factory: pytest.TempPathFactory) -> tuple[Path, Path]:
    base = tmp_path_factory.mktemp("compare")
    cfg = PipelineConfig(build=BuildOptions(shard_max_rows=200))
    build_dataset(ToySource(2), base / "a", cfg, workers=1)
    build_dataset(ToySource(3, num_agents=20), base / "b", cfg, workers=1)
    return base / "a", base / "b"


def test_compare_writes_the_report(two: tuple[Path, Path], tmp_path: Path) -> None:
    a, b = two
    out = tmp_path / "rep"
    assert main(["compare", f"one={a}", f"two={b}", f"same={a}", "--out", str(out), "--reference", "one"]) == 0
    report = json.loads((out / "report.json").read_text())
    assert report["labels"] == ["one", "two", "same"] and sorted(report["datasets"]) == ["one", "same", "two"]
    assert [(p["a"], p["b"]) for p in report["pairs"]] == [("one", "two"), ("one", "same"), ("two", "same")]
    same = report["pairs"][1]["distances"]
    assert all(same[f]["w1"] in (0.0, None) and same[f]["ks"] in (0.0, None) for f in FEATURES)
    assert any(report["pairs"][0]["distances"][f]["ks"] for f in FEATURES)
    # a dataset is inside every band of itself
    assert all(r["ok"] for r in report["calibration"]["bands"]["same"])
    for f in FEATURES:
        png = out / f"cdf_{f}.png"
        assert png.read_bytes()[:8] == b"\x89PNG\r\n\x1a\n"
    md = (out / "report.md").read_text()
    assert "| speed_mps |" in md and "one vs two" in md and "Calibration bands against one" in md


def test_compare_errors(two: tuple[Path, Path], tmp_path: Path, capsys: pytest.CaptureFixture[str]) -> None:
    a, _ = two
    assert main(["compare", str(a), str(a), "--out", str(tmp_path / "x")]) == 1
    assert "labels must be unique" in capsys.readouterr().err
    assert main(["compare", str(tmp_path / "missing"), "--out", str(tmp_path / "x")]) == 1
    assert "no manifest" in capsys.readouterr().err
    assert main(["compare", f"a={a}", "--out", str(tmp_path / "x"), "--reference", "zz"]) == 1
    assert "reference 'zz'" in capsys.readouterr().err
    assert not (tmp_path / "x" / "report.json").exists()


@pytest.mark.realdata
@pytest.mark.skipif(not (REALDATA_MINI / "v1.0-mini" / "scene.json").is_file(), reason="no ../shared/realdata")
def test_real_nuscenes_mini_figures(tmp_path: Path) -> None:
    """The figures issue #15 quotes for the real nuScenes-mini copy (measured on main before this change)."""
    ds = tmp_path / "mini"
    assert main(["build", "--source", "nuscenes", "--dataroot", str(REALDATA_MINI), "--version", "v1.0-mini",
                 "--out", str(ds), "--workers", "1", "--no-progress"]) == 0
    assert main(["compare", str(ds), "--out", str(tmp_path / "rep")]) == 0
    f = json.loads((tmp_path / "rep" / "report.json").read_text())["datasets"]["mini"]
    assert f["eval_rows"] == 1139
    assert f["features"]["speed_mps"]["median"] == pytest.approx(5.9, abs=0.05)
    assert f["features"]["speed_mps"]["p90"] == pytest.approx(13.4, abs=0.05)
    assert f["features"]["stopped"]["mean"] == pytest.approx(0.18, abs=0.005)
    assert f["features"]["displacement_6s_m"]["median"] == pytest.approx(39.4, abs=0.05)
    assert f["features"]["displacement_6s_m"]["p90"] == pytest.approx(85.8, abs=0.05)
