"""Agent screening: each reason drops exactly the offending agent, in the documented order."""

from __future__ import annotations

import numpy as np
import pytest

from goalnet_data.limits import InputLimits
from goalnet_data.scene.screen import REASONS, quaternion_flags, screen_tracks
from goalnet_data.scene.tracks import AgentTracks


def tracks(n: int = 4, t: int = 5) -> AgentTracks:
    ts = np.arange(t, dtype=np.int64) * 500_000
    x = np.arange(t)[None, :] * 5.0 + np.arange(n)[:, None] * 10.0  # 10 m/s
    return AgentTracks(
        ids=np.array([f"a{i}" for i in range(n)]),
        category=np.zeros(n, np.int8),
        timestamps_us=ts,
        x=x,
        y=np.zeros((n, t)),
        yaw=np.zeros((n, t)),
        length=np.full((n, t), 4.5),
        width=np.full((n, t), 1.9),
        valid=np.ones((n, t), bool),
        parked=np.zeros((n, t), bool),
        is_ego=np.zeros(n, bool),
    )


def with_value(tr: AgentTracks, field: str, agent: int, frame: int, value: float) -> AgentTracks:
    arr = getattr(tr, field).copy()
    arr[agent, frame] = value
    kw = {f: getattr(tr, f) for f in ("ids", "category", "timestamps_us", "x", "y", "yaw", "length", "width",
                                      "valid", "parked", "is_ego")}  # fmt: skip
    kw[field] = arr
    return AgentTracks(**kw)


def test_clean_tracks_are_kept_whole() -> None:
    tr = tracks()
    out = screen_tracks(tr)
    assert out.tracks is tr and out.kept.tolist() == [0, 1, 2, 3] and sum(out.dropped.values()) == 0


@pytest.mark.parametrize(
    ("field", "value", "reason"),
    [
        ("length", 1e308, "size_out_of_range"),
        ("length", 0.0, "size_out_of_range"),
        ("width", -4.0, "size_out_of_range"),
        ("x", 1e15, "position_out_of_range"),
        ("y", 60.0, "speed_out_of_range"),
    ],
)
def test_each_reason_drops_only_its_agent(field: str, value: float, reason: str) -> None:
    out = screen_tracks(with_value(tracks(), field, 2, 3, value))
    assert out.kept.tolist() == [0, 1, 3] and out.dropped_ids == ("a2",)
    assert out.dropped[reason] == 1 and sum(out.dropped.values()) == 1
    assert out.tracks.ids.tolist() == ["a0", "a1", "a3"]


def test_values_at_invalid_frames_do_not_count() -> None:
    tr = with_value(tracks(), "valid", 1, 2, False)
    out = screen_tracks(tr)
    assert sum(out.dropped.values()) == 0
    # a gap widens the time step used for the speed: 10 m over 1 s is fine
    assert out.kept.tolist() == [0, 1, 2, 3]


def test_quaternion_flags_and_the_reason_order() -> None:
    q = np.array([[1.0, 0, 0, 0], [0.0, 0, 0, 0], [0.7071, 0, 0, 0.7071], [2.0, 0, 0, 0]])
    flags = quaternion_flags(q, np.array([0, 1, 2, 3]), 4)
    assert flags.tolist() == [False, True, False, True]
    tr = with_value(tracks(), "length", 1, 0, 0.0)  # agent 1 also has a bad size: the quaternion comes first
    out = screen_tracks(tr, bad_quaternion=flags)
    assert out.dropped == dict.fromkeys(REASONS, 0) | {"bad_quaternion": 2}


def test_limits_are_configurable() -> None:
    out = screen_tracks(tracks(), InputLimits(max_speed_mps=5.0))
    assert out.dropped["speed_out_of_range"] == 4 and out.tracks.num_agents == 0
