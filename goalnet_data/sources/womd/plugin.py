"""Registry entry of ``--source womd`` (light: protobuf is imported only by the factory)."""

from __future__ import annotations

import dataclasses
from pathlib import Path
from typing import Any

from goalnet_data.pipeline.source import SceneSource
from goalnet_data.scene.categories import AgentCategory
from goalnet_data.sources.registry import SourceOptionError, SourcePlugin, option

CATEGORIES: dict[str, AgentCategory] = {
    "TYPE_VEHICLE": AgentCategory.CAR,
    "TYPE_PEDESTRIAN": AgentCategory.PEDESTRIAN,
    "TYPE_CYCLIST": AgentCategory.BICYCLE,
    "TYPE_OTHER": AgentCategory.OTHER,
    "TYPE_UNSET": AgentCategory.OTHER,
}
"""WOMD ``Track.ObjectType`` -> category (kept equal to :data:`.scenario.OBJECT_CATEGORIES` by a test)."""


@dataclasses.dataclass(frozen=True)
class WomdOptions:
    """Options of ``--source womd``."""

    input: tuple[str, ...] | None = option(
        "--input", "input files or directories (womd: *.tfrecord* files)", nargs="+", metavar="FILE_OR_DIR"
    )
    split: str | None = option("--split", "split name written into the rows (womd default: train)")
    targets: str = option(
        "--targets", "rows to build (womd: all = App. B.1 vehicles, predict = tracks_to_predict, interest)",
        default="all", choices=("all", "predict", "interest"),
    )  # fmt: skip


def _validate(options: WomdOptions) -> None:
    if not options.input:
        raise SourceOptionError("--source womd needs --input FILE_OR_DIR ...")


def _factory(options: WomdOptions) -> SceneSource:
    from goalnet_data.sources.womd.build_source import WomdConfig, WomdSource

    assert options.input is not None
    return WomdSource(options.input, WomdConfig(targets=options.targets, split=options.split or "train"))


def _input_files(source: Any) -> list[tuple[str, Path]]:
    files: list[tuple[str, Path]] = source.input_files()
    return files


PLUGIN = SourcePlugin(
    name="womd",
    summary="Waymo Open Motion Scenario TFRecords (no TensorFlow)",
    options=WomdOptions,
    factory=_factory,
    categories=lambda: dict(CATEGORIES),
    input_files=_input_files,
    validate=_validate,
    category_note="all WOMD vehicles are CAR (one vehicle class); unknown type numbers: OTHER (counted)",
)
