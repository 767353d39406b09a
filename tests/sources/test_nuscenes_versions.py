"""nuScenes-format dataroots under any version name (issue 11 item 2)."""

from __future__ import annotations

import json
import re
import shutil
from pathlib import Path

import pytest

from goalnet_data.cli import main
from goalnet_data.errors import GoalnetError, SourceFormatError
from goalnet_data.shards.dataset import open_dataset
from goalnet_data.sources.nuscenes.build_source import NuScenesSource, embedded_dataroot
from goalnet_data.sources.nuscenes.versions import resolve_version, tables_folders


@pytest.fixture
def root(tmp_path: Path) -> Path:
    out = tmp_path / "ns"
    shutil.copytree(embedded_dataroot(), out)
    return out


@pytest.mark.parametrize("name", ["v1.01-train", "v1.0-tricky", "T4-dataset_2024"])
def test_any_version_name_is_read_and_is_the_default(root: Path, name: str) -> None:
    (root / "v1.0-mini").rename(root / name)
    assert tables_folders(root) == [name]
    default = NuScenesSource(root)
    named = NuScenesSource(root, name)
    assert default.version == named.version == name
    assert default.scene_keys() == named.scene_keys() and len(default.scene_keys()) == 4
    assert default.describe()["version"] == name


def test_several_tables_folders_need_version_and_are_listed(root: Path) -> None:
    shutil.copytree(root / "v1.0-mini", root / "v1.01-train")
    (root / "not-tables").mkdir()
    several = "several tables folders: v1.0-mini, v1.01-train; pass --version"
    with pytest.raises(SourceFormatError, match=re.escape(several)):
        NuScenesSource(root)
    assert NuScenesSource(root, "v1.01-train").version == "v1.01-train"
    missing = "no such folder in the dataroot; tables folders here: v1.0-mini, v1.01-train"  # not-tables is none
    with pytest.raises(SourceFormatError, match=re.escape(missing)):
        NuScenesSource(root, "v1.0-trainval")
    with pytest.raises(SourceFormatError, match=r"the folder has no scene\.json"):
        NuScenesSource(root, "not-tables")


@pytest.mark.parametrize("bad", ["../ns", "", ".", "..", "a/b", ".hidden"])
def test_a_version_cannot_leave_the_dataroot(root: Path, bad: str) -> None:
    with pytest.raises(SourceFormatError, match="a version is the name of one folder"):
        resolve_version(root, bad)


def test_empty_dataroot_is_a_clear_error(tmp_path: Path) -> None:
    with pytest.raises(SourceFormatError, match="no tables folder"):
        resolve_version(tmp_path, None)


def test_prediction_split_applies_where_the_split_file_covers_the_scenes(root: Path) -> None:
    (root / "v1.0-mini").rename(root / "v1.01-train")
    src = NuScenesSource(root, None, "prediction:train")
    ref = NuScenesSource(embedded_dataroot(), "v1.0-mini", "prediction:train")
    assert src.scene_keys() == ref.scene_keys() and src.scene_keys()
    # a split file that covers none of this version's scenes is an error, not an empty dataset
    pred = root / "maps" / "prediction" / "prediction_scenes.json"
    data = json.loads(pred.read_text())
    pred.write_text(json.dumps({f"other-{k}": v for k, v in data.items()}))
    with pytest.raises(GoalnetError, match=re.escape("prediction split 'train' covers no scene of v1.01-train")):
        NuScenesSource(root, None, "prediction:train")


@pytest.mark.slow
def test_build_right_after_synth_needs_no_version(tmp_path: Path, capsys: pytest.CaptureFixture[str]) -> None:
    data = tmp_path / "synth"
    assert main(["synth", "--out", str(data), "--scenes", "1", "--seed", "3"]) == 0
    assert tables_folders(data) == ["v1.0-trainval"]
    out = tmp_path / "ds"
    assert main(["build", "--source", "nuscenes", "--dataroot", str(data), "--out", str(out), "--workers", "1"]) == 0
    assert "built" in capsys.readouterr().out
    assert open_dataset(str(out)).manifest.raw["source"]["version"] == "v1.0-trainval"
