"""--source womd on Scenario records written with the wire format: CRC, framing, mapping, targets, build."""

from __future__ import annotations

import os
from pathlib import Path

import numpy as np
import pytest
from womd_files import NUM_STEPS, TRACKS, position, record_bytes, scenario, tfrecord, time_s, unknown_field, valid

from goalnet_data.cli import main
from goalnet_data.geometry.transforms import world_from_actor
from goalnet_data.map.controls import LightState, StopLineType
from goalnet_data.map.lane_graph import LaneType
from goalnet_data.scene.categories import AgentCategory
from goalnet_data.shards.dataset import open_dataset
from goalnet_data.shards.validate import validate_dataset
from goalnet_data.sources import registry
from goalnet_data.sources.womd import crc32c as C
from goalnet_data.sources.womd import scenario as womd_scenario
from goalnet_data.sources.womd.build_source import WomdConfig, WomdSource
from goalnet_data.sources.womd.plugin import CATEGORIES
from goalnet_data.sources.womd.tfrecord import index_file, iter_records


@pytest.fixture
def files(tmp_path: Path) -> Path:
    d = tmp_path / "in"
    d.mkdir()
    lidar = unknown_field(12, os.urandom(2000))  # a field the reader does not declare is skipped
    first = tfrecord(record_bytes(extra=lidar), record_bytes(scenario("s2")))
    (d / "training.tfrecord-00000-of-00002").write_bytes(first)
    (d / "training.tfrecord-00001-of-00002").write_bytes(tfrecord(record_bytes(scenario("s3"))))
    (d / "notes.txt").write_text("not an input")
    return d


def test_crc32c_check_value_and_implementations_agree() -> None:
    assert C.crc32c_python(b"123456789") == 0xE3069283  # RFC 3720 / iSCSI check value
    assert C.crc32c_python(b"") == 0
    rng = np.random.default_rng(0)
    for n in (1, 7, 64, 1000):
        data = rng.integers(0, 256, n, dtype=np.uint8).tobytes()
        assert C.crc32c(data) == C.crc32c_python(data)
        assert C.masked_crc32c(data) == C.masked_crc32c(data, C.crc32c_python)
    # the mask, written out: rotate right by 15 and add the TFRecord constant
    c = C.crc32c_python(b"abc")
    assert C.masked_crc32c(b"abc") == ((((c >> 15) | (c << 17)) & 0xFFFFFFFF) + 0xA282EAD8) % 2**32


def test_framing_round_trip(tmp_path: Path) -> None:
    payloads = [b"", b"x", os.urandom(5000)]
    p = tmp_path / "f.tfrecord"
    p.write_bytes(tfrecord(*payloads))
    idx = index_file(p)
    assert idx.problem is None and [r.length for r in idx.records] == [0, 1, 5000]
    assert list(iter_records(p)) == payloads


def test_keys_inputs_and_describe(files: Path) -> None:
    src = WomdSource([files])
    assert src.scene_keys() == [
        "training.tfrecord-00000-of-00002#0", "training.tfrecord-00000-of-00002#1", "training.tfrecord-00001-of-00002#0"
    ]  # fmt: skip
    d = src.describe()
    assert d["records"] == 3 and d["framing_problems"] == 0 and d["kind"] == "womd"
    plugin = registry.load_plugin("womd")
    assert d["inputs_sha256"] == registry.input_fingerprint(plugin.input_files(src))
    with pytest.raises(ValueError, match="no such file or directory"):
        WomdSource([files / "absent.tfrecord"])
    (files.parent / "empty").mkdir()
    with pytest.raises(ValueError, match=r"no \*\.tfrecord\* files"):
        WomdSource([files.parent / "empty"])


def test_tracks_time_keys_sizes_and_ego(files: Path) -> None:
    sc = WomdSource([files]).load("training.tfrecord-00000-of-00002#0")
    tr = sc.scene.tracks
    assert sc.scene.scene_id == "abc123"
    steps = list(range(0, NUM_STEPS, 5))  # current_time_index 10 is on the grid
    assert tr.timestamps_us.tolist() == [round(time_s(k) * 1e6) for k in steps]
    assert sc.sample_ids[1] == f"abc123@{round(time_s(5) * 1e6)}"
    assert tr.ids.tolist() == [str(t) for t in TRACKS]
    assert tr.is_ego.tolist() == [True] + [False] * 5
    cats = [AgentCategory(int(c)) for c in tr.category]
    assert cats[3] is AgentCategory.PEDESTRIAN and cats[4] is AgentCategory.BICYCLE and cats[1] is AgentCategory.CAR
    for a, tid in enumerate(TRACKS):
        for f, k in enumerate(steps):
            assert tr.valid[a, f] == valid(tid, k)
            if tr.valid[a, f]:
                assert (tr.x[a, f], tr.y[a, f]) == pytest.approx(position(tid, k), abs=1e-6)
                assert tr.length[a, f] == pytest.approx(TRACKS[tid][4], rel=1e-6)
                assert tr.width[a, f] == pytest.approx(TRACKS[tid][5], rel=1e-6)
    assert not tr.parked.any()
    assert set(CATEGORIES) == set(womd_scenario.OBJECT_CATEGORIES) and CATEGORIES == womd_scenario.OBJECT_CATEGORIES


def test_lanes_stop_signs_crosswalks_and_signals(files: Path) -> None:
    scene = WomdSource([files]).load("training.tfrecord-00000-of-00002#0").scene
    g = scene.lanes
    assert g.lane_ids == ("1", "2", "3")
    assert [g.lane_ids[j] for j in g.successors(0)] == ["2"]
    assert LaneType(int(g.lane_type[2])) is LaneType.BIKE and not g.intersection_known.any()
    stops = [s for s in scene.stop_lines if s.type is StopLineType.STOP_SIGN]
    assert [s.id for s in stops] == ["stop_sign_10_lane_2"]
    assert np.allclose(stops[0].polygon.mean(axis=0), [100.0, 0.0])  # on lane 2's point nearest the sign
    assert np.ptp(stops[0].polygon[:, 0]) == pytest.approx(1.0) and np.ptp(stops[0].polygon[:, 1]) == pytest.approx(3.5)
    assert [s.id for s in scene.stop_lines if s.type is StopLineType.PED_CROSSING] == ["crosswalk_11"]
    (light,) = scene.traffic_lights
    assert light.id == "signal_lane_2" and light.lane_ids == ("2",)
    states = [LightState(int(s)) for s in light.states]
    assert states[:40] == [LightState.RED] * 40 and states[40:] == [LightState.GREEN] * (NUM_STEPS - 40)


@pytest.mark.parametrize(("targets", "rows_of"), [("all", {"101", "102", "105"}), ("predict", {"101", "102"}),
                                                  ("interest", {"103"})])  # fmt: skip
def test_targets(files: Path, targets: str, rows_of: set[str]) -> None:
    sc = WomdSource([files], WomdConfig(targets=targets)).load("training.tfrecord-00000-of-00002#0")
    got = {str(sc.scene.tracks.ids[a]) for a in np.flatnonzero(sc.targets.any(axis=0))}
    assert got == rows_of
    assert sc.report is not None and sc.report["tracks_to_predict"] == ["101", "102"]


def test_build_through_the_cli_futures_equal_the_records(files: Path, tmp_path: Path) -> None:
    out = tmp_path / "ds"
    argv = ["build", "--source", "womd", "--input", str(files), "--split", "val", "--out", str(out), "--workers", "1"]
    assert main(argv) == 0
    assert validate_dataset(str(out))[1] == []
    t = open_dataset(str(out)).read_all().to_pydict()
    assert set(t["scene_id"]) == {"abc123", "s2", "s3"} and set(t["split"]) == {"val"}
    times = {round(time_s(k) * 1e6): k for k in range(NUM_STEPS)}
    checked = 0
    for i, actor in enumerate(t["actor_id"]):
        step = times[t["timestamp_us"][i]]
        pose = np.asarray(t["world_from_actor"][i])
        fut = world_from_actor(np.asarray(t["future_xy"][i], dtype=np.float64).reshape(-1, 2), pose)
        ok = np.asarray(t["future_valid"][i], dtype=bool)
        for k in range(12):
            s = step + 5 * (k + 1)
            assert ok[k] == (s < NUM_STEPS and valid(int(actor), s)), (actor, step, k)
            if ok[k]:
                assert np.hypot(*(fut[k] - position(int(actor), s))) < 1e-3
        checked += 1
    assert checked == len(t["actor_id"]) > 100
