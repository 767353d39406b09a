"""Every bad-input rule of the reader: a SourceFormatError naming file, record and field."""

from __future__ import annotations

import json
import math
from collections.abc import Callable
from pathlib import Path
from typing import Any

import pytest
from nuscenes_handmade import MAP_NAME, HandMade, make_dataroot, tok

from goalnet_data.errors import SourceFormatError
from goalnet_data.sources.nuscenes import NuScenesReader, load_map

Mutation = Callable[[HandMade], None]


def edit(table: str, fn: Callable[[list[dict[str, Any]]], None]) -> Mutation:
    def apply(hm: HandMade) -> None:
        rows = hm.read(table)
        fn(rows)
        hm.write(table, rows)

    return apply


def edit_map(fn: Callable[[dict[str, Any]], None]) -> Mutation:
    def apply(hm: HandMade) -> None:
        data = hm.read_map()
        fn(data)
        hm.write_map(data)

    return apply


def setitem(i: int, field: str, value: Any) -> Callable[[list[dict[str, Any]]], None]:
    def fn(rows: list[dict[str, Any]]) -> None:
        rows[i][field] = value

    return fn


def delitem(i: int, field: str) -> Callable[[list[dict[str, Any]]], None]:
    def fn(rows: list[dict[str, Any]]) -> None:
        del rows[i][field]

    return fn


def truncate(table: str) -> Mutation:
    def apply(hm: HandMade) -> None:
        text = hm.table_path(table).read_text()
        hm.table_path(table).write_text(text[: len(text) // 2])

    return apply


def unlink(table: str) -> Mutation:
    return lambda hm: hm.table_path(table).unlink()


A0 = tok("car-A-a0")  # first annotation of car A
S0 = tok("scene-0061-s0")

# (id, mutation, file name, record, field, problem substring)
TABLE_CASES: list[tuple[str, Mutation, str, str, str, str]] = [
    ("missing table", unlink("instance"), "instance.json", "-", "-", "missing table"),
    ("malformed JSON", truncate("sample_annotation"), "sample_annotation.json", "#", "-", "malformed JSON"),
    ("dangling sample", edit("sample_annotation", setitem(0, "sample_token", "feed")), "sample_annotation.json", A0,
     "sample_token", "dangling token 'feed'"),
    ("dangling instance", edit("sample_annotation", setitem(0, "instance_token", "feed")), "sample_annotation.json",
     A0, "instance_token", "dangling"),
    ("dangling attribute", edit("sample_annotation", setitem(0, "attribute_tokens", ["feed"])),
     "sample_annotation.json", A0, "attribute_tokens", "dangling"),
    ("dangling prev", edit("sample_annotation", setitem(1, "prev", "feed")), "sample_annotation.json",
     tok("car-A-a1"), "prev", "dangling token 'feed'"),
    ("NaN translation", edit("sample_annotation", setitem(0, "translation", [math.nan, 1.0, 0.0])),
     "sample_annotation.json", A0, "translation", "non-finite"),
    ("inf size", edit("sample_annotation", setitem(0, "size", [1.0, math.inf, 1.0])), "sample_annotation.json", A0,
     "size", "non-finite"),
    ("short translation", edit("sample_annotation", setitem(0, "translation", [1.0, 2.0])), "sample_annotation.json",
     A0, "translation", "3 numbers"),
    ("string rotation", edit("sample_annotation", setitem(0, "rotation", [1.0, 0, 0, "0"])), "sample_annotation.json",
     A0, "rotation", "expected a number"),
    ("missing rotation", edit("sample_annotation", delitem(0, "rotation")), "sample_annotation.json", A0, "rotation",
     "missing"),
    ("duplicate token", edit("sample_annotation", setitem(1, "token", A0)), "sample_annotation.json", A0, "token",
     "duplicate"),
    ("two annotations of one instance in a sample", edit("sample_annotation", setitem(1, "sample_token", S0)),
     "sample_annotation.json", "", "instance_token", "same sample"),
    ("dangling category", edit("instance", setitem(0, "category_token", "feed")), "instance.json", tok("car-A"),
     "category_token", "no such category"),
    ("dangling scene", edit("sample", setitem(0, "scene_token", "feed")), "sample.json", S0, "scene_token",
     "dangling"),
    ("dangling sample next", edit("sample", setitem(0, "next", "feed")), "sample.json", S0, "next", "dangling"),
    ("string timestamp", edit("sample", setitem(0, "timestamp", "1")), "sample.json", S0, "timestamp",
     "expected an integer"),
    ("timestamps not increasing", edit("sample", setitem(1, "timestamp", 1)), "sample.json", tok("scene-0061-s1"),
     "timestamp", "not after"),
    ("dangling log", edit("scene", setitem(0, "log_token", "feed")), "scene.json", tok("scene-0061"), "log_token",
     "no such log"),
    ("dangling first sample", edit("scene", setitem(0, "first_sample_token", "feed")), "scene.json",
     tok("scene-0061"), "first_sample_token", "dangling"),
    ("nbr_samples mismatch", edit("scene", setitem(0, "nbr_samples", 99)), "scene.json", tok("scene-0061"),
     "nbr_samples", "says 99"),
    ("map with dangling log", edit("map", setitem(0, "log_tokens", ["feed"])), "map.json", tok("map"), "log_tokens",
     "no such log"),
    ("sensor data without ego_pose", unlink("ego_pose"), "ego_pose.json", "-", "-", "missing table"),
    ("sample_data with dangling sample", edit("sample_data", setitem(0, "sample_token", "feed")), "sample_data.json",
     "", "sample_token", "dangling"),
    ("dangling ego pose", edit("sample_data", setitem(0, "ego_pose_token", "feed")), "sample_data.json",
     tok(f"{S0}-LIDAR_TOP"), "ego_pose_token", "no such ego_pose"),
    ("NaN ego pose", edit("ego_pose", setitem(0, "translation", [math.nan, 0.0, 0.0])), "ego_pose.json", "",
     "translation", "non-finite"),
    ("log on a missing map", edit("log", setitem(0, "location", "atlantis")), "expansion", "atlantis", "map_name",
     "unknown map"),
]  # fmt: skip


def _node(i: int, field: str, value: Any) -> Callable[[dict[str, Any]], None]:
    def fn(data: dict[str, Any]) -> None:
        data["node"][i][field] = value

    return fn


def _set(path: tuple[Any, ...], value: Any) -> Callable[[dict[str, Any]], None]:
    def fn(data: dict[str, Any]) -> None:
        target = data
        for key in path[:-1]:
            target = target[key]
        target[path[-1]] = value

    return fn


def _del(path: tuple[Any, ...]) -> Callable[[dict[str, Any]], None]:
    def fn(data: dict[str, Any]) -> None:
        target = data
        for key in path[:-1]:
            target = target[key]
        del target[path[-1]]

    return fn


MAP_FILE = f"{MAP_NAME}.json"
MAP_CASES: list[tuple[str, Mutation, str, str, str, str]] = [
    ("lane without arclines", edit_map(_del(("arcline_path_3", "L2"))), MAP_FILE, "L2", "arcline_path_3",
     "lane without arcline paths"),
    ("connector with empty arclines", edit_map(_set(("arcline_path_3", "C1"), []))
     , MAP_FILE, "C1", "arcline_path_3", "lane_connector without arcline paths"),
    ("NaN node", edit_map(_node(0, "x", math.nan)), MAP_FILE, "node-line-0", "x", "non-finite"),
    ("inf radius", edit_map(_set(("arcline_path_3", "C1", 0, "radius"), math.inf)), MAP_FILE, "C1",
     "arcline_path_3[0].radius", "finite"),
    ("NaN start pose", edit_map(_set(("arcline_path_3", "L1", 0, "start_pose"), [0.0, math.nan, 0.0])), MAP_FILE,
     "L1", "arcline_path_3[0].start_pose", "non-finite"),
    ("bad shape", edit_map(_set(("arcline_path_3", "L1", 0, "shape"), "XYZ")), MAP_FILE, "L1",
     "arcline_path_3[0].shape", "expected one of"),
    ("negative segment", edit_map(_set(("arcline_path_3", "L1", 0, "segment_length"), [0, -1, 0])), MAP_FILE, "L1",
     "arcline_path_3[0].segment_length", "negative"),
    ("missing layer", edit_map(_del(("lane_connector",))), MAP_FILE, "-", "lane_connector", "missing layer"),
    ("old version", edit_map(_set(("version",), "1.2")), MAP_FILE, "-", "version", "< 1.3"),
    ("no version", edit_map(_del(("version",))), MAP_FILE, "-", "version", "'1.0' < 1.3"),
    ("dangling polygon", edit_map(_set(("stop_line", 0, "polygon_token"), "feed")), MAP_FILE, "SL1",
     "polygon_token", "no such polygon"),
    ("dangling node", edit_map(_set(("polygon", 1, "exterior_node_tokens", 0), "feed")), MAP_FILE, "poly-rs-int",
     "exterior_node_tokens", "dangling node token"),
    ("unknown stop line type", edit_map(_set(("stop_line", 1, "stop_line_type"), "GIVE_WAY")), MAP_FILE, "SL2",
     "stop_line_type", "unknown type"),
    ("dangling light", edit_map(_set(("stop_line", 0, "traffic_light_tokens"), ["feed"])), MAP_FILE, "SL1",
     "traffic_light_tokens", "no such traffic_light"),
    ("unknown lane type", edit_map(_set(("lane", 0, "lane_type"), "TRAM")), MAP_FILE, "L1", "lane_type",
     "unknown lane type"),
    ("NaN light pose", edit_map(_set(("traffic_light", 0, "pose", "tx"), math.nan)), MAP_FILE, "TL1", "pose.tx",
     "non-finite"),
    ("non-bool intersection", edit_map(_set(("road_segment", 0, "is_intersection"), "yes")), MAP_FILE, "rs-int",
     "is_intersection", "true/false"),
    ("bad connectivity", edit_map(_set(("connectivity", "L1", "outgoing"), "C1")), MAP_FILE, "L1",
     "connectivity.outgoing", "list of tokens"),
    ("malformed map", lambda hm: hm.map_path.write_text('{"version": "1.3", '), MAP_FILE, "-", "-", "malformed JSON"),
]  # fmt: skip


def _check(err: SourceFormatError, file: str, record: str, field: str, problem: str) -> None:
    assert Path(err.path).name == file, err
    assert err.record.startswith(record), err
    assert err.field == field, err
    assert problem in err.problem, err
    assert str(err) == f"{err.path}: record {err.record}: field {err.field}: {err.problem}"


@pytest.mark.parametrize(("mutate", "file", "record", "field", "problem"), [c[1:] for c in TABLE_CASES],
                         ids=[c[0] for c in TABLE_CASES])  # fmt: skip
def test_bad_tables(tmp_path: Path, mutate: Mutation, file: str, record: str, field: str, problem: str) -> None:
    hm = make_dataroot(tmp_path)
    mutate(hm)
    with pytest.raises(SourceFormatError) as info:
        NuScenesReader(tmp_path, "v1.0-mini", chunk_chars=64)  # small chunks: boundaries inside records
    _check(info.value, file, record, field, problem)


@pytest.mark.parametrize(("mutate", "file", "record", "field", "problem"), [c[1:] for c in MAP_CASES],
                         ids=[c[0] for c in MAP_CASES])  # fmt: skip
def test_bad_maps(tmp_path: Path, mutate: Mutation, file: str, record: str, field: str, problem: str) -> None:
    hm = make_dataroot(tmp_path)
    mutate(hm)
    with pytest.raises(SourceFormatError) as info:
        load_map(tmp_path, MAP_NAME)
    _check(info.value, file, record, field, problem)


def test_unknown_version_and_missing_version_folder(tmp_path: Path) -> None:
    make_dataroot(tmp_path)
    with pytest.raises(SourceFormatError) as info:
        NuScenesReader(tmp_path, "v2.0-mini")
    # any folder name is a version (issue 11); a missing one is named, with the tables folders that exist
    _check(info.value, "v2.0-mini", "v2.0-mini", "version", "no such folder in the dataroot; tables folders here: ")
    with pytest.raises(SourceFormatError) as info:
        NuScenesReader(tmp_path, "v1.0-trainval")
    _check(info.value, "v1.0-trainval", "v1.0-trainval", "version", "no such folder")


def test_unknown_map_name(tmp_path: Path) -> None:
    make_dataroot(tmp_path)
    with pytest.raises(SourceFormatError) as info:
        load_map(tmp_path, "atlantis")
    _check(info.value, "expansion", "atlantis", "map_name", f"available: {MAP_NAME}")


@pytest.mark.parametrize(
    ("entry", "field", "problem"),
    [
        ("nounderscore", "entry 0", "expected '<instance>_<sample>'"),
        ("a_b_c", "entry 0", "expected '<instance>_<sample>'"),
        (f"{tok('car-A')}_{tok('scene-0103-s0')}", "entry 0", "is not a sample of scene-0061"),
        (f"{tok('car-B')}_{tok('scene-0061-s0')}", "entry 0", "is not annotated"),
    ],
)
def test_bad_prediction_split(tmp_path: Path, entry: str, field: str, problem: str) -> None:
    make_dataroot(tmp_path)
    path = tmp_path / "maps" / "prediction" / "prediction_scenes.json"
    path.write_text(json.dumps({"scene-0061": [entry]}))
    reader = NuScenesReader(tmp_path)
    with pytest.raises(SourceFormatError) as info:
        reader.prediction_tokens("mini_train")
    _check(info.value, "prediction_scenes.json", "scene-0061", field, problem)


NODE_CASES: list[Any] = [
    {"token": "a", "x": 1.5, "y": -2},
    {"token": "", "x": 0, "y": 0.0},  # an empty token is what the checked reader accepts too
    {"token": "b", "x": True, "y": 1.0},
    {"token": "c", "x": 1.0, "y": "2"},
    {"token": 3, "x": 1.0, "y": 2.0},
    {"x": 1.0, "y": 2.0},
    {"token": "d", "y": 2.0},
    ["token", "x", "y"],
    "node",
    {"token": "e", "x": math.inf, "y": 0.0},
    {"token": "f", "x": -math.nan, "y": 0.0},
    {"token": "g", "x": 2e8, "y": 0.0},
    {"token": "h", "x": 10**400, "y": 0.0},
    {"token": "i", "x": None, "y": 0.0},
]


@pytest.mark.parametrize("case", range(len(NODE_CASES)))
@pytest.mark.parametrize("limit", [1e8, math.inf])
def test_map_nodes_fast_path_equals_the_checked_reader(case: int, limit: float) -> None:
    """``_MapParser._nodes`` (fast path per node) against every node through ``_node_checked`` (the oracle)."""
    import dataclasses as dc
    from pathlib import Path

    from goalnet_data.limits import DEFAULT_LIMITS
    from goalnet_data.sources.nuscenes.map_expansion import _MapParser
    from goalnet_data.sources.nuscenes.records import RecordReader

    parser = _MapParser.__new__(_MapParser)
    parser.path = Path("m.json")
    parser.limits = dc.replace(DEFAULT_LIMITS, max_coordinate_m=limit)
    parser.rd = RecordReader(parser.path)
    parser.data = {"node": [{"token": "ok", "x": 3.0, "y": 4}, NODE_CASES[case]]}

    def outcome(fn: Callable[[], Any]) -> Any:
        try:
            return fn()
        except Exception as exc:
            return type(exc).__name__, str(exc)

    want = outcome(lambda: dict(parser._node_checked(r, i) for i, r in enumerate(parser.data["node"])))
    assert outcome(parser._nodes) == want
