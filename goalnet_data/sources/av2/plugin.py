"""Registry entry of ``--source av2`` (light: pyarrow is imported only by the factory)."""

from __future__ import annotations

import dataclasses
from pathlib import Path
from typing import Any

from goalnet_data.pipeline.source import SceneSource
from goalnet_data.sources.av2.categories import category_table
from goalnet_data.sources.registry import SourceOptionError, SourcePlugin, option


@dataclasses.dataclass(frozen=True)
class Av2Options:
    """Options of ``--source av2``."""

    dataroot: str | None = option(
        "--dataroot", "dataset root folder (av2: <dataroot>/<split>/<scenario_id>/, or one split folder)",
        metavar="DIR",
    )  # fmt: skip
    split: str | None = option("--split", "split folder to build (av2: train, val, ...; default: every split)")
    targets: str = option(
        "--targets", "rows to build (av2: all = App. B.1 vehicles, scored = focal + scored tracks, focal)",
        default="all", choices=("all", "scored", "focal"),
    )  # fmt: skip
    anchor: str = option(
        "--anchor", "phase of the 2 Hz frames (av2: current = on the last observed step, first = from step 0)",
        default="current", choices=("current", "first"),
    )  # fmt: skip


def _validate(options: Av2Options) -> None:
    if options.dataroot is None:
        raise SourceOptionError("--source av2 needs --dataroot DIR")


def _factory(options: Av2Options) -> SceneSource:
    from goalnet_data.sources.av2.build_source import Av2Config, Av2Source

    assert options.dataroot is not None
    return Av2Source(options.dataroot, options.split, Av2Config(targets=options.targets, anchor=options.anchor))


def _input_files(source: Any) -> list[tuple[str, Path]]:
    files: list[tuple[str, Path]] = source.input_files()
    return files


PLUGIN = SourcePlugin(
    name="av2",
    summary="Argoverse 2 motion forecasting (scenario parquet + log map archive JSON)",
    options=Av2Options,
    factory=_factory,
    categories=category_table,
    input_files=_input_files,
    validate=_validate,
)
