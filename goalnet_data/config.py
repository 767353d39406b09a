"""Feature configuration: the paper's constants in one frozen place.

Every default cites the section of Zhang et al., "Map-Adaptive Goal-Based Trajectory Prediction" (CoRL 2020)
it comes from. Values the paper does not fix are marked "not in the paper" with the reason for the choice.
"""

from __future__ import annotations

import dataclasses
import enum
import json
import math
from typing import Any

from goalnet_data.map.lane_graph import LaneType


@dataclasses.dataclass(frozen=True)
class GoalConfig:
    """Goal proposal (Sec. 3.1, App. A.2 "Path Generation").

    Attributes:
        search_radius_m: r, starting lanes are those whose centerline passes within r of the box centroid
            (App. A.2: r = 2 m).
        path_length_m: d, lane sequences are followed out to this distance (App. A.2: d = 80 m).
        point_spacing_m: sampling interval of the path points (App. A.2: 1 m).
        heading_filter_rad: not in the paper (default None = no filter, as in the paper). When set, a starting
            lane is kept only if its direction at the projection differs from the actor's yaw by at most this.
        max_paths: not in the paper (the paper keeps all paths). Cap on goal paths per actor, so that a dense lane
            graph cannot explode; 256 keeps every path real maps produce (a ladder of 8 crossovers within 80 m
            gives 2^8). Paths beyond it are dropped in the canonical order; such rows are flagged
            (``goals_capped``) and counted in ``GoalStats.truncated_actors``.
        lane_types: lane types vehicles may follow (vehicles use VEHICLE and BUS lanes, never BIKE lanes).
    """

    search_radius_m: float = 2.0
    path_length_m: float = 80.0
    point_spacing_m: float = 1.0
    heading_filter_rad: float | None = None
    max_paths: int = 256
    lane_types: tuple[LaneType, ...] = (LaneType.VEHICLE, LaneType.BUS)

    def __post_init__(self) -> None:
        """Check ranges."""
        if not self.search_radius_m > 0:
            raise ValueError(f"GoalConfig.search_radius_m must be > 0, got {self.search_radius_m}")
        if not self.point_spacing_m > 0 or not self.path_length_m >= 2 * self.point_spacing_m:
            raise ValueError(
                f"GoalConfig needs point_spacing_m > 0 and path_length_m >= 2 * point_spacing_m, "
                f"got {self.point_spacing_m}, {self.path_length_m}"
            )
        if self.heading_filter_rad is not None and not 0 < self.heading_filter_rad <= math.pi:
            raise ValueError(f"GoalConfig.heading_filter_rad must be in (0, pi], got {self.heading_filter_rad}")
        if self.max_paths < 1:
            raise ValueError(f"GoalConfig.max_paths must be >= 1, got {self.max_paths}")

    @property
    def num_points(self) -> int:
        """Points per goal path: d / spacing (80). Point j lies at along-track j * spacing."""
        return round(self.path_length_m / self.point_spacing_m)


@dataclasses.dataclass(frozen=True)
class KinematicsConfig:
    """Finite-difference state estimation (not fixed by the paper; matches nuscenes-devkit's PredictHelper).

    Attributes:
        window_s: velocity is the backward difference of positions ``window_s`` apart and acceleration the
            backward difference of two such velocities (2 Hz keyframes: the previous annotation, as the devkit).
        acceleration_fit_s: None (default) keeps that second backward difference. A span in seconds instead
            makes the acceleration twice the quadratic coefficient of a least-squares fit of the positions
            observed in the last ``acceleration_fit_s`` (a tracker-like smoothed estimate; Sec. 3 takes the
            states from a tracker): it needs at least 4 valid points (3 would give the second difference
            again) reaching back to within ``window_s / 2`` of the span's start, else the acceleration is
            invalid. Must be >= 3 * ``window_s`` - the span of 4 points. Velocity and yaw rate are unchanged.
    """

    window_s: float = 0.5
    acceleration_fit_s: float | None = None

    def __post_init__(self) -> None:
        """Check ranges."""
        if not self.window_s > 0:
            raise ValueError(f"KinematicsConfig.window_s must be > 0, got {self.window_s}")
        fit = self.acceleration_fit_s
        numeric = isinstance(fit, int | float) and not isinstance(fit, bool)
        if fit is not None and not (numeric and fit >= 3 * self.window_s - 1e-9):
            raise ValueError(
                f"KinematicsConfig.acceleration_fit_s must be None or >= 3 * window_s = {3 * self.window_s}, got {fit}"
            )


@dataclasses.dataclass(frozen=True)
class TimingConfig:
    """Time horizons (Sec. 3: 2 s history, 6 s future; App. A.2: rollout at 2 Hz over 6 s).

    Attributes:
        future_steps: ground-truth future points (6 s at 2 Hz = 12).
        future_step_s: spacing of future and rollout points (2 Hz).
        rollout_steps: kinematic rollout points (App. A.2: 2 Hz for 6 s = 12).
        history_s: past horizon (Sec. 3: 2 s).
        history_step_s: history spacing (App. A.2 uses 10 Hz on the internal data; nuScenes keyframes are 2 Hz).
        match_tolerance_s: a track frame within this of a wanted time is taken as is; otherwise the track is
            linearly interpolated between its bracketing valid frames if they are at most ``max_gap_s`` apart.
        max_gap_s: longest gap between valid frames that is interpolated.
    """

    future_steps: int = 12
    future_step_s: float = 0.5
    rollout_steps: int = 12
    history_s: float = 2.0
    history_step_s: float = 0.5
    match_tolerance_s: float = 0.05
    max_gap_s: float = 1.0

    def __post_init__(self) -> None:
        """Check ranges."""
        if self.future_steps < 1 or self.rollout_steps < 1:
            raise ValueError("TimingConfig.future_steps and rollout_steps must be >= 1")
        if not (self.future_step_s > 0 and self.history_step_s > 0 and self.history_s >= 0):
            raise ValueError("TimingConfig step sizes must be > 0 and history_s >= 0")

    @property
    def history_steps(self) -> int:
        """Past points excluding the current one (2 s at 2 Hz = 4)."""
        return round(self.history_s / self.history_step_s)


@dataclasses.dataclass(frozen=True)
class LabelConfig:
    """Path auto-labeling (App. A.1).

    Attributes:
        tolerance_m: paths whose max cross-track deviation is within this of the minimum are also followed
            (App. A.1: 0.1 m; inclusive).
        max_deviation_m: the minimum must be strictly below this for any path to be followed (App. A.1: 5.0 m).
    """

    tolerance_m: float = 0.1
    max_deviation_m: float = 5.0

    def __post_init__(self) -> None:
        """Check ranges."""
        if self.tolerance_m < 0 or not self.max_deviation_m > 0:
            raise ValueError("LabelConfig needs tolerance_m >= 0 and max_deviation_m > 0")


@dataclasses.dataclass(frozen=True)
class RasterConfig:
    """Path-relative raster (Sec. 3.3, App. A.2: (8, 80, 4), 1 m x 1 m cells, 20 closest actors).

    Attributes:
        along_cells: cells along the path (80, 1 m each, the path start at the first cell's rear edge).
        cross_cells: cells across the path (4, the path on the central line between cells 1 and 2).
        cell_size_m: cell edge (1 m).
        num_neighbors: closest other actors drawn (20).
        light_lateral_range_m: not in the paper. A traffic light that names no controlled lane is drawn where its
            position projects onto the path, if it lies within this cross-track distance.
    """

    along_cells: int = 80
    cross_cells: int = 4
    cell_size_m: float = 1.0
    num_neighbors: int = 20
    light_lateral_range_m: float = 10.0

    def __post_init__(self) -> None:
        """Check ranges."""
        if self.along_cells < 1 or self.cross_cells < 1 or not self.cell_size_m > 0 or self.num_neighbors < 0:
            raise ValueError("RasterConfig needs positive cell counts and size, num_neighbors >= 0")


@dataclasses.dataclass(frozen=True)
class MapContextConfig:
    """The per-row local map window (not in the paper; App. B.2's baselines see a 40 m x 40 m crop).

    The window is an actor-frame box ``-behind_m <= x <= ahead_m``, ``|y| <= half_width_m``; it contains the
    baselines' default BEV window (``goalnet_model.config.BevConfig``: 48 m square, 36 m ahead) with margin, so a
    BEV of that size or smaller is drawn from the stored context alone.

    Attributes:
        ahead_m: window extent in front of the actor.
        behind_m: extent behind it.
        half_width_m: extent to each side.
        lane_spacing_m: lane centerlines are resampled at this arc-length spacing (their end points kept) ...
        lane_tolerance_m: ... then simplified (Douglas-Peucker): resampled points whose removal keeps the
            polyline within this distance of them are dropped, so straight stretches cost two points (0 keeps
            every resampled point).
        quantum_m: stored map and neighbour-history coordinates are rounded to multiples of this (a power of two,
            exact in float32, so the columns compress about twice as well; 0 disables).
    """

    ahead_m: float = 40.0
    behind_m: float = 16.0
    half_width_m: float = 28.0
    lane_spacing_m: float = 2.0
    lane_tolerance_m: float = 0.05
    quantum_m: float = 1.0 / 64.0

    def __post_init__(self) -> None:
        """Check ranges."""
        if not (self.ahead_m > 0 and self.behind_m >= 0 and self.half_width_m > 0 and self.lane_spacing_m > 0):
            raise ValueError(f"MapContextConfig: extents > 0 (behind_m >= 0) and lane_spacing_m > 0 required: {self}")
        if self.lane_tolerance_m < 0 or self.quantum_m < 0:
            raise ValueError(f"MapContextConfig: lane_tolerance_m and quantum_m must be >= 0: {self}")


@dataclasses.dataclass(frozen=True)
class FeatureConfig:
    """Everything the per-actor features depend on. Passed whole; hashed into build fingerprints."""

    goals: GoalConfig = dataclasses.field(default_factory=GoalConfig)
    kinematics: KinematicsConfig = dataclasses.field(default_factory=KinematicsConfig)
    timing: TimingConfig = dataclasses.field(default_factory=TimingConfig)
    labels: LabelConfig = dataclasses.field(default_factory=LabelConfig)
    raster: RasterConfig = dataclasses.field(default_factory=RasterConfig)
    map_context: MapContextConfig = dataclasses.field(default_factory=MapContextConfig)

    def to_dict(self) -> dict[str, Any]:
        """A JSON-ready dict (Enums by name)."""
        out: dict[str, Any] = _jsonable(dataclasses.asdict(self))
        return out

    def canonical_json(self) -> str:
        """Canonical JSON (sorted keys, no spaces): the input of config hashes."""
        return json.dumps(self.to_dict(), sort_keys=True, separators=(",", ":"))


def _jsonable(value: Any) -> Any:
    if isinstance(value, enum.Enum):
        return value.name
    if isinstance(value, dict):
        return {k: _jsonable(v) for k, v in value.items()}
    if isinstance(value, list | tuple):
        return [_jsonable(v) for v in value]
    return value
