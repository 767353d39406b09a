import json
from pathlib import Path

import pytest

from goalnet_data.cli import main


def test_synth_writes_a_dataset_and_stats(tmp_path: Path, capsys: pytest.CaptureFixture[str]) -> None:
    out, stats = tmp_path / "ds", tmp_path / "stats.json"
    code = main(["synth", "--format", "nuscenes", "--out", str(out), "--scenes", "2", "--city", "organic",
                 "--seed", "7", "--stats-json", str(stats)])
    assert code == 0
    printed = capsys.readouterr().out
    assert "scenes      2" in printed and "singapore-onenorth" in printed
    s = json.loads(stats.read_text())
    for key in ("scenes", "samples", "vehicles", "lanes", "intersection_kinds", "non_map_compliant_share"):
        assert key in s
    assert s["scenes"] == 2 and s["samples"] == 80 and s["intersection_kinds"]
    assert sorted(s["scene_splits"].values()) == ["train", "train_val"]
    saved = json.loads((out / "synth_stats.json").read_text())
    assert saved["stats"] == s and saved["config"]["seed"] == 7 and saved["config"]["style"] == "organic"
    assert (out / "maps/expansion/singapore-onenorth.json").exists()


@pytest.mark.parametrize(
    ("args", "message"),
    [
        (["--scenes", "0"], "--scenes must be >= 1, got 0"),
        (["--scenes", "-3"], "--scenes must be >= 1"),
        (["--scenes", "many"], "--scenes must be an integer, got 'many'"),
        (["--seed", "-1"], "--seed must be >= 0"),
        (["--seed", "1.5"], "--seed must be an integer"),
        (["--city", "suburb"], "unknown city style 'suburb' (choose grid or organic)"),
        (["--format", "kitti"], "unknown format 'kitti'"),
        (["--format", "mcap", "--mcap-variant", "ros2"], "unknown MCAP variant 'ros2'"),
        (["--version-name", "a/b"], "invalid version name"),
    ],
)
def test_bad_input_is_one_line(tmp_path: Path, capsys: pytest.CaptureFixture[str], args: list[str],
                               message: str) -> None:
    code = main(["synth", "--out", str(tmp_path / "ds"), "--scenes", "1", *args])
    err = capsys.readouterr().err.strip().splitlines()
    assert code == 2
    assert len(err) == 1 and err[0].startswith("goalnet-data synth: error:") and message in err[0]
    assert not (tmp_path / "ds").exists()


def test_non_empty_output_needs_overwrite(tmp_path: Path, capsys: pytest.CaptureFixture[str]) -> None:
    out = tmp_path / "ds"
    out.mkdir()
    (out / "x").write_text("")
    assert main(["synth", "--out", str(out), "--scenes", "1"]) == 2
    assert "exists and is not empty" in capsys.readouterr().err
    assert main(["synth", "--out", str(out), "--scenes", "1", "--overwrite"]) == 0
    assert not (out / "x").exists()


def test_synth_mcap_hands_the_world_to_the_mcap_writer(tmp_path: Path, capsys: pytest.CaptureFixture[str]) -> None:
    pytest.importorskip("goalnet_data.sources.synthetic.mcap_writer")
    out = tmp_path / "logs"
    assert main(["synth", "--format", "mcap", "--out", str(out), "--scenes", "1", "--seed", "2"]) == 0
    assert "mcap" in capsys.readouterr().out
    assert len(list(out.rglob("*.mcap"))) == 1
