"""Agent tracks as struct-of-arrays on a shared timeline."""

from __future__ import annotations

import dataclasses

import numpy as np
from numpy.typing import NDArray

from goalnet_data.scene.categories import AgentCategory


@dataclasses.dataclass(frozen=True)
class AgentTracks:
    """All agents of a scene over T frames, one array per field.

    Shapes: A agents, T frames. Values at invalid entries are unspecified (finite) and must be masked.

    Attributes:
        ids: (A,) str agent ids (nuScenes instance tokens, MCAP track ids).
        category: (A,) int8 :class:`AgentCategory` values.
        timestamps_us: (T,) int64 strictly increasing frame times.
        x: (A, T) float64 box centre x, metres, world frame.
        y: (A, T) float64 box centre y.
        yaw: (A, T) float64 heading, rad, counter-clockwise from +x.
        length: (A, T) float64 box length (along the heading), metres.
        width: (A, T) float64 box width.
        valid: (A, T) bool, the agent is observed at that frame.
        parked: (A, T) bool, the agent is parked at that frame.
        is_ego: (A,) bool, the recording vehicle.
    """

    ids: NDArray[np.str_]
    category: NDArray[np.int8]
    timestamps_us: NDArray[np.int64]
    x: NDArray[np.float64]
    y: NDArray[np.float64]
    yaw: NDArray[np.float64]
    length: NDArray[np.float64]
    width: NDArray[np.float64]
    valid: NDArray[np.bool_]
    parked: NDArray[np.bool_]
    is_ego: NDArray[np.bool_]

    def __post_init__(self) -> None:
        """Coerce dtypes and check shapes; invalid entries are zeroed so they are always finite."""
        ids = np.asarray(self.ids, dtype=np.str_).reshape(-1)
        n = len(ids)
        ts = np.asarray(self.timestamps_us, dtype=np.int64).reshape(-1)
        t = len(ts)
        if t and (np.diff(ts) <= 0).any():
            raise ValueError("AgentTracks.timestamps_us must be strictly increasing")
        if len(set(ids.tolist())) != n:
            raise ValueError("AgentTracks.ids must be unique")
        object.__setattr__(self, "ids", ids)
        object.__setattr__(self, "timestamps_us", ts)
        cat = np.asarray(self.category, dtype=np.int8).reshape(-1)
        if cat.shape != (n,):
            raise ValueError(f"AgentTracks.category: expected shape ({n},), got {cat.shape}")
        if n and (cat.min() < 0 or cat.max() >= len(AgentCategory)):
            raise ValueError("AgentTracks.category: values must be AgentCategory values")
        object.__setattr__(self, "category", cat)
        valid = np.asarray(self.valid, dtype=bool)
        if valid.shape != (n, t):
            raise ValueError(f"AgentTracks.valid: expected shape ({n}, {t}), got {valid.shape}")
        object.__setattr__(self, "valid", valid)
        for name in ("x", "y", "yaw", "length", "width"):
            arr = np.asarray(getattr(self, name), dtype=np.float64)
            if arr.shape != (n, t):
                raise ValueError(f"AgentTracks.{name}: expected shape ({n}, {t}), got {arr.shape}")
            if not np.isfinite(arr[valid]).all():
                raise ValueError(f"AgentTracks.{name}: non-finite value at a valid frame")
            object.__setattr__(self, name, np.where(valid, arr, 0.0))
        for name, shape in (("parked", (n, t)), ("is_ego", (n,))):
            arr = np.asarray(getattr(self, name), dtype=bool)
            if arr.shape != shape:
                raise ValueError(f"AgentTracks.{name}: expected shape {shape}, got {arr.shape}")
            object.__setattr__(self, name, arr)

    @property
    def num_agents(self) -> int:
        """A."""
        return len(self.ids)

    @property
    def num_frames(self) -> int:
        """T."""
        return len(self.timestamps_us)

    def xy(self) -> NDArray[np.float64]:
        """(A, T, 2) positions."""
        return np.stack([self.x, self.y], axis=-1)

    def categories(self) -> list[AgentCategory]:
        """(A,) categories as Enums."""
        return [AgentCategory(int(c)) for c in self.category]
