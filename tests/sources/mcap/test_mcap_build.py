"""goalnet-data build --source mcap: the same rows as the scene it was written from, windows, the manifest,
nuscenes2mcap logs with --map-root, the CLI."""

from __future__ import annotations

import dataclasses
import json
import sys
from pathlib import Path

import numpy as np
import pyarrow as pa
import pytest

from goalnet_data.cli import main
from goalnet_data.pipeline.build import build_dataset
from goalnet_data.pipeline.config import BuildOptions, PipelineConfig
from goalnet_data.pipeline.source import SourceScene, default_targets
from goalnet_data.scene.scene import Scene
from goalnet_data.shards.dataset import open_dataset
from goalnet_data.shards.manifest import read_manifest
from goalnet_data.sources.mcap.build_source import McapConfig, McapSource
from goalnet_data.sources.mcap.tracks import TrackConfig
from goalnet_data.sources.mcap.writer import write_scene_mcap
from goalnet_data.testing import lane_following_tracks, toy_scene

sys.path.insert(0, str(Path(__file__).resolve().parents[1] / "nuscenes"))
from nuscenes_handmade import MAP_NAME, make_dataroot

PIPE = PipelineConfig(build=BuildOptions(shard_max_rows=10_000))
KEYS = ("timestamp_us", "actor_id")
SKIP = {"scene_id", "sample_id", "frame_index", "split"}


@dataclasses.dataclass(frozen=True)
class SceneList:
    """A SceneSource over given scenes (the reference build)."""

    scenes: tuple[Scene, ...]
    name: str = "scenes"

    def describe(self) -> dict[str, object]:
        return {"kind": self.name, "scenes": [s.scene_id for s in self.scenes]}

    def scene_keys(self) -> list[str]:
        return [s.scene_id for s in self.scenes]

    def load(self, key: str) -> SourceScene:
        scene = next(s for s in self.scenes if s.scene_id == key)
        ids = tuple(f"{key}@{int(t)}" for t in scene.tracks.timestamps_us)
        return SourceScene(scene, ids, default_targets(scene), "train")


def rows(path: Path) -> dict[tuple[int, str], dict[str, object]]:
    table: pa.Table = open_dataset(str(path)).read_all()
    out = {}
    for r in table.to_pylist():
        key = (int(r["timestamp_us"]), str(r["actor_id"]))
        assert key not in out
        out[key] = r
    return out


def assert_close(va: object, vb: object, where: str) -> None:
    if isinstance(va, list):
        assert isinstance(vb, list) and len(va) == len(vb), where
        for x, y in zip(va, vb, strict=True):
            assert_close(x, y, where)
    elif isinstance(va, float):
        assert isinstance(vb, float) and (va == vb or abs(va - vb) <= 1e-4 + 1e-5 * abs(va)), (where, va, vb)
    else:
        assert va == vb, (where, va, vb)


def assert_rows_equal(a: dict[tuple[int, str], dict[str, object]], b: dict[tuple[int, str], dict[str, object]]) -> None:
    assert a.keys() == b.keys() and len(a) > 0
    for k in a:
        for col, va in a[k].items():
            if col not in SKIP:
                assert_close(va, b[k][col], f"{k} {col}")


@pytest.fixture(scope="module")
def toy() -> Scene:
    scene = toy_scene(3, 3, 14, 36, seed=7)
    tr = scene.tracks  # yaw in [-pi, pi) as the convention says (arctan2 gives +pi for westbound cars)
    tracks = dataclasses.replace(tr, yaw=(tr.yaw + np.pi) % (2 * np.pi) - np.pi)
    return dataclasses.replace(scene, scene_id="toy-7", tracks=tracks)


def test_mcap_build_equals_the_scene_it_was_written_from(tmp_path: Path, toy: Scene) -> None:
    ref = tmp_path / "ref"
    build_dataset(SceneList((toy,)), ref, PIPE)
    log = write_scene_mcap(tmp_path / "toy-7.mcap", toy)
    out = tmp_path / "mcap"
    build_dataset(McapSource.from_inputs([log]), out, PIPE, workers=2)
    a, b = rows(ref), rows(out)
    assert_rows_equal(a, b)
    assert {r["sample_id"] for r in b.values()} == {f"toy-7@{t}" for t, _ in b}
    m = read_manifest(out).raw
    rep = m["ingest_reports"]["toy-7"]
    assert rep["target_rows"] == len(b) == m["rows"]
    assert (
        rep["map"]["source"] == "goalnet.LaneMap on /map/lanes" and rep["tracks"]["id_collisions"]["colliding_ids"] == 0
    )
    assert m["source"]["kind"] == "mcap" and m["source"]["inputs"][0]["name"] == "toy-7"


def test_long_logs_are_cut_into_windows_with_the_same_rows(tmp_path: Path) -> None:
    scene = dataclasses.replace(toy_scene(3, 3, 10, 80, seed=2), scene_id="long")  # 40 s
    log = write_scene_mcap(tmp_path / "long.mcap", scene)
    whole = tmp_path / "whole"
    build_dataset(McapSource.from_inputs([log]), whole, PIPE)
    src = McapSource.from_inputs([log], McapConfig(max_scene_s=12.0))
    assert src.scene_keys() == ["long#0", "long#1", "long#2", "long#3"]
    cut = tmp_path / "cut"
    build_dataset(src, cut, PIPE)
    assert_rows_equal(rows(whole), rows(cut))
    assert sorted(read_manifest(cut).raw["ingest_reports"]) == src.scene_keys()


def test_fingerprint_covers_inputs_and_resampling(tmp_path: Path, toy: Scene) -> None:
    log = write_scene_mcap(tmp_path / "toy-7.mcap", toy)
    base = McapSource.from_inputs([log]).describe()
    other = McapSource.from_inputs([log], McapConfig(tracks=TrackConfig(sample_step_s=1.0))).describe()
    assert base != other and other["config"]["tracks"]["sample_step_s"] == 1.0
    json.dumps(base)  # JSON-ready
    write_scene_mcap(log, dataclasses.replace(toy, tracks=lane_following_tracks(toy.lanes, 3, 10, seed=1)))
    assert McapSource.from_inputs([log]).describe()["inputs"] != base["inputs"]


def test_nuscenes2mcap_log_with_map_root(tmp_path: Path) -> None:
    from goalnet_data.sources.nuscenes.map_expansion import load_map

    hm = make_dataroot(tmp_path / "nusc")
    md = load_map(hm.root, MAP_NAME)
    tracks = lane_following_tracks(md.lanes, 6, 16, seed=4, speed_range_mps=(3.0, 6.0))
    tracks = dataclasses.replace(tracks, ids=np.array([f"inst{i}" for i in range(6)]))  # "inst" when cut to 4
    scene = Scene("scene-0061", MAP_NAME, tracks, md.lanes, md.stop_lines, md.traffic_lights)
    log = write_scene_mcap(tmp_path / "nuscenes-scene-0061.mcap", scene, variant="nuscenes2mcap")
    with pytest.raises(Exception, match="needs --map-root"):
        McapSource.from_inputs([log])
    for root in (hm.root / "maps", hm.root):  # the maps folder or the dataroot
        src = McapSource.from_inputs([log], McapConfig(map_root=str(root)))
        loaded = src.load("nuscenes-scene-0061")
        rep = loaded.report
        assert rep is not None and rep["map"]["source"].startswith("nuScenes map expansion")
        assert loaded.scene.map_name == MAP_NAME and loaded.scene.lanes.lane_ids == md.lanes.lane_ids
        assert rep["tracks"]["id_collisions"]["colliding_ids"] == 1
        skipped = {c["topic"] for c in rep["channels_skipped"]}
        assert skipped == {"/semantic_map"}
        assert int(loaded.scene.tracks.valid.sum()) == int(tracks.valid.sum())
        assert list(src.describe()["map_files"]) == [MAP_NAME]  # the map's content is part of the fingerprint


def test_cli_build_and_one_line_failure(tmp_path: Path, toy: Scene, capsys: pytest.CaptureFixture[str]) -> None:
    log = write_scene_mcap(tmp_path / "toy-7.mcap", toy)
    out = tmp_path / "ds"
    argv = ["build", "--source", "mcap", "--input", str(log), "--out", str(out), "--workers", "1", "--no-progress"]
    assert main(argv) == 0
    assert "built" in capsys.readouterr().out and (out / "manifest.json").is_file()
    empty = tmp_path / "empty"
    empty.mkdir()
    assert main(["build", "--source", "mcap", "--input", str(empty), "--out", str(tmp_path / "x")]) == 1
    assert "no .mcap files" in capsys.readouterr().err
    assert main(["build", "--source", "mcap", "--out", str(tmp_path / "x")]) == 1
    assert "--input" in capsys.readouterr().err


def test_windows_follow_the_objects_not_other_channels(tmp_path: Path, toy: Scene) -> None:
    tr = toy.tracks  # objects in 2020, light states at t = 0 (1970): still one scene, not decades of windows
    shifted = dataclasses.replace(tr, timestamps_us=tr.timestamps_us + 1_600_000_000_000_000)
    log = write_scene_mcap(tmp_path / "far.mcap", dataclasses.replace(toy, tracks=shifted))
    src = McapSource.from_inputs([log], McapConfig(max_scene_s=60.0))
    assert src.scene_keys() == ["far"]
    loaded = src.load("far")
    assert loaded.scene.traffic_lights[0].state_timestamps_us[0] == 0 and loaded.targets.any()
