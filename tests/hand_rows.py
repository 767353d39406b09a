"""Hand-built shard rows and map contexts for the render, report and export tests; reading MCAP files back."""

from __future__ import annotations

import json
from pathlib import Path
from typing import Any

import numpy as np
from numpy.typing import NDArray

from goalnet_data.map_context import MapContext


def _path(points: NDArray[np.float64]) -> tuple[list[list[float]], list[bool]]:
    """Resample a polyline at 1 m into the 80-point goal-path layout (valid prefix)."""
    seg = np.linalg.norm(np.diff(points, axis=0), axis=1)
    s = np.concatenate([[0.0], np.cumsum(seg)])
    along = np.arange(80, dtype=np.float64)
    valid = along <= s[-1]
    xy = np.stack([np.interp(along, s, points[:, 0]), np.interp(along, s, points[:, 1])], axis=-1)
    xy[~valid] = 0.0
    return xy.tolist(), valid.tolist()


def straight_and_left() -> list[NDArray[np.float64]]:
    """Two goal paths in the actor frame: straight ahead 60 m, and a left turn of radius 12 m."""
    straight = np.stack([np.linspace(-2, 58, 61), np.zeros(61)], axis=-1)
    theta = np.linspace(0, np.pi / 2, 30)
    arc = np.stack([10 + 12 * np.sin(theta), 12 - 12 * np.cos(theta)], axis=-1)
    left = np.vstack([np.stack([np.linspace(-2, 10, 13), np.zeros(13)], axis=-1), arc[1:], [[22, 40]]])
    return [straight, left]


def make_row(
    pose: tuple[float, float, float] = (100.0, 50.0, 0.3),
    paths: list[NDArray[np.float64]] | None = None,
    followed: tuple[bool, ...] = (True, False),
    actor_id: str = "actor-0123456789abcdef0123456789abcdef",
    sample_id: str = "sample-fedcba9876543210fedcba9876543210",
    scene_id: str = "scene-0001",
    speed: float = 8.0,
) -> dict[str, Any]:
    """One shard row as ``pyarrow.Table.to_pylist`` gives it, with the columns render/report/export read."""
    paths = straight_and_left() if paths is None else paths
    goals = [_path(p) for p in paths]
    t = np.arange(1, 13) * 0.5
    history = np.stack([np.arange(-4, 1) * 0.5 * speed, np.zeros(5)], axis=-1)
    future = np.stack([t * speed, 0.02 * t**2], axis=-1)
    nxy = np.zeros((20, 2))
    nxy[0], nxy[1] = [15.0, -3.5], [-12.0, 3.5]
    nvalid = [True, True] + [False] * 18
    n = len(goals)
    probs = [1.0 / (n + 1)] * (n + 1)
    return {
        "scene_id": scene_id,
        "sample_id": sample_id,
        "actor_id": actor_id,
        "timestamp_us": 1_000_000,
        "map_name": "boston-seaport",
        "split": "train",
        "frame_index": 4,
        "world_from_actor": list(pose),
        "category": 0,
        "category_name": "CAR",
        "length_m": 4.6,
        "width_m": 1.9,
        "speed_mps": speed,
        "velocity_xy": [speed, 0.0],
        "acceleration_xy": [0.0, 0.0],
        "yaw_rate_rps": 0.0,
        "velocity_valid": True,
        "acceleration_valid": True,
        "history_xy": history.tolist(),
        "history_valid": [True] * 5,
        "future_xy": future.tolist(),
        "future_valid": [True] * 12,
        "rollout_xy": future.tolist(),
        "neighbors_xy": nxy.tolist(),
        "neighbors_yaw": [0.0] * 20,
        "neighbors_size": [[4.5, 1.8]] * 20,
        "neighbors_speed": [5.0] * 20,
        "neighbors_valid": nvalid,
        "num_goals": n,
        "goal_paths_xy": [g[0] for g in goals],
        "goal_paths_valid": [g[1] for g in goals],
        "goal_path_length_m": [float(sum(g[1]) - 1) for g in goals],
        "goal_lane_ids": [[f"lane-{i}"] for i in range(n)],
        "goal_followed": list(followed[:n]),
        "target_probs": probs,
        "is_parked": False,
        "has_full_future": True,
        "future_displacement_m": float(np.linalg.norm(future[-1])),
        "label_valid": True,
    }


def make_context() -> MapContext:
    """The lanes under :func:`straight_and_left`, a side lane, a drivable area and a crosswalk (actor frame)."""
    lanes = [p.astype(np.float32) for p in straight_and_left()]
    lanes.append(np.stack([np.linspace(-20, 60, 9), np.full(9, -3.5)], axis=-1).astype(np.float32))
    drivable = np.array([[-25, -7], [65, -7], [65, 5], [28, 5], [28, 45], [16, 45], [16, 5], [-25, 5]], np.float32)
    crosswalk = np.array([[30, -7], [34, -7], [34, 5], [30, 5]], np.float32)
    return MapContext(
        lane_xy=tuple(lanes),
        lane_ids=("lane-0", "lane-1", "lane-2"),
        lane_type=np.zeros(3, np.int8),
        lane_is_intersection=np.array([False, True, False]),
        lane_light=np.zeros(3, np.int8),
        control_xy=np.array([[[28.5, -7.0], [28.5, 0.0]], [[27.0, 6.0], [27.0, 6.0]]], np.float32),
        control_kind=np.array([0, 1], np.int8),  # a stop line before the crosswalk, a stop sign
        polygon_xy=(drivable, crosswalk),
        polygon_kind=np.array([1, 0], np.int8),
    )


def make_predictions() -> tuple[NDArray[np.float64], NDArray[np.float64]]:
    """Four predicted modes (K, 12, 2) in the actor frame with their probabilities."""
    t = np.arange(1, 13) * 0.5
    straight = np.stack([t * 8.0, np.zeros(12)], axis=-1)
    slow = np.stack([t * 5.0, np.zeros(12)], axis=-1)
    theta = np.linspace(0.05, np.pi / 2, 12)
    left = np.stack([10 + 12 * np.sin(theta), 12 - 12 * np.cos(theta)], axis=-1)
    drift = straight + np.stack([np.zeros(12), t * 0.6], axis=-1)
    return np.stack([straight, left, slow, drift]), np.array([0.55, 0.25, 0.15, 0.05])


def read_back(path: Path) -> dict[str, list[tuple[int, str, Any]]]:
    """topic -> [(log_time, schema name, decoded message)] (protobuf decoded, json parsed)."""
    from mcap.reader import make_reader
    from mcap_protobuf.decoder import DecoderFactory

    decoder = DecoderFactory()
    out: dict[str, list[tuple[int, str, Any]]] = {}
    with open(path, "rb") as fh:
        reader = make_reader(fh)
        for schema, channel, message in reader.iter_messages(log_time_order=True):
            if channel.message_encoding == "protobuf":
                decoded = decoder.decoder_for("protobuf", schema)(message.data)
            else:
                decoded = json.loads(message.data)
            out.setdefault(channel.topic, []).append((message.log_time, schema.name, decoded))
    return out
