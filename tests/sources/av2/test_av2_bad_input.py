"""Bad AV2 input: one-line errors naming file, record and column; a broken scenario is skipped and recorded."""

from __future__ import annotations

import json
from collections.abc import Callable
from pathlib import Path
from typing import Any

import pyarrow as pa
import pytest
from av2_files import map_archive, scenario_rows, write_scenario

from goalnet_data.errors import SourceFormatError
from goalnet_data.pipeline.build import build_dataset
from goalnet_data.pipeline.config import PipelineConfig
from goalnet_data.sources.av2.build_source import Av2Source
from goalnet_data.sources.av2.scenario import ScenarioLimits, read_scenario

Rows = dict[str, list[Any]]


def _set(col: str, row: int, value: Any) -> Callable[[Rows], None]:
    def f(r: Rows) -> None:
        r[col][row] = value

    return f


def _drop(col: str) -> Callable[[Rows], None]:
    def f(r: Rows) -> None:
        del r[col]

    return f


def _all(col: str, value: Any) -> Callable[[Rows], None]:
    def f(r: Rows) -> None:
        r[col] = [value] * len(r[col])

    return f


def _dup_row(r: Rows) -> None:
    for v in r.values():
        v.append(v[5])


# (id, mutation of the columns, file, record prefix, column, problem fragment)
PARQUET_CASES: list[tuple[str, Callable[[Rows], None], str, str, str]] = [
    ("missing-column", _drop("position_x"), "schema", "position_x", "required column missing"),
    ("missing-focal-col", _drop("focal_track_id"), "schema", "focal_track_id", "required column missing"),
    ("string-position", _all("position_x", "1.0"), "schema", "position_x", "expected float values"),
    ("float-timestep", _all("timestep", 1.5), "schema", "timestep", "expected int values"),
    ("null-track", _set("track_id", 7, None), "row 7", "track_id", "null value"),
    ("nan-position", _set("position_y", 12, float("nan")), "row 12", "position_y", "non-finite value"),
    ("inf-heading", _set("heading", 3, float("inf")), "row 3", "heading", "non-finite value"),
    ("step-range", _set("timestep", 4, 110), "row 4", "timestep", "outside 0..109"),
    ("negative-step", _set("timestep", 4, -1), "row 4", "timestep", "outside 0..109"),
    ("duplicate-step", _dup_row, "row ", "timestep", "appears twice"),
    ("huge-num-timestamps", _all("num_timestamps", 10**12), "row 0", "num_timestamps", "outside 1..10000"),
    ("zero-num-timestamps", _all("num_timestamps", 0), "row 0", "num_timestamps", "outside 1..10000"),
    ("varying-num", _set("num_timestamps", 9, 111), "row 9", "num_timestamps", "differs within the scenario"),
    ("bad-time-range", _all("end_timestamp", -5.0), "row 0", "start_timestamp", "bad time range"),
    ("nan-start", _all("start_timestamp", float("nan")), "row 0", "start_timestamp", "bad time range"),
    ("category-range", _set("object_category", 2, 7), "row 2", "object_category", "outside 0..3"),
    ("type-changes", _set("object_type", 20, "pedestrian"), "row 20", "object_type", "changes within the track"),
    ("unknown-focal", _all("focal_track_id", "nope"), "row 0", "focal_track_id", "names no track"),
    ("other-scenario", _all("scenario_id", "zzz"), "row 0", "scenario_id", "is not the folder's id"),
]


def _check(err: SourceFormatError, file: str, record: str, field: str, problem: str) -> None:
    assert file in Path(err.path).name, err
    assert err.record.startswith(record), err
    assert err.field == field, err
    assert problem in err.problem, err
    assert "\n" not in str(err) and str(err).startswith(err.path)


@pytest.mark.parametrize(("mutate", "record", "field", "problem"), [c[1:] for c in PARQUET_CASES],
                         ids=[c[0] for c in PARQUET_CASES])  # fmt: skip
def test_bad_scenario_parquet(
    tmp_path: Path, mutate: Callable[[Rows], None], record: str, field: str, problem: str
) -> None:
    rows = scenario_rows("sc")
    mutate(rows)
    write_scenario(tmp_path / "val", "sc", rows)
    with pytest.raises(SourceFormatError) as info:
        Av2Source(tmp_path).load("sc")
    _check(info.value, "scenario_sc.parquet", record, field, problem)


def _truncate(folder: Path) -> None:
    p = folder / "scenario_sc.parquet"
    p.write_bytes(p.read_bytes()[: p.stat().st_size // 2])


def _garbage(folder: Path) -> None:
    (folder / "scenario_sc.parquet").write_bytes(b"PAR1" + b"\x00" * 64)


def _map(edit: Callable[[dict[str, Any]], Any]) -> Callable[[Path], None]:
    def f(folder: Path) -> None:
        m = map_archive()
        edit(m)
        (folder / "log_map_archive_sc.json").write_text(json.dumps(m))

    return f


def _lane(field: str, value: Any) -> Callable[[Path], None]:
    def edit(m: dict[str, Any]) -> None:
        m["lane_segments"]["100"][field] = value

    return _map(edit)


FILE_CASES: list[tuple[str, Callable[[Path], None], str, str, str, str]] = [
    ("truncated-parquet", _truncate, "scenario_sc.parquet", "file", "-", "not a readable parquet file"),
    ("garbage-parquet", _garbage, "scenario_sc.parquet", "file", "-", "not a readable parquet file"),
    ("no-parquet", lambda f: (f / "scenario_sc.parquet").rename(f / "scenario_sc.parquet.bak"),
     "scenario_sc.parquet", "file", "-", "scenario parquet missing"),
    ("no-map", lambda f: (f / "log_map_archive_sc.json").unlink(), "log_map_archive_sc.json", "file", "-",
     "map archive missing"),
    ("truncated-map", lambda f: (f / "log_map_archive_sc.json").write_text(json.dumps(map_archive())[:500]),
     "log_map_archive_sc.json", "file", "-", "not valid JSON"),
    ("map-not-object", lambda f: (f / "log_map_archive_sc.json").write_text("[1, 2]"),
     "log_map_archive_sc.json", "file", "-", "expected a JSON object"),
    ("no-lanes", _map(lambda m: m.pop("lane_segments")), "log_map_archive_sc.json", "file", "lane_segments",
     "missing"),
    ("lane-type", _lane("lane_type", "TRAM"), "log_map_archive_sc.json", "lane_segments[100]", "lane_type",
     "expected one of VEHICLE, BIKE, BUS"),
    ("intersection-type", _lane("is_intersection", "yes"), "log_map_archive_sc.json", "lane_segments[100]",
     "is_intersection", "expected true or false"),
    ("centerline-type", _lane("centerline", "abc"), "log_map_archive_sc.json", "lane_segments[100]",
     "centerline", "expected a list"),
    ("centerline-nan", _lane("centerline", [{"x": 0, "y": 0}, {"x": "NaN", "y": 1}]), "log_map_archive_sc.json",
     "lane_segments[100]", "centerline[1].x", "expected a finite number"),
    ("no-boundaries", _map(lambda m: m["lane_segments"]["300"].pop("left_lane_boundary")),
     "log_map_archive_sc.json", "lane_segments[300]", "left_lane_boundary", "expected a list"),
    ("successor-type", _lane("successors", [{"id": 1}]), "log_map_archive_sc.json", "lane_segments[100]",
     "successors", "expected lane ids"),
    ("crossing-edge", _map(lambda m: m["pedestrian_crossings"]["7"].pop("edge2")), "log_map_archive_sc.json",
     "pedestrian_crossings[7]", "edge2", "expected a list"),
]  # fmt: skip


@pytest.mark.parametrize(("damage", "file", "record", "field", "problem"), [c[1:] for c in FILE_CASES],
                         ids=[c[0] for c in FILE_CASES])  # fmt: skip
def test_bad_files(
    tmp_path: Path, damage: Callable[[Path], None], file: str, record: str, field: str, problem: str
) -> None:
    folder = write_scenario(tmp_path / "val", "sc")
    damage(folder)
    with pytest.raises(SourceFormatError) as info:
        Av2Source(tmp_path).load("sc")
    _check(info.value, file, record, field, problem)


def test_size_limits_are_checked_before_reading(tmp_path: Path) -> None:
    folder = write_scenario(tmp_path / "val", "sc")
    path = folder / "scenario_sc.parquet"
    with pytest.raises(SourceFormatError, match="more than the limit 100"):
        read_scenario(path, ScenarioLimits(max_file_bytes=100))
    with pytest.raises(SourceFormatError, match="rows, more than 10"):
        read_scenario(path, ScenarioLimits(max_rows=10))
    with pytest.raises(SourceFormatError, match="more than 3 tracks"):
        read_scenario(path, ScenarioLimits(max_tracks=3))


def test_integer_track_ids_are_read_as_text(tmp_path: Path) -> None:
    rows = scenario_rows("sc")
    ids = {t: i for i, t in enumerate(dict.fromkeys(rows["track_id"]))}
    rows["track_id"] = [ids[t] for t in rows["track_id"]]
    rows["focal_track_id"] = [ids["1"]] * len(rows["focal_track_id"])
    schema = pa.table(rows).schema
    write_scenario(tmp_path / "val", "sc", rows, schema=schema)
    tr = Av2Source(tmp_path).load("sc").scene.tracks
    assert tr.ids.tolist() == [str(i) for i in range(7)]


def test_a_broken_scenario_is_skipped_and_recorded(tmp_path: Path) -> None:
    write_scenario(tmp_path / "val", "good")
    bad = write_scenario(tmp_path / "val", "bad")
    _truncate_named(bad / "scenario_bad.parquet")
    res = build_dataset(Av2Source(tmp_path), tmp_path / "out", PipelineConfig(), workers=1)
    assert res.rows > 0
    assert [s["input"] for s in res.skipped] == ["bad"]
    reason = res.skipped[0]["reason"]
    assert "scenario_bad.parquet: record file: field -: not a readable parquet file" in reason
    assert "\n" not in reason


def _truncate_named(p: Path) -> None:
    p.write_bytes(p.read_bytes()[:100])
