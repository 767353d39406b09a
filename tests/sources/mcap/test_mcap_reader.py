"""MCAP reading: compressions, summary-less files, corrupt files, unknown channels and encodings."""

from __future__ import annotations

import zlib
from pathlib import Path

import numpy as np
import pytest
from mcap_logs import T0_NS, Box, Log, moving_cars, straight_lanes, write_log

from goalnet_data.errors import SourceFormatError
from goalnet_data.sources.mcap.build_source import McapConfig, McapSource
from goalnet_data.sources.mcap.probe import probe_log
from goalnet_data.sources.mcap.reader import TimeWindow, read_log
from goalnet_data.sources.mcap.writer import write_scene_mcap
from goalnet_data.testing import toy_scene


def _wrapped(a: np.ndarray) -> np.ndarray:
    return np.abs((a + np.pi) % (2 * np.pi) - np.pi)


@pytest.mark.parametrize("compression", ["zstd", "lz4", "none"])
@pytest.mark.parametrize("summary", [True, False])
def test_scene_round_trips_through_mcap(tmp_path: Path, compression: str, summary: bool) -> None:
    scene = toy_scene(3, 3, 12, 24, seed=3)
    path = write_scene_mcap(tmp_path / "toy.mcap", scene, compression=compression, summary=summary, chunk_size=2048)
    probe = probe_log(path)
    assert probe.has_index is summary
    loaded = McapSource.from_inputs([path]).load("toy")
    got, want = loaded.scene.tracks, scene.tracks
    order = [list(want.ids).index(i) for i in got.ids]
    assert sorted(got.ids) == sorted(want.ids)
    np.testing.assert_array_equal(got.timestamps_us, want.timestamps_us)
    np.testing.assert_array_equal(got.valid, want.valid[order])
    np.testing.assert_allclose(got.x, want.x[order], atol=1e-9)
    np.testing.assert_allclose(got.y, want.y[order], atol=1e-9)
    assert _wrapped(got.yaw - want.yaw[order]).max() < 1e-9
    np.testing.assert_allclose(got.length, want.length[order])
    assert loaded.scene.lanes.lane_ids == scene.lanes.lane_ids
    np.testing.assert_allclose(loaded.scene.lanes.points, scene.lanes.points)
    np.testing.assert_array_equal(loaded.scene.lanes.successor_index, scene.lanes.successor_index)
    assert [s.id for s in loaded.scene.stop_lines] == [s.id for s in scene.stop_lines]
    for a, b in zip(loaded.scene.traffic_lights, scene.traffic_lights, strict=True):
        assert a.lane_ids == b.lane_ids
        np.testing.assert_array_equal(a.states, b.states)
        np.testing.assert_array_equal(a.state_timestamps_us, b.state_timestamps_us)
    report = loaded.report
    assert report is not None and report["indexed"] is summary
    assert report["messages"]["entities"] == int(want.valid.sum())
    assert report["messages"]["deletions_ignored"] == want.num_frames


@pytest.mark.parametrize("summary", [True, False])
def test_unchunked_files(tmp_path: Path, summary: bool) -> None:
    log = Log(snapshots=moving_cars(10), lane_map=straight_lanes())
    path = write_log(tmp_path / "flat.mcap", log, summary=summary, chunked=False)
    assert not probe_log(path).has_index
    loaded = McapSource.from_inputs([path]).load("flat")
    assert loaded.scene.tracks.num_frames == 10 and int(loaded.scene.tracks.valid.sum()) == 20


def test_time_window_keeps_only_its_snapshots(tmp_path: Path) -> None:
    path = write_log(tmp_path / "w.mcap", Log(snapshots=moving_cars(20), lane_map=straight_lanes()))
    lo, hi = T0_NS + 2_000_000_000, T0_NS + 4_000_000_000
    c = read_log(path, window=TimeWindow((lo, hi), (lo, hi)))
    assert c.counters["snapshots"] == 4  # 2.0, 2.5, 3.0, 3.5 s
    assert c.lane_map is not None  # the lane map at log start is read whatever the window


def _toy_file(tmp_path: Path, compression: str = "none") -> Path:
    return write_scene_mcap(tmp_path / "toy.mcap", toy_scene(2, 2, 6, 12), compression=compression)


def test_truncated_file_fails_with_one_line(tmp_path: Path) -> None:
    data = _toy_file(tmp_path, "zstd").read_bytes()
    bad = tmp_path / "truncated.mcap"
    bad.write_bytes(data[: len(data) // 2])
    with pytest.raises(SourceFormatError, match="truncated") as err:
        read_log(bad)
    assert "\n" not in str(err.value) and str(bad) in str(err.value)


def test_bad_magic_fails_with_one_line(tmp_path: Path) -> None:
    data = bytearray(_toy_file(tmp_path).read_bytes())
    data[1:4] = b"XYZ"
    bad = tmp_path / "magic.mcap"
    bad.write_bytes(bytes(data))
    with pytest.raises(SourceFormatError, match="not an MCAP file"):
        probe_log(bad)
    (tmp_path / "text.mcap").write_text("hello, not mcap at all, just some text " * 4)
    with pytest.raises(SourceFormatError, match="not an MCAP file"):
        McapSource.from_inputs([tmp_path / "text.mcap"])


def test_bad_crc_is_detected(tmp_path: Path) -> None:
    path = _toy_file(tmp_path, "none")
    data = bytearray(path.read_bytes())
    marker = b"vehicle.car"  # inside an uncompressed chunk: flipping a byte breaks the chunk CRC only
    at = data.index(marker)
    data[at] ^= 0x01
    assert zlib.crc32(bytes(data)) != zlib.crc32(path.read_bytes())
    bad = tmp_path / "crc.mcap"
    bad.write_bytes(bytes(data))
    with pytest.raises(SourceFormatError, match="CRC"):
        read_log(bad)


def test_unknown_channels_and_encodings_are_skipped_and_listed(tmp_path: Path) -> None:
    log = Log(
        snapshots=moving_cars(12),
        lane_map=straight_lanes(),
        extra=[
            ("/ros1/points", "sensor_msgs/PointCloud2", "ros1msg", "ros1", b"\x00\x01"),
            ("/ros2/tf", "tf2_msgs/msg/TFMessage", "ros2msg", "cdr", b"\x00\x01\x00\x00"),
            ("/idl", "autoware_perception_msgs/msg/TrackedObjects", "ros2idl", "cdr", b"\x00"),
            ("/markers/cdr", "foxglove.SceneUpdate", "ros2msg", "cdr", b"\x00"),
            ("/flat", "foxglove.Grid", "flatbuffer", "flatbuffer", b"\x00"),
            ("/raw", "", "", "cbor", b"\xa0"),
        ],
    )
    path = write_log(tmp_path / "mixed.mcap", log)
    loaded = McapSource.from_inputs([path]).load("mixed")
    assert loaded.report is not None
    skipped = {c["topic"]: c["reason"] for c in loaded.report["channels_skipped"]}
    assert set(skipped) == {"/ros1/points", "/ros2/tf", "/idl", "/markers/cdr", "/flat", "/raw"}
    assert "ROS" in skipped["/ros1/points"] and "only protobuf" in skipped["/markers/cdr"]
    used = {c["topic"]: c["role"] for c in loaded.report["channels_used"]}
    assert used == {"/markers/annotations": "objects", "/map/lanes": "lane_map"}
    assert loaded.scene.tracks.num_agents == 2


def test_log_without_tracked_objects_says_what_it_found(tmp_path: Path) -> None:
    log = Log(lane_map=straight_lanes(), extra=[("/lidar", "sensor_msgs/PointCloud2", "ros1msg", "ros1", b"\x00")])
    path = write_log(tmp_path / "nobjects.mcap", log)
    with pytest.raises(SourceFormatError) as err:
        McapSource.from_inputs([path])
    msg = str(err.value)
    assert "no tracked-object channel" in msg and "/lidar (sensor_msgs/PointCloud2, ros1msg/ros1" in msg
    assert "\n" not in msg


def test_objects_on_another_topic_need_objects_topic(tmp_path: Path) -> None:
    path = write_log(
        tmp_path / "topic.mcap", Log(snapshots=moving_cars(8), lane_map=straight_lanes(), objects_topic="/tracks")
    )
    with pytest.raises(SourceFormatError, match=r"SceneUpdate on /tracks \(pass --objects-topic\)"):
        McapSource.from_inputs([path])
    src = McapSource.from_inputs([path], McapConfig(objects_topic="/tracks"))
    assert src.load("topic").scene.tracks.num_agents == 2


@pytest.mark.parametrize(
    ("mutate", "field"),
    [
        (lambda m: m["lanes"][1].pop("centerline"), "lanes[1].centerline"),
        (lambda m: m["lanes"][0].update(lane_type="TRAM"), "lanes[0].lane_type"),
        (lambda m: m["lanes"][0].update(is_intersection="yes"), "lanes[0].is_intersection"),
        (lambda m: m["lanes"][2].update(centerline=[[0, 0], [1, float("nan")]]), "lanes[2].centerline"),
        (lambda m: m["stop_lines"][0].update(type="STOP"), "stop_lines[0].type"),
        (lambda m: m["traffic_lights"][0].update(position=[1.0]), "traffic_lights[0].position"),
        (lambda m: m.update(frame_id="odom"), "frame_id"),
        (lambda m: m["lanes"].append(dict(m["lanes"][0])), "lanes[].id"),
    ],
)
def test_bad_lane_map_fields_are_named(tmp_path: Path, mutate: object, field: str) -> None:
    lanes = straight_lanes()
    mutate(lanes)  # type: ignore[operator]
    path = write_log(tmp_path / "badmap.mcap", Log(snapshots=moving_cars(6), lane_map=lanes))
    with pytest.raises(SourceFormatError) as err:
        McapSource.from_inputs([path]).load("badmap")
    assert err.value.field == field
    assert f"field {field}:" in str(err.value)


def test_light_states_and_map_repairs(tmp_path: Path) -> None:
    states = [
        (T0_NS, {"states": [{"id": "tl", "state": "RED"}]}),
        (T0_NS + 3_000_000_000, {"states": [{"id": "tl", "state": "GREEN"}, {"id": "ghost", "state": "RED"}]}),
    ]
    path = write_log(
        tmp_path / "lights.mcap", Log(snapshots=moving_cars(12), lane_map=straight_lanes(), light_states=states)
    )
    loaded = McapSource.from_inputs([path]).load("lights")
    (tl,) = loaded.scene.traffic_lights
    assert tl.lane_ids == ("c",)  # 'single' has one point: dropped from the graph, so from the light
    assert (
        tl.state_at(T0_NS // 1000 + 1_000_000).name == "RED" and tl.state_at(T0_NS // 1000 + 4_000_000).name == "GREEN"
    )
    rep = loaded.report["map"]  # type: ignore[index]
    assert rep["repairs"]["dropped_lanes"] == ["single"] and rep["repairs"]["unknown_successors"] == 1
    assert rep["light_lane_ids_dropped"] == 1 and rep["light_states_unknown_ids"] == 1
    assert loaded.scene.lanes.lane_ids == ("a", "b", "c")


def test_missing_lane_map_says_what_it_found(tmp_path: Path) -> None:
    path = write_log(tmp_path / "nomap.mcap", Log(snapshots=moving_cars(6)))
    with pytest.raises(SourceFormatError, match="no usable lane map") as err:
        McapSource.from_inputs([path])
    assert "\n" not in str(err.value)
    info = Log(snapshots=moving_cars(6), metadata={"scene-info": {"location": "boston-seaport"}})
    path = write_log(tmp_path / "nomap2.mcap", info)
    with pytest.raises(SourceFormatError, match="'boston-seaport' needs --map-root"):
        McapSource.from_inputs([path])
    with pytest.raises(SourceFormatError, match=r"boston-seaport.json does not exist \(maps there: none\)"):
        McapSource.from_inputs([path], McapConfig(map_root=str(tmp_path)))


def test_one_bad_log_among_good_ones_is_skipped_on_load(tmp_path: Path) -> None:
    good = write_log(tmp_path / "good.mcap", Log(snapshots=moving_cars(6), lane_map=straight_lanes()))
    bad = write_log(tmp_path / "bad.mcap", Log(snapshots=moving_cars(6)))
    src = McapSource.from_inputs([tmp_path])
    assert src.scene_keys() == ["bad", "good"] and {good.stem, bad.stem} == set(src.scene_keys())
    assert src.load("good").scene.tracks.num_agents == 2
    with pytest.raises(SourceFormatError, match="no usable lane map"):
        src.load("bad")


def test_entities_without_cubes_and_empty_logs(tmp_path: Path) -> None:
    snaps = [(T0_NS + k * 500_000_000, []) for k in range(4)]
    path = write_log(tmp_path / "empty.mcap", Log(snapshots=snaps, lane_map=straight_lanes()))
    with pytest.raises(SourceFormatError, match="4 snapshot"):
        McapSource.from_inputs([path]).load("empty")


def test_box_helper_defaults() -> None:
    assert Box("x", 0, 0).frame_id == "map"
