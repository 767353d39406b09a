"""Traffic controls: stop lines by type and traffic lights with states over time."""

from __future__ import annotations

import dataclasses
import enum

import numpy as np
from numpy.typing import NDArray


class StopLineType(enum.Enum):
    """Stop-line types of the nuScenes map expansion (and the goalnet MCAP lane map)."""

    STOP_SIGN = 0
    YIELD = 1
    TRAFFIC_LIGHT = 2
    PED_CROSSING = 3
    TURN_STOP = 4


class LightState(enum.Enum):
    """Traffic-light state. Sources without states (nuScenes) report UNKNOWN."""

    UNKNOWN = 0
    RED = 1
    YELLOW = 2
    GREEN = 3


@dataclasses.dataclass(frozen=True)
class StopLine:
    """A stop line: an area (polygon), as nuScenes stores it.

    Attributes:
        id: stop-line id.
        polygon: (V, 2) float64 polygon vertices, V >= 3 (closed implicitly).
        type: :class:`StopLineType`.
    """

    id: str
    polygon: NDArray[np.float64]
    type: StopLineType

    def __post_init__(self) -> None:
        """Coerce and check the polygon."""
        p = np.asarray(self.polygon, dtype=np.float64)
        if p.ndim != 2 or p.shape[1] != 2 or len(p) < 1:
            raise ValueError(f"stop line {self.id!r}: polygon must have shape (V, 2), V >= 1, got {p.shape}")
        if not np.isfinite(p).all():
            raise ValueError(f"stop line {self.id!r}: polygon contains non-finite coordinates")
        object.__setattr__(self, "polygon", p)


@dataclasses.dataclass(frozen=True)
class TrafficLight:
    """A traffic light and its state over time.

    Attributes:
        id: light id.
        position: (2,) float64 position in the world.
        lane_ids: ids of the lanes it controls (entering them is governed by the light); may be empty.
        state_timestamps_us: (S,) int64 ascending times of state reports; may be empty.
        states: (S,) int8 :class:`LightState` values; a state holds until the next report.
    """

    id: str
    position: NDArray[np.float64]
    lane_ids: tuple[str, ...] = ()
    state_timestamps_us: NDArray[np.int64] = dataclasses.field(default_factory=lambda: np.zeros(0, np.int64))
    states: NDArray[np.int8] = dataclasses.field(default_factory=lambda: np.zeros(0, np.int8))

    def __post_init__(self) -> None:
        """Coerce and check fields."""
        pos = np.asarray(self.position, dtype=np.float64).reshape(-1)
        if pos.shape != (2,) or not np.isfinite(pos).all():
            raise ValueError(f"traffic light {self.id!r}: position must be 2 finite numbers, got {self.position}")
        ts = np.asarray(self.state_timestamps_us, dtype=np.int64).reshape(-1)
        st = np.asarray(self.states, dtype=np.int8).reshape(-1)
        if ts.shape != st.shape:
            raise ValueError(f"traffic light {self.id!r}: {len(ts)} state timestamps but {len(st)} states")
        if (np.diff(ts) < 0).any():
            raise ValueError(f"traffic light {self.id!r}: state timestamps must be ascending")
        if len(st) and (st.min() < 0 or st.max() >= len(LightState)):
            raise ValueError(f"traffic light {self.id!r}: state values must be LightState values")
        object.__setattr__(self, "position", pos)
        object.__setattr__(self, "lane_ids", tuple(self.lane_ids))
        object.__setattr__(self, "state_timestamps_us", ts)
        object.__setattr__(self, "states", st)

    def state_at(self, timestamp_us: int) -> LightState:
        """The last reported state at or before ``timestamp_us``; UNKNOWN before the first report."""
        k = int(np.searchsorted(self.state_timestamps_us, timestamp_us, side="right")) - 1
        return LightState(int(self.states[k])) if k >= 0 else LightState.UNKNOWN
