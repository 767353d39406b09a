"""Model and training configuration: frozen dataclasses, JSON round trips, defaults with their source.

Values the paper fixes cite the section; values it leaves open say "not in the paper" with the reason for the
choice. A checkpoint carries the whole :class:`TrainConfig` as JSON, so a run can be rebuilt from it alone.
"""

from __future__ import annotations

import dataclasses
import enum
from typing import Any


class ModelKind(enum.Enum):
    """Which predictor to train (Sec. 4.2 baselines, Sec. 3 GoalNet)."""

    GOALNET = "goalnet"
    MTP = "mtp"
    MULTIPATH = "multipath"
    COVERNET = "covernet"
    CV = "cv"
    CTRV = "ctrv"

    @property
    def trainable(self) -> bool:
        """Physics baselines have no parameters."""
        return self not in (ModelKind.CV, ModelKind.CTRV)

    @property
    def uses_bev(self) -> bool:
        """The learned baselines read the actor-centric BEV raster (App. B.2)."""
        return self in (ModelKind.MTP, ModelKind.MULTIPATH, ModelKind.COVERNET)


class BevChannel(enum.IntEnum):
    """Channels of the baselines' BEV raster (App. B.2: map, sign / signal and actor-history channels).

    Drawn from each row's map context (``goalnet_data.map_context``) and actors; pixel values in [0, 1] unless
    stated. Map: VEHICLE_LANE (vehicle and bus lane centerlines), LANE_COS / LANE_SIN (the lane's direction in
    the actor frame on its centerline pixels, in [-1, 1]), INTERSECTION_LANE, BIKE_LANE, CROSSWALK and
    DRIVABLE_AREA (filled polygons), STOP_LINE (stop lines of lights, crossings, turns). Signs and signals:
    STOP_SIGN, YIELD_SIGN (their stop lines), RED_LIGHT, YELLOW_LIGHT, GREEN_LIGHT (the lanes their light
    controls, in its state at the sample time), LIGHT (every light's position, whatever its state: nuScenes has
    no states). Actors: NEIGHBOR_BOX (the 20 closest actors' boxes), NEIGHBOR_SPEED (their speed / 10 m/s),
    NEIGHBOR_HISTORY (their 2 s past, polylines faded from 0.2 (t - 2 s) to 1.0 (now)), ACTOR_HISTORY (the
    target's 2 s past, faded alike), ACTOR_BOX (the target, "the ego" of an actor-centric raster).
    """

    VEHICLE_LANE = 0
    LANE_COS = 1
    LANE_SIN = 2
    INTERSECTION_LANE = 3
    BIKE_LANE = 4
    CROSSWALK = 5
    DRIVABLE_AREA = 6
    STOP_LINE = 7
    STOP_SIGN = 8
    YIELD_SIGN = 9
    RED_LIGHT = 10
    YELLOW_LIGHT = 11
    GREEN_LIGHT = 12
    LIGHT = 13
    NEIGHBOR_BOX = 14
    NEIGHBOR_SPEED = 15
    NEIGHBOR_HISTORY = 16
    ACTOR_HISTORY = 17
    ACTOR_BOX = 18


LEGACY_BEV_CHANNELS = 4
"""Channels of the goal-path-only raster (``BevConfig.map_context = False``): goal paths, neighbour occupancy,
neighbour speed / 10, actor history and box."""


@dataclasses.dataclass(frozen=True)
class BevConfig:
    """Actor-centric bird's-eye-view raster for the baselines (App. B.2, shrunk to train on CPU).

    The paper crops a (64, 64) patch over 40 m x 40 m from a scene image with 8 map channels, 3 sign / signal
    channels and a 2 s history of every actor. Here each row's stored map context is drawn: channels in
    :class:`BevChannel`. ``map_context = False`` draws the older goal-path-only raster instead
    (:data:`LEGACY_BEV_CHANNELS`; what the baselines saw before schema 1.1, kept to measure what the map adds).

    Attributes:
        size_px: image side, pixels.
        resolution_m: metres per pixel (not in the paper: 1 m keeps the image small on CPU).
        ahead_m: metres in front of the actor that the image covers (the rest lies behind it).
        map_context: draw the map context (App. B.2's input); False: the goal-path-only raster.
    """

    size_px: int = 48
    resolution_m: float = 1.0
    ahead_m: float = 36.0
    map_context: bool = True

    def __post_init__(self) -> None:
        """Check ranges."""
        if self.size_px < 8 or not self.resolution_m > 0 or not 0 < self.ahead_m <= self.size_px * self.resolution_m:
            raise ValueError(f"BevConfig: size_px >= 8, resolution_m > 0, 0 < ahead_m <= extent required: {self}")

    @property
    def channels(self) -> int:
        """Number of raster channels."""
        return len(BevChannel) if self.map_context else LEGACY_BEV_CHANNELS


@dataclasses.dataclass(frozen=True)
class ModelConfig:
    """Architecture and loss settings.

    Attributes:
        kind: the predictor.
        temporal_modes: M, temporal modes per spatial mode (Sec. 3.4: GoalNet-1T M = 1, GoalNet-2T M = 2).
        hidden: width of every MLP and the history RNN (not in the paper).
        cnn_channels: channels of the three (3, 1) path-raster convolutions (App. A.2; width not in the paper).
        pool_along: along-path cells left after the max pooling of the path raster encoder (not in the paper:
            a global max would drop where along the path a stop line or an actor is).
        cross_track_weight: gamma > 1 of the regression loss (Sec. 3.6; the value is not in the paper).
        regression_weight: weight of the regression loss against the classification loss (not in the paper).
        residual: every model's output is an offset from constant-speed motion ``(v t, 0)`` in each mode's frame:
            GoalNet's goal modes along their goal path (lane following at the current speed), its goal-free mode
            and MTP along the heading (constant velocity); MultiPath's anchors and CoverNet's set are built from
            and added to the constant-velocity base too (so all four share one parameterisation). False: every
            model predicts the trajectory directly, as in the paper. Not in the paper; the same outputs, much
            easier to fit with small models.
        output_scale_m: head outputs are multiplied by this (keeps the last layer's outputs near unit scale).
        input_scale_m: positions fed to the networks are divided by this.
        mtp_modes: MTP modes (Sec. 4.2: 3).
        num_anchors: MultiPath anchors from k-means (Sec. 4.2: 64), or the CoverNet set size once built.
        covernet_epsilon_m: CoverNet's coverage tolerance epsilon (max pointwise distance), metres (the paper's
            nuScenes set of 2206 trajectories is the devkit's epsilon = 2 m set).
        trajectory_set_path: CoverNet only: load a published fixed trajectory set from this file instead of
            building one from the training futures (format in
            :func:`goalnet_model.trajectory_sets.load_trajectory_set`); its members are used as they are, absolute
            (not offsets from the constant-speed base).
        path_rasters: GoalNet ablation (Table 3): False drops the path rasters (goal nodes carry no raster features).
        rollout_edges: GoalNet ablation (Table 3): False drops the path edge features (the rollout in each path frame).
        path_frame: GoalNet ablation (Table 3): False represents each goal's edge input and output in the actor
            frame instead of its path frame: the edge carries the rollout in the actor frame and the goal path
            (every 8th point, actor frame), and the goal modes regress actor-frame trajectories.
        bev: the baselines' raster.
        bev_dropout: BEV baselines only (not in the paper): dropout probability on the BEV encoder's pooled CNN
            features and its MLP output during training (regularisation; 0: off, the model as before).
    """

    kind: ModelKind = ModelKind.GOALNET
    temporal_modes: int = 1
    hidden: int = 64
    cnn_channels: int = 16
    pool_along: int = 8
    cross_track_weight: float = 2.0
    regression_weight: float = 1.0
    residual: bool = True
    output_scale_m: float = 5.0
    input_scale_m: float = 10.0
    mtp_modes: int = 3
    num_anchors: int = 64
    covernet_epsilon_m: float = 2.0
    trajectory_set_path: str | None = None
    path_rasters: bool = True
    rollout_edges: bool = True
    path_frame: bool = True
    bev: BevConfig = dataclasses.field(default_factory=BevConfig)
    bev_dropout: float = 0.0

    def __post_init__(self) -> None:
        """Check ranges."""
        if not 0.0 <= self.bev_dropout < 1.0:
            raise ValueError(f"ModelConfig: bev_dropout must be in [0, 1), got {self.bev_dropout}")
        if self.temporal_modes < 1 or self.hidden < 1 or self.cnn_channels < 1 or self.pool_along < 1:
            raise ValueError(f"ModelConfig: temporal_modes, hidden, cnn_channels, pool_along >= 1 required: {self}")
        if not self.cross_track_weight > 0 or self.mtp_modes < 1 or self.num_anchors < 1:
            raise ValueError(f"ModelConfig: cross_track_weight > 0, mtp_modes, num_anchors >= 1 required: {self}")
        if not self.covernet_epsilon_m > 0 or not self.output_scale_m > 0 or not self.input_scale_m > 0:
            raise ValueError(f"ModelConfig: covernet_epsilon_m, output_scale_m, input_scale_m > 0 required: {self}")

    @property
    def ablation_suffix(self) -> str:
        """`` (no path rasters)`` etc. for a GoalNet ablation; empty for the full model."""
        off = [
            name
            for name, on in (
                ("no path rasters", self.path_rasters),
                ("no rollout edges", self.rollout_edges),
                ("actor frame", self.path_frame),
            )
            if not on
        ]
        return f" ({', '.join(off)})" if off else ""

    @property
    def display_name(self) -> str:
        """Name as the paper's tables write it."""
        names = {
            ModelKind.GOALNET: f"GoalNet-{self.temporal_modes}T{self.ablation_suffix}",
            ModelKind.MTP: "MTP",
            ModelKind.MULTIPATH: "MultiPath",
            ModelKind.COVERNET: "CoverNet",
            ModelKind.CV: "Constant velocity",
            ModelKind.CTRV: "Constant velocity + yaw rate",
        }
        return names[self.kind]


@dataclasses.dataclass(frozen=True)
class TrainConfig:
    """One training run.

    Attributes:
        model: the architecture.
        epochs: passes over the training rows.
        batch_size: actors per step.
        lr: AdamW learning rate (not in the paper).
        cosine_decay: decay the learning rate along a cosine from ``lr`` to ``lr * min_lr_ratio`` over the run
            (``max_steps`` or ``epochs`` x the estimated steps per epoch); False keeps it constant.
        min_lr_ratio: final learning rate over ``lr``.
        weight_decay: AdamW weight decay.
        grad_clip: gradient norm clip (0 disables).
        seed: seeds torch, numpy and the shuffle.
        max_steps: stop after this many optimizer steps (0: no limit).
        val_every: validate every this many steps (0: at the end of each epoch only).
        val_fraction: share of the training dataset's scenes held out for validation when no ``val_shards``.
        num_workers: DataLoader worker processes.
        shuffle_buffer: record batches mixed per shuffle group.
        anchor_samples: training futures used to fit MultiPath anchors / the CoverNet set.
        cache_mb: decoded training rows kept in memory per reader across epochs (0: read every epoch).
        bev_cache_mb: BEV baselines only: rendered BEV rasters of training rows kept in memory per reader across
            epochs (:class:`goalnet_model.bev_cache.BevCache`, sparse and lossless: training is bit-identical with
            and without it; under 10 kB a real nuScenes-mini row at the default 48 px, so 1024 MiB hold about
            100k rows). 0: redraw every row every epoch.
        observation_noise_m: training-time augmentation (not in the paper): per-axis standard deviation, metres,
            of Gaussian noise added to every past history point of a training row, with the row's velocity,
            acceleration, speed and kinematic rollouts recomputed from the noisy points
            (:func:`goalnet_model.augment.observation_noise`); mimics the box noise of annotated tracks so that a
            model trained on exact synthetic tracks does not trust finite-difference accelerations. 0: off.
        acceleration_noise_mps2: training-time augmentation (not in the paper): per-axis standard deviation,
            m/s^2, of Gaussian noise added to a training row's acceleration, with its kinematic rollouts
            recomputed (:func:`goalnet_model.augment.acceleration_noise`; positions and velocity unchanged).
            On real nuScenes-mini the row acceleration does not predict the future while on synthetic worlds it
            does; the default is chosen in ``results/realism/transfer.md``. 0: off.
        bev_group_dropout: BEV baselines only, training-time augmentation (not in the paper): probability that a
            training row's lane, area, control or neighbour channel group is set to 0 (each group independently;
            :func:`goalnet_model.augment.bev_augment`). 0: off.
        bev_lane_dilation: BEV baselines only, augmentation: probability that a training row's lane layers are
            drawn 2 px thick (a 2 x 2 dilation). 0: off.
        bev_neighbor_drop: BEV baselines only, augmentation: probability that each neighbour (a connected blob
            of neighbour box / history pixels) is removed from a training row's raster. 0: off.
    """

    model: ModelConfig = dataclasses.field(default_factory=ModelConfig)
    epochs: int = 10
    batch_size: int = 64
    lr: float = 2e-3
    cosine_decay: bool = True
    min_lr_ratio: float = 0.05
    weight_decay: float = 1e-4
    grad_clip: float = 5.0
    seed: int = 0
    max_steps: int = 0
    val_every: int = 0
    val_fraction: float = 0.1
    num_workers: int = 0
    shuffle_buffer: int = 8
    anchor_samples: int = 20000
    cache_mb: int = 2048
    bev_cache_mb: int = 1024
    observation_noise_m: float = 0.0
    acceleration_noise_mps2: float = 0.0
    bev_group_dropout: float = 0.0
    bev_lane_dilation: float = 0.0
    bev_neighbor_drop: float = 0.0

    def __post_init__(self) -> None:
        """Check ranges."""
        if not 0.0 <= self.observation_noise_m <= 5.0:
            raise ValueError(f"TrainConfig: observation_noise_m must be in [0, 5] m, got {self.observation_noise_m}")
        if not 0.0 <= self.acceleration_noise_mps2 <= 50.0:
            raise ValueError(
                f"TrainConfig: acceleration_noise_mps2 must be in [0, 50] m/s^2, got {self.acceleration_noise_mps2}"
            )
        for name in ("bev_group_dropout", "bev_lane_dilation", "bev_neighbor_drop"):
            if not 0.0 <= getattr(self, name) <= 1.0:
                raise ValueError(f"TrainConfig: {name} must be a probability in [0, 1], got {getattr(self, name)}")
        if self.epochs < 1 or self.batch_size < 1 or not self.lr > 0 or self.max_steps < 0 or self.val_every < 0:
            raise ValueError(f"TrainConfig: epochs, batch_size >= 1, lr > 0, max_steps, val_every >= 0: {self}")
        if self.cache_mb < 0 or self.bev_cache_mb < 0:
            raise ValueError(f"TrainConfig: cache_mb and bev_cache_mb must be >= 0: {self}")
        if not 0.0 <= self.val_fraction < 1.0 or self.num_workers < 0 or self.shuffle_buffer < 1:
            raise ValueError(f"TrainConfig: val_fraction in [0, 1), num_workers >= 0, shuffle_buffer >= 1: {self}")

    def to_dict(self) -> dict[str, Any]:
        """JSON-ready dict (enums by value)."""
        out: dict[str, Any] = _to_json(dataclasses.asdict(self))
        return out

    @classmethod
    def from_dict(cls, d: dict[str, Any]) -> TrainConfig:
        """Inverse of :meth:`to_dict`; unknown keys are errors."""
        m = dict(d.get("model", {}))
        bev = BevConfig(**m.pop("bev", {}))
        if "kind" in m:
            m["kind"] = ModelKind(m["kind"])
        model = ModelConfig(bev=bev, **m)
        rest = {k: v for k, v in d.items() if k != "model"}
        return cls(model=model, **rest)


def _to_json(value: Any) -> Any:
    if isinstance(value, enum.Enum):
        return value.value
    if isinstance(value, dict):
        return {k: _to_json(v) for k, v in value.items()}
    if isinstance(value, list | tuple):
        return [_to_json(v) for v in value]
    return value
