"""Small WOMD Scenario records, serialized with the project's message classes and framed as TFRecords.

Geometry: lane ``1`` eastbound along y = 0 from x = 0 to 100 m, exit lane ``2`` (100..200 m), a bike lane ``3``
at y = -3, a stop sign ``10`` controlling lane 2 at (100, -2), a crosswalk ``11``; a signal on lane ``2``: RED
for steps 0..39, GREEN from 40. Tracks (91 steps of 0.1 s, current_time_index 10): ``100`` (the SDC, index 0),
vehicles ``101`` and ``102`` (tracks_to_predict), a pedestrian ``103`` (object of interest), a cyclist ``104``
and a vehicle ``105`` missing for steps 30..39.
"""

from __future__ import annotations

from typing import Any

from goalnet_data.sources.womd.messages import CLASSES
from goalnet_data.sources.womd.tfrecord import frame

NUM_STEPS = 91
# track id -> (object_type, x0, y, speed, length, width)
TRACKS: dict[int, tuple[int, float, float, float, float, float]] = {
    100: (1, 5.0, 0.0, 5.0, 4.8, 2.0),
    101: (1, 20.0, 0.0, 10.0, 4.5, 1.9),
    102: (1, 60.0, 0.0, 8.0, 5.2, 2.1),
    103: (2, 110.0, 5.0, 1.0, 0.8, 0.7),
    104: (3, 0.0, -3.0, 4.0, 1.8, 0.6),
    105: (1, 40.0, 0.0, 6.0, 4.4, 1.8),
}
GAP = range(30, 40)


def time_s(step: int) -> float:
    """Relative time of a step (slightly uneven, as WOMD's are)."""
    return round(step * 0.1 + (0.00002 * step if step % 2 else 0.0), 6)


def position(track: int, step: int) -> tuple[float, float]:
    """(x, y) of a track at a step."""
    _, x0, y, v, _, _ = TRACKS[track]
    return x0 + v * time_s(step), y


def valid(track: int, step: int) -> bool:
    """Whether the track is observed at a step."""
    return not (track == 105 and step in GAP)


def scenario(scenario_id: str = "abc123") -> Any:
    """The Scenario message."""
    msg = CLASSES["Scenario"]()
    msg.scenario_id = scenario_id
    msg.timestamps_seconds.extend(time_s(k) for k in range(NUM_STEPS))
    msg.current_time_index = 10
    msg.sdc_track_index = 0
    for tid, (otype, _, _, _, length, width) in TRACKS.items():
        tr = msg.tracks.add(id=tid, object_type=otype)
        for k in range(NUM_STEPS):
            x, y = position(tid, k)
            st = tr.states.add(valid=valid(tid, k))
            if st.valid:
                st.center_x, st.center_y, st.center_z = x, y, 0.8
                st.length, st.width, st.height, st.heading = length, width, 1.5, 0.0
            else:
                st.center_x = st.center_y = st.length = st.width = st.heading = -1.0
    for j in (1, 2):
        msg.tracks_to_predict.add(track_index=j, difficulty=1)
    msg.objects_of_interest.append(103)

    def lane(fid: int, x0: float, x1: float, y: float, kind: int, exits: list[int]) -> None:
        f = msg.map_features.add(id=fid)
        f.lane.type = kind
        for i in range(11):
            f.lane.polyline.add(x=x0 + (x1 - x0) * i / 10, y=y, z=0.0)
        f.lane.exit_lanes.extend(exits)

    lane(1, 0, 100, 0.0, 2, [2])
    lane(2, 100, 200, 0.0, 2, [])
    lane(3, 0, 200, -3.0, 3, [])
    sign = msg.map_features.add(id=10)
    sign.stop_sign.lane.append(2)
    sign.stop_sign.position.x, sign.stop_sign.position.y = 100.0, -2.0
    cw = msg.map_features.add(id=11)
    for x, y in ((110, -5), (114, -5), (114, 5), (110, 5)):
        cw.crosswalk.polygon.add(x=x, y=y)
    for k in range(NUM_STEPS):
        dms = msg.dynamic_map_states.add()
        ls = dms.lane_states.add(lane=2, state=4 if k < 40 else 6)
        ls.stop_point.x, ls.stop_point.y = 100.0, 0.0
    return msg


def unknown_field(number: int, payload: bytes) -> bytes:
    """A length-delimited field the reader does not declare (lidar, camera tokens, ...)."""
    tag = (number << 3) | 2

    def varint(n: int) -> bytes:
        out = bytearray()
        while True:
            b = n & 0x7F
            n >>= 7
            out.append(b | (0x80 if n else 0))
            if not n:
                return bytes(out)

    return varint(tag) + varint(len(payload)) + payload


def record_bytes(msg: Any | None = None, extra: bytes = b"") -> bytes:
    """A serialized Scenario, with ``extra`` raw field bytes appended."""
    out: bytes = (msg if msg is not None else scenario()).SerializeToString() + extra
    return out


def tfrecord(*records: bytes) -> bytes:
    """Framed records."""
    return b"".join(frame(r) for r in records)
