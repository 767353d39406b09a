"""--source av2 on scenarios written in the AV2 format: layout, timing, keys, categories, map, targets, build."""

from __future__ import annotations

from pathlib import Path

import numpy as np
import pytest
from av2_files import NUM_STEPS, START_NS, TRACKS, map_archive, position, write_scenario

from goalnet_data.cli import main
from goalnet_data.geometry.transforms import world_from_actor
from goalnet_data.map.controls import StopLineType
from goalnet_data.map.lane_graph import LaneType
from goalnet_data.pipeline.build import build_dataset
from goalnet_data.pipeline.config import PipelineConfig
from goalnet_data.scene.categories import AgentCategory
from goalnet_data.shards.dataset import open_dataset
from goalnet_data.shards.validate import validate_dataset
from goalnet_data.sources import registry
from goalnet_data.sources.av2.build_source import Av2Config, Av2Source
from goalnet_data.sources.av2.map_archive import centerline_from_boundaries


@pytest.fixture
def root(tmp_path: Path) -> Path:
    write_scenario(tmp_path / "data" / "val", "sc-a")
    write_scenario(tmp_path / "data" / "train", "sc-b")
    return tmp_path / "data"


def test_layout_splits_and_keys(root: Path) -> None:
    src = Av2Source(root)
    assert src.scene_keys() == ["sc-b", "sc-a"]  # by split folder (train < val), then id
    assert src.describe()["splits"] == ["train", "val"]
    assert Av2Source(root, "val").scene_keys() == ["sc-a"]
    assert Av2Source(root / "train").scene_keys() == ["sc-b"]  # a split folder as the dataroot
    with pytest.raises(ValueError, match="no such split folder; folders here: train, val"):
        Av2Source(root, "test")
    (root.parent / "empty" / "x").mkdir(parents=True)
    with pytest.raises(ValueError, match="no AV2 scenario folders"):
        Av2Source(root.parent / "empty")
    with pytest.raises(ValueError, match="no such directory"):
        Av2Source(root.parent / "absent")
    loaded = src.load("sc-a")
    assert loaded.split == "val" and loaded.scene.scene_id == "sc-a"


def test_timing_keys_and_positions(root: Path) -> None:
    sc = Av2Source(root).load("sc-a")
    tr = sc.scene.tracks
    steps = np.arange(4, NUM_STEPS, 5)  # anchored on the current step 49
    assert tr.num_frames == len(steps) == 22
    want_us = (START_NS + steps * 100_000_000) // 1000
    assert tr.timestamps_us.tolist() == want_us.tolist()
    assert sc.sample_ids[0] == f"sc-a@{want_us[0]}"
    assert tr.ids.tolist() == list(TRACKS)
    a = tr.ids.tolist().index("3")
    for f, step in enumerate(steps):
        first, last = TRACKS["3"][5], TRACKS["3"][6]
        assert tr.valid[a, f] == (first <= step <= last)
        if tr.valid[a, f]:
            x, y, h = position("3", int(step))
            assert (tr.x[a, f], tr.y[a, f], tr.yaw[a, f]) == (x, y, h)
    first = Av2Source(root, config=Av2Config(anchor="first")).load("sc-a").scene.tracks
    assert first.timestamps_us[0] == START_NS // 1000


def test_categories_parked_ego_and_sizes(root: Path) -> None:
    tr = Av2Source(root).load("sc-a").scene.tracks
    cats = dict(zip(tr.ids.tolist(), tr.categories(), strict=True))
    assert cats == {
        "AV": AgentCategory.CAR, "1": AgentCategory.CAR, "2": AgentCategory.CAR, "3": AgentCategory.CAR,
        "4": AgentCategory.PEDESTRIAN, "5": AgentCategory.OTHER, "6": AgentCategory.BUS,
    }  # fmt: skip
    assert tr.is_ego.tolist() == [True] + [False] * 6
    i5 = tr.ids.tolist().index("5")
    assert tr.parked[i5].all() and not tr.parked[np.arange(tr.num_agents) != i5].any()
    i6 = tr.ids.tolist().index("6")
    assert tr.length[i6, -1] > tr.length[1, -1]  # assumed class sizes: a bus is longer than a car
    table = registry.load_plugin("av2").categories()
    assert table["motorcyclist"] is AgentCategory.MOTORCYCLE and table["cyclist"] is AgentCategory.BICYCLE


def test_map_lanes_centerlines_crossings(root: Path) -> None:
    scene = Av2Source(root).load("sc-a").scene
    g = scene.lanes
    assert set(g.lane_ids) == {"100", "101", "200", "201", "300"}
    succ = {g.lane_ids[i]: [g.lane_ids[j] for j in g.successors(i)] for i in range(len(g))}
    assert succ["100"] == ["101"] and succ["101"] == [] and succ["200"] == ["201"]
    assert g.repairs.unknown_successors == 1  # 999 is outside the crop
    inter = dict(zip(g.lane_ids, g.is_intersection.tolist(), strict=True))
    assert inter["101"] and not inter["100"] and g.intersection_known.all()
    types = dict(zip(g.lane_ids, [LaneType(int(t)) for t in g.lane_type], strict=True))
    assert types["200"] is LaneType.BUS and types["300"] is LaneType.BIKE and types["100"] is LaneType.VEHICLE
    bike = g.centerline(g.index_of["300"])  # computed from boundaries at y = -2 and y = -4
    assert np.allclose(bike[:, 1], -3.0) and bike[0, 0] == 0.0 and bike[-1, 0] == pytest.approx(200.0)
    assert len(scene.stop_lines) == 1 and scene.stop_lines[0].type is StopLineType.PED_CROSSING
    assert scene.stop_lines[0].polygon.shape == (4, 2)


def test_centerline_from_boundaries_is_the_midpoint_of_arc_length_resamples() -> None:
    left = np.array([[0.0, 1.0], [10.0, 1.0]])
    right = np.array([[0.0, -1.0], [4.0, -1.0], [10.0, -1.0]])  # uneven vertices, same arc length
    c = centerline_from_boundaries(left, right)
    assert c.shape == (10, 2)
    assert np.allclose(c[:, 0], np.linspace(0, 10, 10)) and np.allclose(c[:, 1], 0.0)


TARGET_CASES = [("all", {"1", "2", "3", "6"}), ("scored", {"1", "2"}), ("focal", {"1"})]


@pytest.mark.parametrize(("targets", "rows_of"), TARGET_CASES)
def test_targets(root: Path, targets: str, rows_of: set[str]) -> None:
    sc = Av2Source(root, config=Av2Config(targets=targets)).load("sc-a")
    ids = sc.scene.tracks.ids
    got = {str(ids[a]) for a in np.flatnonzero(sc.targets.any(axis=0))}
    assert got == rows_of
    assert sc.report is not None and sc.report["focal_track_id"] == "1" and sc.report["scored_track_ids"] == ["1", "2"]


def test_build_through_the_cli_and_futures_equal_the_rows(root: Path, tmp_path: Path) -> None:
    out = tmp_path / "ds"
    argv = ["build", "--source", "av2", "--dataroot", str(root), "--split", "val", "--out", str(out), "--workers", "1"]
    assert main(argv) == 0
    assert validate_dataset(str(out))[1] == []
    table = open_dataset(str(out)).read_all().to_pydict()
    assert set(table["scene_id"]) == {"sc-a"} and set(table["split"]) == {"val"}
    assert set(table["actor_id"]) == {"1", "2", "3", "6"}
    checked = 0
    for i, actor in enumerate(table["actor_id"]):
        step = round((table["timestamp_us"][i] * 1000 - START_NS) / 1e8)
        pose = np.asarray(table["world_from_actor"][i])
        fut = world_from_actor(np.asarray(table["future_xy"][i], dtype=np.float64).reshape(-1, 2), pose)
        ok = np.asarray(table["future_valid"][i], dtype=bool)
        want = [step + 5 * k for k in range(1, 13)]
        first, last = TRACKS[actor][5], TRACKS[actor][6]
        assert ok.tolist() == [first <= s <= last for s in want]
        assert np.abs(fut[ok] - np.array([position(actor, s)[:2] for s in want])[ok]).max(initial=0) < 1e-4
        hist = world_from_actor(np.asarray(table["history_xy"][i], dtype=np.float64).reshape(-1, 2), pose)
        h_ok = np.asarray(table["history_valid"][i], dtype=bool)
        past = [step - 5 * k for k in range(4, -1, -1)]
        assert h_ok.tolist() == [first <= s <= last for s in past]
        assert h_ok[-1]  # the current position
        assert np.abs(hist[h_ok] - np.array([position(actor, s)[:2] for s in past])[h_ok]).max() < 1e-4
        checked += 1
    assert checked == len(table["actor_id"]) > 50
    manifest = open_dataset(str(out)).manifest.raw
    assert manifest["source"]["kind"] == "av2" and manifest["source"]["inputs_sha256"].startswith("sha256:")


def test_fingerprint_is_the_plugins_and_follows_the_map(root: Path) -> None:
    import json

    plugin = registry.load_plugin("av2")
    src = plugin.create(plugin.make_options({"dataroot": str(root)}))
    before = src.describe()["inputs_sha256"]
    assert before == registry.input_fingerprint(plugin.input_files(src))
    m = map_archive()
    m["lane_segments"]["100"]["is_intersection"] = True
    (root / "val" / "sc-a" / "log_map_archive_sc-a.json").write_text(json.dumps(m))
    assert Av2Source(root).describe()["inputs_sha256"] != before


def test_build_dataset_rows_are_deterministic(root: Path, tmp_path: Path) -> None:
    a = build_dataset(Av2Source(root), tmp_path / "a", PipelineConfig(), workers=1)
    b = build_dataset(Av2Source(root), tmp_path / "b", PipelineConfig(), workers=2)
    assert a.rows == b.rows > 0
    ta, tb = open_dataset(str(tmp_path / "a")).read_all(), open_dataset(str(tmp_path / "b")).read_all()
    assert ta.equals(tb)
