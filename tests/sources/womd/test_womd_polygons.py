"""WOMD crosswalks -> Scene crosswalks (and still PED_CROSSING stop lines); no drivable area (hand-made, real)."""

from __future__ import annotations

import os
from pathlib import Path

import numpy as np
import pytest
from womd_files import record_bytes, scenario, tfrecord

from goalnet_data.map.controls import StopLineType
from goalnet_data.map_context import MapContextBuilder, PolygonKind
from goalnet_data.sources.womd.build_source import WomdSource
from goalnet_data.sources.womd.messages import Scenario

REPO = Path(__file__).resolve().parents[3]
REALDATA = Path(os.environ.get("GOALNET_REALDATA", REPO.parent / "shared" / "realdata"))


def test_crosswalks_are_scene_polygons_and_stay_stop_lines(tmp_path: Path) -> None:
    msg = scenario("s1")
    two_point = msg.map_features.add(id=12)  # fewer than 3 points: not a polygon, dropped from both
    for x, y in ((0, 0), (1, 1)):
        two_point.crosswalk.polygon.add(x=x, y=y)
    (tmp_path / "a.tfrecord").write_bytes(tfrecord(record_bytes(msg)))
    src = WomdSource([tmp_path / "a.tfrecord"])
    scene = src.load(src.scene_keys()[0]).scene
    (cw,) = scene.crosswalks
    assert np.array_equal(cw, [[110, -5], [114, -5], [114, 5], [110, 5]])
    ped = [s for s in scene.stop_lines if s.type is StopLineType.PED_CROSSING]
    assert [s.id for s in ped] == ["crosswalk_11"] and np.array_equal(ped[0].polygon, cw)
    assert scene.drivable_areas == ()  # WOMD road edges are polylines, not polygons
    cols = MapContextBuilder(scene).columns(np.array([[105.0, 0.0, 0.0]]), [0])
    assert cols["map_polygon_kind"].to_pylist() == [[PolygonKind.CROSSWALK.value]]


@pytest.mark.realdata
@pytest.mark.skipif(not (REALDATA / "womd" / "motion_data_one_scenario.tfrecord").is_file(), reason="realdata absent")
def test_real_records_crosswalk_count_equals_the_features() -> None:
    path = REALDATA / "womd" / "motion_data_one_scenario.tfrecord"
    src = WomdSource([path])
    ss = src.load(src.scene_keys()[0])
    raw = path.read_bytes()
    length = int.from_bytes(raw[:8], "little")  # the file's one record: u64 length, u32 crc, data, u32 crc
    assert len(raw) == 8 + 4 + length + 4
    msg = Scenario.FromString(raw[12 : 12 + length])
    want = sum(1 for f in msg.map_features if f.HasField("crosswalk") and len(f.crosswalk.polygon) >= 3)
    assert want > 0 and len(ss.scene.crosswalks) == want and ss.scene.drivable_areas == ()
