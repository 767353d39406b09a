"""Resource bounds on what one input may ask for, checked by the sources before they allocate.

One frozen config, :class:`InputLimits`, with defaults far above real data (the real figure is noted next to
each) so that only corrupt or hostile inputs trip them. A violation is an
:class:`~goalnet_data.errors.InputLimitError` naming the file, record and field: the scene or log holding it is
skipped and recorded, the others build. :data:`DEFAULT_LIMITS` is what the readers use unless given others.
"""

from __future__ import annotations

import dataclasses
import reprlib
from typing import Any

import numpy as np

from goalnet_data.errors import InputLimitError


@dataclasses.dataclass(frozen=True)
class InputLimits:
    """Bounds per input (a map, a log, a table record).

    Attributes:
        max_lane_length_m: one lane or lane connector (nuScenes-mini: longest 269 m).
        max_map_lane_length_m: all lanes of one map together (nuScenes boston-seaport: 35 km).
        max_lane_points: centerline points of one lane as stored or after discretization (real: < 1,100).
        max_map_points: centerline points of one map after discretization (boston at 0.25 m: 0.14 M); also
            the vertices of all of a map's crosswalk and drivable-area polygons, before and after tiling.
        max_polygon_points: vertices of one crosswalk or drivable-area polygon, holes included (real: the
            largest nuScenes drivable area, onenorth, about 12 k).
        max_coordinate_m: |x|, |y| of any map or agent coordinate in the world frame (nuScenes < 3,000 m;
            UTM northings < 1e7 m).
        max_map_extent_m: width and height of a map's lane bounding box (nuScenes < 2 km).
        max_json_depth: nesting depth of a JSON document (nuScenes tables 3, map expansion 4, lane maps 5).
        max_record_bytes: one MCAP record, compressed chunk or JSON message (real chunks: a few MiB).
        max_chunk_uncompressed_bytes: one MCAP chunk after decompression (real: < 64 MiB).
        min_timestamp_us: earliest timestamp accepted (1970-01-01).
        max_timestamp_us: latest timestamp accepted (2100-01-01; int64 ns holds up to 2262).
        max_agents: agents of one scene or log window (nuScenes-mini: < 300; the dense real logs: < 300).
        max_frames: frames of one scene or log window (nuScenes: 41; a 30 s MCAP window and its context: 85).
        max_track_cells: agents x frames of one scene (the track arrays are allocated dense; nuScenes: < 12,000).
        max_log_windows: time windows one MCAP log is cut into (``max_scene_s`` each; 2,000 x 30 s = 16.7 h).
        max_size_m: largest box length or width of an agent; sizes must lie in (0, max_size_m] (App. B.1 actors
            are vehicles: the longest nuScenes boxes, articulated buses, are < 20 m).
        max_speed_mps: fastest an agent may move between two observations (motorway traffic < 50 m/s).
        quaternion_norm_tolerance: a rotation quaternion's norm must lie within this of 1 (nuScenes: < 1e-6).
    """

    max_lane_length_m: float = 10_000.0
    max_map_lane_length_m: float = 5_000_000.0
    max_lane_points: int = 200_000
    max_map_points: int = 20_000_000
    max_polygon_points: int = 1_000_000
    max_coordinate_m: float = 1e8
    max_map_extent_m: float = 1e6
    max_json_depth: int = 64
    max_record_bytes: int = 1 << 30
    max_chunk_uncompressed_bytes: int = 1 << 30
    min_timestamp_us: int = 0
    max_timestamp_us: int = 4_102_444_800_000_000
    max_agents: int = 100_000
    max_frames: int = 100_000
    max_track_cells: int = 20_000_000
    max_log_windows: int = 2_000
    max_size_m: float = 30.0
    max_speed_mps: float = 100.0
    quaternion_norm_tolerance: float = 0.01

    def __post_init__(self) -> None:
        """Check that every bound is positive."""
        for f in dataclasses.fields(self):
            v = getattr(self, f.name)
            if f.name != "min_timestamp_us" and not v > 0:
                raise ValueError(f"InputLimits.{f.name} must be > 0, got {v}")
        if self.min_timestamp_us >= self.max_timestamp_us:
            raise ValueError("InputLimits: min_timestamp_us must be < max_timestamp_us")

    def to_dict(self) -> dict[str, Any]:
        """JSON-ready."""
        return dataclasses.asdict(self)


DEFAULT_LIMITS = InputLimits()
"""The limits the readers use by default."""


def check_at_most(value: float, limit: float, path: str, record: str, field: str, what: str) -> None:
    """Raise :class:`InputLimitError` when ``value`` exceeds ``limit`` (or is NaN).

    Args:
        value: the size asked for.
        limit: its bound.
        path: the input file.
        record: the record holding the field.
        field: the field.
        what: what ``value`` measures, for the message ("lane length (m)").
    """
    if not value <= limit:
        raise InputLimitError(path, record, field, f"{what} {value:.6g} exceeds the limit {limit:.6g}")


def check_timestamp_us(value: int, limits: InputLimits, path: str, record: str, field: str) -> None:
    """Raise :class:`InputLimitError` when a timestamp (microseconds) lies outside the limits' range."""
    if not limits.min_timestamp_us <= value <= limits.max_timestamp_us:
        raise InputLimitError(
            path, record, field,
            f"timestamp {value} us outside [{limits.min_timestamp_us}, {limits.max_timestamp_us}]",
        )  # fmt: skip


def json_depth(text: str) -> int:
    """Largest nesting depth of ``[`` / ``{`` in JSON ``text`` (strings skipped), without recursion.

    Vectorized: escape pairs are removed first (in valid JSON every backslash starts a two-character escape, and a
    left-to-right scan pairs them exactly), then the characters after an odd number of quotes are inside strings.
    Malformed text gives some number; the decoder reports the syntax error afterwards.
    """
    plain = text.replace("\\\\", "").replace('\\"', "")
    b = np.frombuffer(plain.encode("utf-8", "replace"), dtype=np.uint8)
    c = b[(b == 0x22) | (b == 0x5B) | (b == 0x5D) | (b == 0x7B) | (b == 0x7D)]  # quotes and brackets only
    inside = np.logical_xor.accumulate(c == 0x22)  # after an odd number of quotes
    step = np.zeros(len(c), dtype=np.int32)
    step[(c == 0x5B) | (c == 0x7B)] = 1
    step[(c == 0x5D) | (c == 0x7D)] = -1
    step[inside] = 0
    return int(np.cumsum(step).max(initial=0))


_SHORT = reprlib.Repr()
_SHORT.maxlevel = 3
_SHORT.maxlist = _SHORT.maxdict = 6
_SHORT.maxstring = _SHORT.maxother = 60
_SHORT.maxlong = 40


def short(value: Any) -> str:
    """A bounded, one-line ``repr`` of a bad value for an error message (deep or huge values are cut)."""
    return _SHORT.repr(value).replace("\n", " ")


def check_track_size(agents: int, frames: int, limits: InputLimits, path: str, record: str) -> None:
    """Raise :class:`InputLimitError` before dense (agents, frames) track arrays too large for the limits are made."""
    check_at_most(agents, limits.max_agents, path, record, "agents", "agents in one scene")
    check_at_most(frames, limits.max_frames, path, record, "frames", "frames in one scene")
    check_at_most(agents * frames, limits.max_track_cells, path, record, "agents x frames", "track cells")
