"""Small AV2 motion-forecasting scenarios written in the dataset's own format (parquet + map archive JSON).

Geometry: a straight eastbound road along y = 0 from x = 0 to 200 m (lanes ``100`` (0..100 m) -> ``101``
(100..200 m)), its westbound twin at y = 3.5 (``200`` -> ``201``), a bike lane ``300`` without a centerline
(computed from its boundaries), one pedestrian crossing. Tracks: ``AV`` (the ego), vehicles ``1`` (focal),
``2`` (scored), ``3`` (unscored), a pedestrian ``4``, a static object ``5`` and a bus ``6``; 110 steps at 10 Hz,
steps 0..49 observed.
"""

from __future__ import annotations

import json
from pathlib import Path
from typing import Any

import pyarrow as pa
import pyarrow.parquet as pq

START_NS = 315_986_559_459_579_000
NUM_STEPS = 110
STEP_NS = 100_000_000

# track id -> (object_type, object_category, x0, y, speed m/s along +x (negative: westbound), first, last step)
TRACKS: dict[str, tuple[str, int, float, float, float, int, int]] = {
    "AV": ("vehicle", 1, 10.0, 0.0, 8.0, 0, 109),
    "1": ("vehicle", 3, 30.0, 0.0, 10.0, 0, 109),
    "2": ("vehicle", 2, 150.0, 3.5, -9.0, 0, 109),
    "3": ("vehicle", 1, 60.0, 0.0, 6.0, 20, 80),
    "4": ("pedestrian", 1, 120.0, 8.0, 1.2, 0, 109),
    "5": ("static", 0, 90.0, -3.0, 0.0, 0, 109),
    "6": ("bus", 1, 5.0, 0.0, 7.0, 10, 109),
}


def position(track: str, step: int) -> tuple[float, float, float]:
    """(x, y, heading) of a track at a step."""
    _, _, x0, y, v, first, _ = TRACKS[track]
    t = (step - first) * 0.1
    heading = 3.141592653589793 if v < 0 else 0.0
    return x0 + v * t, y, heading


def scenario_rows(scenario_id: str) -> dict[str, list[Any]]:
    """The parquet columns."""
    cols: dict[str, list[Any]] = {k: [] for k in (
        "observed", "track_id", "object_type", "object_category", "timestep", "position_x", "position_y", "heading",
        "velocity_x", "velocity_y", "scenario_id", "start_timestamp", "end_timestamp", "num_timestamps",
        "focal_track_id", "city", "map_id", "slice_id",
    )}  # fmt: skip
    for tid, (otype, ocat, _, _, v, first, last) in TRACKS.items():
        for step in range(first, last + 1):
            x, y, h = position(tid, step)
            row = {
                "observed": step < 50, "track_id": tid, "object_type": otype, "object_category": ocat,
                "timestep": step, "position_x": x, "position_y": y, "heading": h, "velocity_x": v,
                "velocity_y": 0.0, "scenario_id": scenario_id, "start_timestamp": float(START_NS),
                "end_timestamp": float(START_NS + (NUM_STEPS - 1) * STEP_NS), "num_timestamps": NUM_STEPS,
                "focal_track_id": "1", "city": "testville", "map_id": 1, "slice_id": "s",
            }  # fmt: skip
            for k, val in row.items():
                cols[k].append(val)
    return cols


def _pts(*xy: tuple[float, float]) -> list[dict[str, float]]:
    return [{"x": x, "y": y, "z": 0.0} for x, y in xy]


def map_archive() -> dict[str, Any]:
    """The map archive JSON object."""

    def lane(lid: int, center: list[tuple[float, float]] | None, succ: list[int], inter: bool, kind: str,
             left: list[tuple[float, float]], right: list[tuple[float, float]]) -> dict[str, Any]:  # fmt: skip
        rec: dict[str, Any] = {
            "id": lid, "is_intersection": inter, "lane_type": kind, "successors": succ, "predecessors": [],
            "left_lane_boundary": _pts(*left), "right_lane_boundary": _pts(*right),
            "left_lane_mark_type": "DASHED_WHITE", "right_lane_mark_type": "SOLID_WHITE",
            "left_neighbor_id": None, "right_neighbor_id": None,
        }  # fmt: skip
        if center is not None:
            rec["centerline"] = _pts(*center)
        return rec

    lanes = [
        lane(100, [(0, 0), (50, 0), (100, 0)], [101], False, "VEHICLE", [(0, 1.75), (100, 1.75)], [(0, -1.75), (100, -1.75)]),  # noqa: E501
        lane(101, [(100, 0), (200, 0)], [999], True, "VEHICLE", [(100, 1.75), (200, 1.75)], [(100, -1.75), (200, -1.75)]),  # noqa: E501
        lane(200, [(200, 3.5), (100, 3.5)], [201], False, "BUS", [(200, 1.75), (100, 1.75)], [(200, 5.25), (100, 5.25)]),  # noqa: E501
        lane(201, [(100, 3.5), (0, 3.5)], [], False, "VEHICLE", [(100, 1.75), (0, 1.75)], [(100, 5.25), (0, 5.25)]),
        lane(300, None, [], False, "BIKE", [(0, -2.0), (60, -2.0), (200, -2.0)], [(0, -4.0), (200, -4.0)]),
    ]  # fmt: skip
    return {
        "lane_segments": {str(rec["id"]): rec for rec in lanes},
        "pedestrian_crossings": {"7": {"id": 7, "edge1": _pts((110, -2), (110, 6)), "edge2": _pts((114, -2), (114, 6))}},  # noqa: E501
        "drivable_areas": {},
    }


def write_scenario(
    split_dir: Path,
    scenario_id: str,
    rows: dict[str, list[Any]] | None = None,
    archive: dict[str, Any] | None = None,
    schema: pa.Schema | None = None,
) -> Path:
    """Write ``<split_dir>/<scenario_id>/`` with both files; returns the scenario folder."""
    folder = split_dir / scenario_id
    folder.mkdir(parents=True, exist_ok=True)
    cols = rows if rows is not None else scenario_rows(scenario_id)
    table = pa.table(cols, schema=schema) if schema is not None else pa.table(cols)
    pq.write_table(table, folder / f"scenario_{scenario_id}.parquet")
    (folder / f"log_map_archive_{scenario_id}.json").write_text(json.dumps(archive or map_archive()))
    return folder
