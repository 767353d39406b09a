"""Pipeline configs: the feature config plus build options, loaded from TOML files in ``pipelines/``.

A pipeline file has a top-level ``name`` and one table per config section (``[goals]``, ``[kinematics]``,
``[timing]``, ``[labels]``, ``[raster]``, ``[build]``); every key is optional and defaults to the paper's value.
Unknown sections or keys are errors naming the file and key. The canonical JSON of the resolved config is
hashed into the manifest and the build fingerprint.
"""

from __future__ import annotations

import dataclasses
import hashlib
import json
import tomllib
from pathlib import Path
from typing import Any

from goalnet_data.config import FeatureConfig, GoalConfig, KinematicsConfig, LabelConfig, RasterConfig, TimingConfig
from goalnet_data.errors import GoalnetError
from goalnet_data.map.lane_graph import LaneType
from goalnet_data.shards import schema as S

PIPELINES_DIR = Path(__file__).resolve().parents[2] / "pipelines"
"""Where named pipelines live in a source checkout."""

DEFAULT_PIPELINE = "goalnet-paper"


class PipelineConfigError(GoalnetError):
    """A pipeline file cannot be used."""


@dataclasses.dataclass(frozen=True)
class BuildOptions:
    """How rows are selected and stored (not in the paper).

    Attributes:
        shard_max_rows: a shard is closed once it holds at least this many rows; scenes are never split.
        record_batch_rows: rows per Arrow record batch (random access granularity).
        zstd_level: zstd compression level of the IPC buffers.
        include_parked: also write rows for parked vehicles (flagged ``is_parked``); App. B.1 excludes them.
    """

    shard_max_rows: int = 4096
    record_batch_rows: int = 64
    zstd_level: int = 3
    include_parked: bool = False

    def __post_init__(self) -> None:
        """Check ranges."""
        if self.shard_max_rows < 1 or self.record_batch_rows < 1 or not 1 <= self.zstd_level <= 22:
            raise ValueError("BuildOptions: shard_max_rows, record_batch_rows >= 1 and zstd_level in 1..22 required")


@dataclasses.dataclass(frozen=True)
class PipelineConfig:
    """A named, complete pipeline configuration."""

    name: str = DEFAULT_PIPELINE
    features: FeatureConfig = dataclasses.field(default_factory=FeatureConfig)
    build: BuildOptions = dataclasses.field(default_factory=BuildOptions)

    def __post_init__(self) -> None:
        """The feature shapes must be the ones the shard schema stores."""
        f = self.features
        fixed = {
            "goals.num_points": (f.goals.num_points, S.GOAL_POINTS),
            "timing.future_steps": (f.timing.future_steps, S.FUTURE_STEPS),
            "timing.rollout_steps": (f.timing.rollout_steps, S.FUTURE_STEPS),
            "timing.history_steps + 1": (f.timing.history_steps + 1, S.HISTORY_POINTS),
            "raster.along_cells": (f.raster.along_cells, S.RASTER_SHAPE[1]),
            "raster.cross_cells": (f.raster.cross_cells, S.RASTER_SHAPE[2]),
            "raster.num_neighbors": (f.raster.num_neighbors, S.NEIGHBORS),
        }
        for key, (got, want) in fixed.items():
            if got != want:
                raise ValueError(
                    f"pipeline {self.name!r}: {key} = {got}, but shard schema {S.SCHEMA_VERSION} stores {want}"
                )

    def to_dict(self) -> dict[str, Any]:
        """JSON-ready dict."""
        return {"name": self.name, "features": self.features.to_dict(), "build": dataclasses.asdict(self.build)}

    def config_hash(self) -> str:
        """sha256 of the canonical JSON of everything but the name."""
        body = {k: v for k, v in self.to_dict().items() if k != "name"}
        return "sha256:" + hashlib.sha256(json.dumps(body, sort_keys=True, separators=(",", ":")).encode()).hexdigest()


_SECTIONS: dict[str, type[Any]] = {
    "goals": GoalConfig,
    "kinematics": KinematicsConfig,
    "timing": TimingConfig,
    "labels": LabelConfig,
    "raster": RasterConfig,
    "build": BuildOptions,
}


def _section(path: str, name: str, cls: type[Any], values: Any) -> Any:
    if not isinstance(values, dict):
        raise PipelineConfigError(f"{path}: [{name}] must be a table")
    known = {f.name: f for f in dataclasses.fields(cls)}
    kwargs: dict[str, Any] = {}
    for key, value in values.items():
        if key not in known:
            raise PipelineConfigError(f"{path}: [{name}] unknown key {key!r} (known: {', '.join(sorted(known))})")
        if cls is GoalConfig and key == "lane_types":
            try:
                value = tuple(LaneType[v] for v in value)
            except KeyError as exc:
                raise PipelineConfigError(f"{path}: [goals] lane_types: unknown lane type {exc}") from None
        kwargs[key] = value
    try:
        return cls(**kwargs)
    except (TypeError, ValueError) as exc:
        raise PipelineConfigError(f"{path}: [{name}]: {exc}") from None


def kinematics_of(where: str, config: Any) -> KinematicsConfig:
    """The ``KinematicsConfig`` of a manifest's pipeline config (``PipelineRef.config``), checked like a TOML table.

    Raises:
        PipelineConfigError: the section is not a table or holds unknown keys or invalid values.
    """
    features = config.get("features", {}) if isinstance(config, dict) else None
    if not isinstance(features, dict):
        raise PipelineConfigError(f"{where}: [features] must be a table")
    kinematics: KinematicsConfig = _section(where, "kinematics", KinematicsConfig, features.get("kinematics", {}))
    return kinematics


def load_pipeline(name_or_path: str | Path | None = None) -> PipelineConfig:
    """Load a pipeline by file path or by name (``pipelines/<name>.toml``); None gives the paper's defaults.

    Raises:
        PipelineConfigError: missing file, bad TOML, unknown sections or keys, invalid values.
    """
    if name_or_path is None:
        return PipelineConfig()
    path = Path(name_or_path)
    if not path.suffix and not path.exists():
        path = PIPELINES_DIR / f"{name_or_path}.toml"
    if not path.is_file():
        raise PipelineConfigError(f"{path}: pipeline file not found")
    try:
        data = tomllib.loads(path.read_text())
    except tomllib.TOMLDecodeError as exc:
        raise PipelineConfigError(f"{path}: invalid TOML: {exc}") from None
    name = data.pop("name", path.stem)
    if not isinstance(name, str):
        raise PipelineConfigError(f"{path}: name must be a string")
    unknown = sorted(set(data) - set(_SECTIONS))
    if unknown:
        raise PipelineConfigError(f"{path}: unknown section(s) {unknown} (known: {', '.join(_SECTIONS)})")
    parts = {key: _section(str(path), key, cls, data.get(key, {})) for key, cls in _SECTIONS.items()}
    build = parts.pop("build")
    try:
        return PipelineConfig(name=name, features=FeatureConfig(**parts), build=build)
    except ValueError as exc:
        raise PipelineConfigError(f"{path}: {exc}") from None
