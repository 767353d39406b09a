"""Bad WOMD input: framing, CRCs, wire types, missing and bad fields; one-line errors, skip-and-record."""

from __future__ import annotations

import struct
from collections.abc import Callable
from pathlib import Path
from typing import Any

import pytest
from womd_files import record_bytes, scenario, tfrecord

from goalnet_data.errors import SourceFormatError
from goalnet_data.pipeline.build import build_dataset
from goalnet_data.pipeline.config import PipelineConfig
from goalnet_data.sources.womd.build_source import WomdConfig, WomdSource
from goalnet_data.sources.womd.crc32c import masked_crc32c
from goalnet_data.sources.womd.tfrecord import index_file


def _load_only(path: Path, config: WomdConfig | None = None) -> SourceFormatError:
    src = WomdSource([path], config)
    keys = src.scene_keys()
    with pytest.raises(SourceFormatError) as info:
        for k in keys:
            src.load(k)
    err = info.value
    assert "\n" not in str(err) and str(err).startswith(str(path))
    return err


# --- framing ---------------------------------------------------------------------------------------------------


def _frames(data: bytes) -> Callable[[bytes], bytes]:
    return lambda b: data


FRAMING_CASES: list[tuple[str, Callable[[bytes], bytes], str, str, str]] = [
    ("truncated-header", lambda b: b[:7], "0 (byte 0)", "length", "truncated header"),
    ("truncated-data", lambda b: b[: len(b) // 2], "0 (byte 0)", "data", "truncated"),
    ("no-footer", lambda b: b[:-2], "0 (byte 0)", "data", "truncated"),
    ("length-crc", lambda b: b[:8] + bytes([b[8] ^ 1]) + b[9:], "0 (byte 0)", "length crc", "CRC mismatch"),
    ("data-crc", lambda b: b[:-1] + bytes([b[-1] ^ 0x40]), "0 (byte 0)", "data crc", "CRC mismatch"),
    ("data-bitflip", lambda b: b[:40] + bytes([b[40] ^ 0x08]) + b[41:], "0 (byte 0)", "data crc",
     "CRC mismatch"),
    ("huge-length", lambda b: _header(2**62) + b[12:], "0 (byte 0)", "length", "more than"),
    ("second-record-truncated", lambda b: b + b[:30], "1 (byte", "data", "truncated"),
    ("trailing-garbage", lambda b: b + b"\x01\x02\x03", "1 (byte", "length", "truncated header"),
]  # fmt: skip


def _header(length: int) -> bytes:
    head = struct.pack("<Q", length)
    return head + struct.pack("<I", masked_crc32c(head))


@pytest.mark.parametrize(("damage", "record", "field", "problem"), [c[1:] for c in FRAMING_CASES],
                         ids=[c[0] for c in FRAMING_CASES])  # fmt: skip
def test_bad_framing(tmp_path: Path, damage: Callable[[bytes], bytes], record: str, field: str, problem: str) -> None:
    p = tmp_path / "x.tfrecord"
    p.write_bytes(damage(tfrecord(record_bytes())))
    err = _load_only(p)
    assert err.record.startswith(record) and err.field == field and problem in err.problem, err


def test_record_limit_is_checked_before_reading(tmp_path: Path) -> None:
    p = tmp_path / "x.tfrecord"
    p.write_bytes(tfrecord(record_bytes()))
    err = _load_only(p, WomdConfig(max_record_bytes=1000))
    assert err.field == "length" and "more than 1000" in err.problem
    assert index_file(p, 1000).records == ()


# --- message contents --------------------------------------------------------------------------------------------


def _msg(edit: Callable[[Any], None]) -> bytes:
    m = scenario()
    edit(m)
    return record_bytes(m)


def _raw(data: bytes) -> bytes:
    return data


def _set_state(track: int, step: int, **values: Any) -> Callable[[Any], None]:
    def f(m: Any) -> None:
        st = m.tracks[track].states[step]
        for k, v in values.items():
            setattr(st, k, v)

    return f


def _attr(name: str, value: Any) -> Callable[[Any], None]:
    return lambda m: setattr(m, name, value)


def _clear(name: str) -> Callable[[Any], None]:
    return lambda m: m.ClearField(name)


def _drop_state(m: Any) -> None:
    del m.tracks[2].states[-1]


def _dup_track(m: Any) -> None:
    m.tracks[3].id = m.tracks[1].id


def _timestamps_back(m: Any) -> None:
    m.timestamps_seconds[5] = m.timestamps_seconds[4]


def _predict(m: Any) -> None:
    m.tracks_to_predict.add(track_index=99)


def _signal(m: Any) -> None:
    m.dynamic_map_states[3].lane_states[0].state = 42


def _lane_type(m: Any) -> None:
    m.map_features[0].lane.type = 9


def _nan_lane(m: Any) -> None:
    m.map_features[0].lane.polyline[2].x = float("nan")


def _no_lanes(m: Any) -> None:
    keep = [f for f in m.map_features if not f.HasField("lane")]
    m.ClearField("map_features")
    m.map_features.extend(keep)


def _extra_dynamic(m: Any) -> None:
    for _ in range(5):
        m.dynamic_map_states.add()


MESSAGE_CASES: list[tuple[str, bytes, str, str]] = [
    ("not-protobuf", b"\xff\xff\xff\xff\xff\xff\xff\xff\xff\xff\xff", "-", "not a Scenario message"),
    ("truncated-message", record_bytes()[:-7], "-", "not a Scenario message"),
    # tracks (field 2) holding bytes that are no Track message
    ("bad-nested-message", b"\x12\x03\xff\xff\xff" + record_bytes(), "-", "not a Scenario message"),
    # scenario_id (field 5) sent as a varint: protobuf skips a field of the wrong wire type, so the id is missing
    ("wrong-wire-type", b"\x28\x01" + _msg(_clear("scenario_id")), "scenario_id", "missing"),
    ("missing-id", _msg(_clear("scenario_id")), "scenario_id", "missing"),
    ("no-timestamps", _msg(_clear("timestamps_seconds")), "timestamps_seconds", "0 timestamps"),
    ("non-increasing-time", _msg(_timestamps_back), "timestamps_seconds", "not strictly increasing"),
    ("current-out-of-range", _msg(_attr("current_time_index", 500)), "current_time_index", "outside 0..90"),
    ("sdc-out-of-range", _msg(_attr("sdc_track_index", 17)), "sdc_track_index", "is not a track index"),
    ("no-tracks", _msg(_clear("tracks")), "tracks", "no tracks"),
    ("states-count", _msg(_drop_state), "tracks[2].states", "90 states for 91 timestamps"),
    ("nan-center", _msg(_set_state(1, 4, center_x=float("nan"))), "tracks[1].states[4]", "non-finite"),
    ("inf-heading", _msg(_set_state(1, 4, heading=float("inf"))), "tracks[1].states[4]", "non-finite"),
    ("zero-box", _msg(_set_state(2, 7, length=0.0)), "tracks[2].states[7].length", "not physical"),
    ("duplicate-track", _msg(_dup_track), "tracks.id", "appears twice"),
    ("predict-index", _msg(_predict), "tracks_to_predict[2].track_index", "is not a track index"),
    ("signal-state", _msg(_signal), "dynamic_map_states[3].lane_states[0].state", "unknown state 42"),
    ("too-many-dynamic", _msg(_extra_dynamic), "dynamic_map_states", "96 states for 91 timestamps"),
    ("lane-type", _msg(_lane_type), "map_features[0].lane.type", "unknown lane type 9"),
    ("nan-lane-point", _msg(_nan_lane), "map_features[0].lane.polyline", "non-finite coordinate"),
    ("no-lanes", _msg(_no_lanes), "map_features", "no lanes"),
]


@pytest.mark.parametrize(("data", "field", "problem"), [c[1:] for c in MESSAGE_CASES],
                         ids=[c[0] for c in MESSAGE_CASES])  # fmt: skip
def test_bad_message(tmp_path: Path, data: bytes, field: str, problem: str) -> None:
    p = tmp_path / "x.tfrecord"
    p.write_bytes(tfrecord(data))
    err = _load_only(p)
    assert err.record.startswith("0") and err.field == field and problem in err.problem, err


def test_limits_bound_the_contents(tmp_path: Path) -> None:
    from goalnet_data.sources.womd.scenario import ScenarioLimits

    p = tmp_path / "x.tfrecord"
    p.write_bytes(tfrecord(record_bytes()))
    cases = [
        (ScenarioLimits(max_steps=50), "timestamps_seconds", "expected 1..50"),
        (ScenarioLimits(max_tracks=3), "tracks", "more than 3"),
        (ScenarioLimits(max_points=5), "map_features[0].lane.polyline", "more than 5"),
        (ScenarioLimits(max_features=2), "map_features", "more than 2"),
    ]
    for limits, field, problem in cases:
        err = _load_only(p, WomdConfig(limits=limits))
        assert err.field == field and problem in err.problem, err


def test_broken_records_are_skipped_and_recorded(tmp_path: Path) -> None:
    good = tfrecord(record_bytes(scenario("g1")))
    bad_crc = tfrecord(record_bytes(scenario("b1")))
    bad_crc = bad_crc[:-1] + bytes([bad_crc[-1] ^ 1])
    (tmp_path / "a.tfrecord").write_bytes(good + bad_crc + tfrecord(record_bytes(scenario("g2"))))
    (tmp_path / "b.tfrecord").write_bytes(tfrecord(record_bytes(scenario("g3"))) + good[:50])  # truncated 2nd
    res = build_dataset(WomdSource([tmp_path / "a.tfrecord", tmp_path / "b.tfrecord"]), tmp_path / "out",
                        PipelineConfig(), workers=1)  # fmt: skip
    assert [s["input"] for s in res.skipped] == ["a.tfrecord#1", "b.tfrecord#1"]
    assert "a.tfrecord: record 1 (byte " in res.skipped[0]["reason"]
    assert "field data crc: CRC mismatch" in res.skipped[0]["reason"]
    assert "field data: truncated" in res.skipped[1]["reason"]
    from goalnet_data.shards.dataset import open_dataset

    assert set(open_dataset(str(tmp_path / "out")).read_all().column("scene_id").to_pylist()) == {"g1", "g2", "g3"}
