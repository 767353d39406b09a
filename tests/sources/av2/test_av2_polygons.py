"""AV2 pedestrian crossings and drivable areas -> Scene polygons and the rows' map context (hand-made, real)."""

from __future__ import annotations

import os
from pathlib import Path

import numpy as np
import pytest
from av2_files import map_archive, write_scenario

from goalnet_data.errors import SourceFormatError
from goalnet_data.map.controls import StopLineType
from goalnet_data.map_context import MapContextBuilder, PolygonKind
from goalnet_data.sources.av2.build_source import Av2Source
from goalnet_data.sources.av2.map_archive import load_map_archive, parse_drivable_areas

REPO = Path(__file__).resolve().parents[3]
REALDATA = Path(os.environ.get("GOALNET_REALDATA", REPO.parent / "shared" / "realdata"))
SCENARIO = "0a1e6f0a-1817-4a98-b02e-db8c9327d151"


def _archive_with_area() -> dict[str, object]:
    arch = map_archive()
    ring = [{"x": x, "y": y, "z": 0.0} for x, y in ((-5, -6), (205, -6), (205, 8), (-5, 8))]
    arch["drivable_areas"] = {"42": {"id": 42, "area_boundary": ring}}
    return arch


def test_crossings_are_crosswalks_and_stop_lines_and_areas_are_drivable(tmp_path: Path) -> None:
    write_scenario(tmp_path / "d" / "val", "sc-a", archive=_archive_with_area())
    ss = Av2Source(tmp_path / "d").load("sc-a")
    scene = ss.scene
    (cw,) = scene.crosswalks
    assert np.array_equal(cw, [[110, -2], [110, 6], [114, 6], [114, -2]])  # edge1, then edge2 reversed
    assert [s.type for s in scene.stop_lines] == [StopLineType.PED_CROSSING]  # the stop-line role is kept
    assert np.array_equal(scene.stop_lines[0].polygon, cw)
    (area,) = scene.drivable_areas
    assert np.array_equal(area, [[-5, -6], [205, -6], [205, 8], [-5, 8]])
    assert ss.report is not None and ss.report["drivable_areas"] == 1
    cols = MapContextBuilder(scene).columns(np.array([[100.0, 0.0, 0.0], [900.0, 900.0, 0.0]]), [0, 0])
    kinds = cols["map_polygon_kind"].to_pylist()
    assert sorted(kinds[0]) == [PolygonKind.CROSSWALK.value, PolygonKind.DRIVABLE_AREA.value] and kinds[1] == []
    crossing = np.array(cols["map_polygon_xy"].to_pylist()[0][kinds[0].index(PolygonKind.CROSSWALK.value)])
    assert np.allclose(crossing.min(axis=0), [10, -2]) and np.allclose(crossing.max(axis=0), [14, 6])


def test_no_drivable_areas_in_the_archive_means_none(tmp_path: Path) -> None:
    write_scenario(tmp_path / "d" / "val", "sc-a")  # "drivable_areas": {}
    scene = Av2Source(tmp_path / "d").load("sc-a").scene
    assert scene.drivable_areas == () and len(scene.crosswalks) == 1


@pytest.mark.parametrize(
    ("areas", "field"),
    [
        ({"1": {"area_boundary": [{"x": 0, "y": 0}, {"x": 1, "y": 0}]}}, "area_boundary"),
        ({"1": {"area_boundary": [{"x": 0, "y": 0}, {"x": 1, "y": 0}, {"x": 1, "y": float("nan")}]}}, "area_boundary"),
        ({"1": "x"}, "-"),
        (["x"], "drivable_areas"),
    ],
)
def test_bad_drivable_areas_name_file_record_and_field(areas: object, field: str) -> None:
    with pytest.raises(SourceFormatError) as exc:
        parse_drivable_areas("m.json", {"drivable_areas": areas})
    assert "m.json" in str(exc.value) and field in str(exc.value)


@pytest.mark.realdata
@pytest.mark.skipif(not (REALDATA / "av2" / SCENARIO).is_dir(), reason="realdata absent")
def test_real_scenario_polygons_reach_the_rows() -> None:
    data, _ = load_map_archive(REALDATA / "av2" / SCENARIO / f"log_map_archive_{SCENARIO}.json")
    ss = Av2Source(REALDATA / "av2").load(SCENARIO)
    scene = ss.scene
    assert len(scene.crosswalks) == len(data["pedestrian_crossings"]) > 0
    assert len(scene.drivable_areas) == len(data["drivable_areas"]) > 0
    tr = scene.tracks
    poses = np.array([[tr.x[a, f], tr.y[a, f], tr.yaw[a, f]] for f, a in np.argwhere(ss.targets)])
    cols = MapContextBuilder(scene).columns(poses, tr.timestamps_us[np.argwhere(ss.targets)[:, 0]])
    kinds = [k for row in cols["map_polygon_kind"].to_pylist() for k in row]
    assert PolygonKind.DRIVABLE_AREA.value in kinds and PolygonKind.CROSSWALK.value in kinds
