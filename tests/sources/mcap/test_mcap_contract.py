"""The input contract's JSON schemas: they accept what the writer and the real logs hold, and reject what the
lane-map parser rejects."""

from __future__ import annotations

import json
from pathlib import Path

import pytest
from mcap_logs import straight_lanes

from goalnet_data.errors import SourceFormatError
from goalnet_data.sources import schema_files
from goalnet_data.sources.mcap import contract as C
from goalnet_data.sources.mcap.lanemap import parse_lane_map
from goalnet_data.sources.mcap.writer import lane_map_message
from goalnet_data.testing import toy_scene

jsonschema = pytest.importorskip("jsonschema")

REALDATA = Path(__file__).resolve().parents[4] / "shared" / "realdata" / "mcap"


def test_schema_files_are_generated_from_the_contract() -> None:
    for name, fn in (
        ("mcap_lane_map.schema.json", C.lane_map_schema),
        ("mcap_traffic_light_states.schema.json", C.traffic_light_states_schema),
    ):
        assert schema_files.GENERATORS[name] is fn
        on_disk = json.loads((schema_files.SCHEMAS_DIR / name).read_text())
        assert on_disk == fn()
        jsonschema.Draft202012Validator.check_schema(on_disk)


def test_writer_output_and_examples_validate() -> None:
    validator = jsonschema.Draft202012Validator(C.lane_map_schema())
    validator.validate(lane_map_message(toy_scene(2, 2, 3, 4)))
    validator.validate(straight_lanes())
    states = jsonschema.Draft202012Validator(C.traffic_light_states_schema())
    states.validate({"states": [{"id": "tl", "state": "GREEN"}]})
    with pytest.raises(jsonschema.ValidationError):
        states.validate({"states": [{"id": "tl", "state": "BLUE"}]})


@pytest.mark.parametrize(
    "mutate",
    [
        lambda m: m["lanes"][0].pop("centerline"),
        lambda m: m["lanes"][0].update(lane_type="TRAM"),
        lambda m: m["lanes"][0].update(is_intersection="yes"),
        lambda m: m["stop_lines"][0].update(type="STOP"),
        lambda m: m["traffic_lights"][0].update(position=[1.0]),
        lambda m: m.update(frame_id="odom"),
        lambda m: m.pop("stop_lines"),
        lambda m: m["lanes"][1].update(successors=[3]),
    ],
)
def test_schema_and_parser_reject_the_same_messages(mutate: object) -> None:
    m = straight_lanes()
    mutate(m)  # type: ignore[operator]
    with pytest.raises(jsonschema.ValidationError):
        jsonschema.validate(m, C.lane_map_schema())
    with pytest.raises(SourceFormatError):
        parse_lane_map(m, "x.mcap", "lane map")


@pytest.mark.realdata
def test_real_lane_maps_follow_the_contract() -> None:
    files = sorted(REALDATA.glob("*.mcap")) if REALDATA.is_dir() else []
    if not files:
        pytest.skip("../shared/realdata/mcap not present")
    from goalnet_data.sources.mcap.reader import read_log

    checked = 0
    for f in files:
        c = read_log(f)
        if c.lane_map is not None:
            jsonschema.validate(c.lane_map, C.lane_map_schema())
            parts = parse_lane_map(c.lane_map, str(f), "lane map")
            assert len(parts.lanes) == len(c.lane_map["lanes"])
            checked += 1
    assert checked == 7
