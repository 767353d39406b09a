"""NuScenesReader on the hand-made dataroot: scenes, ego, splits, PredictHelper semantics, maps, test version."""

from __future__ import annotations

import dataclasses
import json
import math
import shutil
from concurrent.futures import ProcessPoolExecutor
from pathlib import Path

import numpy as np
import pytest
from nuscenes_handmade import MAP_NAME, make_dataroot, tok

from goalnet_data.map import LightState, StopLineType
from goalnet_data.scene import AgentCategory
from goalnet_data.sources.nuscenes import (
    EGO_ID,
    AnnotationsUnavailableError,
    NuScenesReader,
    NuScenesScene,
    SceneTables,
    build_scene,
    load_map,
    load_map_cached,
    yaw_from_quaternion,
)
from goalnet_data.sources.nuscenes.annotations import AnnotationTable
from goalnet_data.sources.nuscenes.predict_helper import iterate_annotations


@pytest.fixture
def reader(tmp_path: Path) -> NuScenesReader:
    make_dataroot(tmp_path)
    return NuScenesReader(tmp_path)


def test_scene_construction(reader: NuScenesReader) -> None:
    assert [s.name for s in reader.scenes()] == ["scene-0061", "scene-0103"]
    info = reader.scenes()[0]
    assert (info.token, info.map_name, info.num_samples) == (tok("scene-0061"), MAP_NAME, 6)
    ns = reader.load_scene(info.token)
    tr = ns.scene.tracks
    assert ns.scene.scene_id == info.token and ns.info == info and ns.has_ego
    assert ns.sample_tokens == tuple(tok(f"scene-0061-s{k}") for k in range(6))
    assert ns.frame_of_sample(tok("scene-0061-s3")) == 3
    with pytest.raises(KeyError):
        ns.frame_of_sample("nope")
    np.testing.assert_array_equal(np.diff(tr.timestamps_us), [500_000] * 4 + [660_000])
    assert tr.ids.tolist() == [tok("car-A"), tok("ped-P"), EGO_ID]  # instance-table order, ego last
    assert tr.categories() == [AgentCategory.CAR, AgentCategory.PEDESTRIAN, AgentCategory.CAR]
    np.testing.assert_array_equal(tr.valid[0], [1, 1, 0, 1, 1, 1])
    np.testing.assert_array_equal(tr.valid[1], [0, 1, 1, 0, 0, 0])
    np.testing.assert_array_equal(tr.parked[0], [1, 0, 0, 0, 0, 0])
    np.testing.assert_allclose(tr.x[0], [0, 2, 0, 6, 8, 10])
    np.testing.assert_allclose(tr.y[0], [1, 1.5, 0, 2.5, 3, 3.5])
    np.testing.assert_allclose(tr.yaw[0][tr.valid[0]], 0.05 * np.array([0, 1, 3, 4, 5]), atol=1e-15)
    assert tr.length[0, 0] == 4.5 and tr.width[0, 0] == 1.9  # size is [width, length, height]
    np.testing.assert_array_equal(tr.is_ego, [False, False, True])
    np.testing.assert_allclose(tr.x[2], 10.0 + 5 * np.arange(6))  # the LIDAR_TOP key frame, not CAM_FRONT
    np.testing.assert_allclose(tr.yaw[2], 0.1 * np.arange(6), atol=1e-15)
    assert tr.valid[2].all() and tr.length[2, 0] == 4.08 and tr.width[2, 0] == 1.73
    assert ns.scene.lanes is reader.map(MAP_NAME).lanes


def test_yaw_from_quaternion() -> None:
    for yaw in (-3.0, -1.0, 0.0, 0.5, math.pi / 2, 3.1):
        q = np.array([math.cos(yaw / 2), 0, 0, math.sin(yaw / 2)])
        assert yaw_from_quaternion(q) == pytest.approx(yaw, abs=1e-12)
        assert yaw_from_quaternion(2.5 * q) == pytest.approx(yaw, abs=1e-12)  # the norm does not matter
    pitched = np.array([math.cos(0.2), math.sin(0.2), 0.0, 0.0])  # roll about +x keeps the heading at 0
    assert yaw_from_quaternion(pitched) == pytest.approx(0.0, abs=1e-15)
    assert yaw_from_quaternion(np.zeros((2, 3, 4)) + [1, 0, 0, 0]).shape == (2, 3)


def test_no_sensor_data_means_no_ego(tmp_path: Path) -> None:
    hm = make_dataroot(tmp_path)
    hm.write("sample_data", [])
    reader = NuScenesReader(tmp_path)
    assert not reader.has_ego
    ns = reader.load_scene(tok("scene-0061"))
    assert not ns.has_ego and EGO_ID not in ns.scene.tracks.ids.tolist()
    for table in ("sample_data", "ego_pose", "sensor", "calibrated_sensor"):
        hm.table_path(table).unlink()
    assert not NuScenesReader(tmp_path).has_ego
    assert not NuScenesReader(tmp_path, with_ego=False).has_ego


def _worker(tables: SceneTables) -> tuple[int, int]:
    ns = build_scene(tables, load_map_cached(tables.dataroot, tables.info.map_name))
    return ns.scene.tracks.num_agents, ns.scene.tracks.num_frames


def test_scene_tables_build_in_a_worker_process(reader: NuScenesReader) -> None:
    tables = [reader.scene_tables(s.token) for s in reader.scenes()]
    with ProcessPoolExecutor(max_workers=1) as pool:
        results = list(pool.map(_worker, tables))
    assert results == [(3, 6), (2, 3)]
    with pytest.raises(ValueError, match="is on map"):
        build_scene(tables[0], dataclasses.replace(reader.map(MAP_NAME), name="elsewhere"))


def test_scene_splits(reader: NuScenesReader) -> None:
    assert [s.name for s in reader.scenes("mini_train")] == ["scene-0061"]
    assert [s.name for s in reader.scenes("mini_val")] == ["scene-0103"]
    assert [s.name for s in reader.scenes("train")] == ["scene-0061"]
    assert [s.name for s in reader.scenes("val")] == ["scene-0103"]
    assert reader.scenes("test") == []
    with pytest.raises(ValueError, match="unknown scene split 'bogus'"):
        reader.scenes("bogus")
    assert reader.scene_info("scene-0103") == reader.scene_info(tok("scene-0103"))
    with pytest.raises(KeyError):
        reader.scene_info("scene-9999")


def test_prediction_split(reader: NuScenesReader) -> None:
    car_a, car_b = tok("car-A"), tok("car-B")
    assert reader.prediction_tokens("mini_train") == {
        "scene-0061": [(car_a, tok("scene-0061-s1")), (car_a, tok("scene-0061-s3"))]
    }
    assert reader.prediction_tokens("mini_val") == {"scene-0103": [(car_b, tok("scene-0103-s1"))]}
    assert list(reader.prediction_tokens("train_val")) == ["scene-0061"]  # scene-0001 is not in this version
    full = reader.prediction_tokens("train_val", present_only=False)
    assert list(full) == ["scene-0001", "scene-0061"]  # sorted train names, the first 200
    assert reader.prediction_tokens("train") == {}
    with pytest.raises(ValueError, match="unknown prediction split"):
        reader.prediction_tokens("test")


def test_past_and_future_follow_predict_helper(reader: NuScenesReader) -> None:
    car_a = tok("car-A")
    s = [tok(f"scene-0061-s{k}") for k in range(6)]
    # frame 5 is 0.66 s after frame 4; car A skips frame 2 (its links jump 1 -> 3)
    np.testing.assert_array_equal(reader.past_for_agent(car_a, s[5], 2), [[8, 3], [6, 2.5]])  # 2.16 s > 2.15
    np.testing.assert_array_equal(reader.past_for_agent(car_a, s[4], 2), [[6, 2.5], [2, 1.5], [0, 1]])
    np.testing.assert_array_equal(reader.future_for_agent(car_a, s[0], 6), [[2, 1.5], [6, 2.5], [8, 3], [10, 3.5]])
    np.testing.assert_array_equal(reader.future_for_agent(car_a, s[0], 1), [[2, 1.5]])  # 1.5 s >= 1.15 s
    assert reader.future_for_agent(car_a, s[5], 6).shape == (0, 2)
    assert reader.past_for_agent(car_a, s[3], 0).shape == (0, 2)
    with pytest.raises(ValueError, match="non-negative"):
        reader.past_for_agent(car_a, s[3], -1)
    with pytest.raises(KeyError):
        reader.past_for_agent(car_a, s[2], 2)  # not annotated there


def _table(times_s: list[float]) -> tuple[AnnotationTable, np.ndarray]:
    n = len(times_s)
    idx = np.arange(n, dtype=np.int32)
    table = AnnotationTable(
        token=np.array([f"a{i}".encode() for i in range(n)]), sample=idx, instance=np.zeros(n, np.int32),
        translation=np.zeros((n, 3)), size=np.ones((n, 3)), rotation=np.tile([1.0, 0, 0, 0], (n, 1)),
        attributes=np.zeros(n, np.uint64), prev=idx - 1, next=np.where(idx + 1 < n, idx + 1, -1).astype(np.int32),
    )  # fmt: skip
    return table, (np.array(times_s) * 1e6).astype(np.int64)


def test_buffer_and_count_rules() -> None:
    table, ts = _table([0.0, 1.1, 1.2, 1.3])
    assert iterate_annotations(table, ts, 0, 1.0, "next") == [1]  # 1.1 < 1.15 kept, then 1.2 stops the walk
    table, ts = _table([0.0, 0.5, 1.0, 1.5, 2.0, 2.5, 3.0])
    assert iterate_annotations(table, ts, 6, 2.0, "prev") == [5, 4, 3, 2]  # at most int(2 * 2) = 4
    assert iterate_annotations(table, ts, 0, 1.2, "next") == [1, 2]  # int(2.4) = 2
    assert iterate_annotations(table, ts, 0, 0.0, "next") == []
    with pytest.raises(ValueError):
        iterate_annotations(table, ts, 0, 1.0, "up")


def test_map_rules(reader: NuScenesReader) -> None:
    m = reader.map(MAP_NAME)
    assert reader.map(MAP_NAME) is m  # cached per process
    g = m.lanes
    assert g.lane_ids == ("L1", "L2", "C1") and m.lane_tokens == ("L1", "L2") and m.connector_tokens == ("C1",)
    assert [g.lane_ids[j] for j in g.successors(g.index_of["L1"])] == ["C1"]
    assert [g.lane_ids[j] for j in g.successors(g.index_of["C1"])] == ["L2"]
    np.testing.assert_array_equal(g.is_intersection, [False, False, True])
    assert g.intersection_known.all()
    assert g.length_m[g.index_of["C1"]] == pytest.approx(5 * math.pi, abs=1e-3)  # chords: -h^3 / (24 R^2) each
    assert np.hypot(*np.diff(g.centerline(g.index_of["C1"]), axis=0).T).max() <= 0.25
    assert [(s.id, s.type) for s in m.stop_lines] == [
        ("SL1", StopLineType.TRAFFIC_LIGHT),
        ("SL2", StopLineType.STOP_SIGN),
    ]
    (light,) = m.traffic_lights
    assert light.id == "TL1" and light.lane_ids == ("C1",)
    np.testing.assert_array_equal(light.position, [52.0, -4.0])
    assert light.state_at(0) is LightState.UNKNOWN
    assert set(m.arclines) == {"L1", "L2", "C1"} and m.outgoing["L1"] == ("C1",)


def test_map_without_road_segments_leaves_lanes_unknown(tmp_path: Path) -> None:
    hm = make_dataroot(tmp_path)
    data = hm.read_map()
    data["road_segment"] = []
    hm.write_map(data)
    g = load_map(tmp_path, MAP_NAME).lanes
    np.testing.assert_array_equal(g.intersection_known, [False, False, True])
    assert g.is_intersection[g.index_of["C1"]]


def test_any_map_name_under_expansion_is_accepted(tmp_path: Path) -> None:
    hm = make_dataroot(tmp_path)
    shutil.copy(hm.map_path, hm.map_path.with_name("test-town.json"))
    logs = hm.read("log")
    logs[0]["location"] = "test-town"
    hm.write("log", logs)
    reader = NuScenesReader(tmp_path)
    assert reader.map_names() == ("test-town",)
    assert reader.load_scene(tok("scene-0061")).scene.map_name == "test-town"


def test_test_version_has_no_annotations(tmp_path: Path) -> None:
    hm = make_dataroot(tmp_path)
    shutil.copytree(hm.vdir, tmp_path / "v1.0-test")
    (tmp_path / "v1.0-test" / "sample_annotation.json").write_text("[]")
    instances = json.loads((tmp_path / "v1.0-test" / "instance.json").read_text())
    assert instances  # the test split keeps the table files, annotations are empty
    reader = NuScenesReader(tmp_path, "v1.0-test")
    assert reader.version == "v1.0-test" and not reader.has_annotations
    ns: NuScenesScene = reader.load_scene(tok("scene-0061"))
    assert ns.scene.tracks.ids.tolist() == [EGO_ID]
    with pytest.raises(AnnotationsUnavailableError, match="no annotations in this version"):
        reader.require_annotations()
    with pytest.raises(AnnotationsUnavailableError):
        reader.future_for_agent(tok("car-A"), tok("scene-0061-s0"), 6)
    with pytest.raises(AnnotationsUnavailableError):
        reader.prediction_tokens("val")


def test_lanes_without_arclines_can_be_bridged_instead(tmp_path: Path) -> None:
    hm = make_dataroot(tmp_path)
    data = hm.read_map()
    del data["arcline_path_3"]["C1"]
    hm.write_map(data)
    m = load_map(tmp_path, MAP_NAME, skip_lanes_without_arclines=True)
    assert m.lanes_without_arclines == ("C1",) and m.lanes.repairs.dropped_lanes == ("C1",)
    g = m.lanes
    assert g.lane_ids == ("L1", "L2")
    assert [g.lane_ids[j] for j in g.successors(g.index_of["L1"])] == ["L2"]  # bridged over C1
    assert m.traffic_lights[0].lane_ids == ()
    reader = NuScenesReader(tmp_path, skip_lanes_without_arclines=True)
    assert reader.load_scene(tok("scene-0061")).scene.lanes.lane_ids == ("L1", "L2")
