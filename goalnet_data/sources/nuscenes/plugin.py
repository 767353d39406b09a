"""Registry entry of ``--source nuscenes`` (light: the reader is imported only by the factory)."""

from __future__ import annotations

import dataclasses
from pathlib import Path
from typing import Any

from goalnet_data.pipeline.source import SceneSource
from goalnet_data.sources.nuscenes.categories import category_table
from goalnet_data.sources.registry import SourcePlugin, option


@dataclasses.dataclass(frozen=True)
class NuScenesOptions:
    """Options of ``--source nuscenes``."""

    dataroot: str | None = option(
        "--dataroot", "dataset root folder (nuscenes default: the embedded sample dataset)", metavar="DIR"
    )
    version: str | None = option(
        "--version", "tables folder, any name (v1.0-mini, v1.01-train, ...; default: the dataroot's only one)"
    )
    split: str | None = option(
        "--split", "split to build (nuscenes: mini_train, val, prediction:train_val, ...; default: every scene)"
    )


def _factory(options: NuScenesOptions) -> SceneSource:
    from goalnet_data.sources.nuscenes.build_source import source_from_options

    return source_from_options(options.dataroot, options.version, options.split)


def _input_files(source: Any) -> list[tuple[str, Path]]:
    files: list[tuple[str, Path]] = source.input_files()
    return files


PLUGIN = SourcePlugin(
    name="nuscenes",
    summary="nuScenes-format dataroot (tables + map expansion v1.3)",
    options=NuScenesOptions,
    factory=_factory,
    categories=category_table,
    input_files=_input_files,
    category_note="a name matches a listed prefix exactly or as 'prefix.*' (vehicle.bus.rigid -> BUS); others: OTHER",
)
