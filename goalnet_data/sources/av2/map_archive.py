"""An AV2 ``log_map_archive_<id>.json`` -> lane specs and pedestrian crossings.

Lanes (``lane_segments``, keyed by id): centerline when present, else computed from the left and right lane
boundaries as av2-api does (both resampled to :data:`CENTERLINE_POINTS` points equally spaced by arc length,
then averaged); successors (ids outside the map crop are dropped by the lane graph and counted);
``is_intersection``; ``lane_type`` VEHICLE / BIKE / BUS. Pedestrian crossings (``edge1``, ``edge2``) become
``PED_CROSSING`` stop-line polygons (edge1, then edge2 reversed), as nuScenes stores crossings, and the same
polygons are the Scene's crosswalks (the map context and the BEV crosswalk channel). ``drivable_areas``
(``area_boundary``, a ring without holes) are the Scene's drivable areas. AV2 maps have no stop lines or
traffic lights.
"""

from __future__ import annotations

import json
from pathlib import Path
from typing import Any

import numpy as np
from numpy.typing import NDArray

from goalnet_data.errors import SourceFormatError
from goalnet_data.map.controls import StopLine, StopLineType
from goalnet_data.map.lane_graph import LaneSpec, LaneType
from goalnet_data.sources.checks import check_coordinates, check_index_size

CENTERLINE_POINTS = 10
"""av2-api ``NUM_CENTERLINE_INTERP_PTS``."""

LANE_TYPES = {"VEHICLE": LaneType.VEHICLE, "BIKE": LaneType.BIKE, "BUS": LaneType.BUS}

MAX_MAP_BYTES = 256 << 20
"""Largest map archive read."""


def _points(path: str, record: str, field: str, value: Any, min_points: int = 1) -> NDArray[np.float64]:
    """A list of ``{"x", "y", ...}`` as (K, 2) float64."""
    if not isinstance(value, list) or len(value) < min_points:
        raise SourceFormatError(path, record, field, f"expected a list of at least {min_points} points")
    out = np.empty((len(value), 2))
    for k, pt in enumerate(value):
        if not isinstance(pt, dict):
            raise SourceFormatError(path, record, f"{field}[{k}]", f"expected an object with x, y, got {pt!r}"[:200])
        for j, axis in enumerate(("x", "y")):
            v = pt.get(axis)
            if isinstance(v, bool) or not isinstance(v, int | float) or not np.isfinite(v):
                raise SourceFormatError(path, record, f"{field}[{k}].{axis}", f"expected a finite number, got {v!r}")
            out[k, j] = v
    check_coordinates(path, record, field, out)
    return out


def _resample(points: NDArray[np.float64], n: int) -> NDArray[np.float64]:
    """``n`` points equally spaced by arc length (av2-api ``interp_arc``, linear)."""
    seg = np.hypot(*np.diff(points, axis=0).T)
    cum = np.concatenate([[0.0], np.cumsum(seg)])
    if cum[-1] <= 0:
        return np.repeat(points[:1], n, axis=0)
    s = np.linspace(0.0, cum[-1], n)
    return np.stack([np.interp(s, cum, points[:, 0]), np.interp(s, cum, points[:, 1])], axis=-1)


def centerline_from_boundaries(
    left: NDArray[np.float64], right: NDArray[np.float64], num_points: int = CENTERLINE_POINTS
) -> NDArray[np.float64]:
    """The midpoint line of two lane boundaries (av2-api ``compute_midpoint_line``)."""
    out: NDArray[np.float64] = 0.5 * (_resample(left, num_points) + _resample(right, num_points))
    return out


def _ids(path: str, record: str, field: str, value: Any) -> tuple[str, ...]:
    if value is None:
        return ()
    if not isinstance(value, list):
        raise SourceFormatError(path, record, field, f"expected a list of lane ids, got {type(value).__name__}")
    for v in value:
        if isinstance(v, bool) or not isinstance(v, int | str):
            raise SourceFormatError(path, record, field, f"expected lane ids (integers), got {v!r}"[:200])
    return tuple(str(v) for v in value)


def load_map_archive(path: str | Path) -> tuple[dict[str, Any], int]:
    """The parsed JSON object and the file size.

    Raises:
        SourceFormatError: missing, too large, not JSON, not an object, no ``lane_segments``.
    """
    p = Path(path)
    if not p.is_file():
        raise SourceFormatError(str(p), "file", "-", "map archive missing")
    size = p.stat().st_size
    if size > MAX_MAP_BYTES:
        raise SourceFormatError(str(p), "file", "-", f"{size} bytes, more than the limit {MAX_MAP_BYTES}")
    try:
        data = json.loads(p.read_bytes())
    except (ValueError, UnicodeDecodeError, RecursionError) as exc:
        raise SourceFormatError(str(p), "file", "-", f"not valid JSON: {str(exc)[:120]}") from None
    if not isinstance(data, dict):
        raise SourceFormatError(str(p), "file", "-", f"expected a JSON object, got {type(data).__name__}")
    if not isinstance(data.get("lane_segments"), dict):
        raise SourceFormatError(str(p), "file", "lane_segments", "missing or not an object keyed by lane id")
    return data, size


def parse_lanes(path: str, data: dict[str, Any]) -> tuple[list[LaneSpec], int]:
    """Lane specs, and how many centerlines were computed from the boundaries.

    Raises:
        SourceFormatError: a lane record with a missing or mistyped field.
    """
    specs: list[LaneSpec] = []
    computed = 0
    for key, rec in data["lane_segments"].items():
        record = f"lane_segments[{key}]"
        if not isinstance(rec, dict):
            raise SourceFormatError(path, record, "-", f"expected an object, got {type(rec).__name__}")
        lane_id = str(rec.get("id", key))
        if rec.get("centerline") is not None:
            center = _points(path, record, "centerline", rec["centerline"])
        else:
            left = _points(path, record, "left_lane_boundary", rec.get("left_lane_boundary"), 2)
            right = _points(path, record, "right_lane_boundary", rec.get("right_lane_boundary"), 2)
            center = centerline_from_boundaries(left, right)
            computed += 1
        inter = rec.get("is_intersection")
        if not isinstance(inter, bool):
            raise SourceFormatError(path, record, "is_intersection", f"expected true or false, got {inter!r}"[:200])
        lane_type = rec.get("lane_type")
        if lane_type not in LANE_TYPES:
            raise SourceFormatError(
                path, record, "lane_type", f"expected one of {', '.join(LANE_TYPES)}, got {lane_type!r}"[:200]
            )
        successors = _ids(path, record, "successors", rec.get("successors"))
        specs.append(LaneSpec(lane_id, center, successors, inter, LANE_TYPES[lane_type]))
    check_index_size(path, "lane_segments", [s.centerline for s in specs])
    ids = [s.id for s in specs]
    if len(set(ids)) != len(ids):
        dup = next(i for i in ids if ids.count(i) > 1)
        raise SourceFormatError(path, f"lane_segments[{dup}]", "id", "duplicate lane id")
    return specs, computed


def parse_crossings(path: str, data: dict[str, Any]) -> list[StopLine]:
    """Pedestrian crossings as PED_CROSSING polygons (absent key: none).

    Raises:
        SourceFormatError: a crossing without two edges of points.
    """
    raw = data.get("pedestrian_crossings") or {}
    if not isinstance(raw, dict):
        raise SourceFormatError(path, "file", "pedestrian_crossings", "expected an object keyed by id")
    out = []
    for key, rec in raw.items():
        record = f"pedestrian_crossings[{key}]"
        if not isinstance(rec, dict):
            raise SourceFormatError(path, record, "-", f"expected an object, got {type(rec).__name__}")
        e1 = _points(path, record, "edge1", rec.get("edge1"), 2)
        e2 = _points(path, record, "edge2", rec.get("edge2"), 2)
        polygon = np.concatenate([e1, e2[::-1]])
        out.append(StopLine(f"crossing-{rec.get('id', key)}", polygon, StopLineType.PED_CROSSING))
    return out


def parse_drivable_areas(path: str, data: dict[str, Any]) -> list[NDArray[np.float64]]:
    """Drivable-area rings, (M, 2) world vertices, M >= 3 (absent key: none), in file order.

    Raises:
        SourceFormatError: a record without an ``area_boundary`` of at least 3 points.
    """
    raw = data.get("drivable_areas") or {}
    if not isinstance(raw, dict):
        raise SourceFormatError(path, "file", "drivable_areas", "expected an object keyed by id")
    out = []
    for key, rec in raw.items():
        record = f"drivable_areas[{key}]"
        if not isinstance(rec, dict):
            raise SourceFormatError(path, record, "-", f"expected an object, got {type(rec).__name__}")
        out.append(_points(path, record, "area_boundary", rec.get("area_boundary"), 3))
    return out
