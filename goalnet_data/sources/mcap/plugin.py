"""Registry entry of ``--source mcap`` (light: the MCAP reader is imported only by the factory)."""

from __future__ import annotations

import dataclasses
from pathlib import Path
from typing import Any

from goalnet_data.pipeline.source import SceneSource
from goalnet_data.sources.nuscenes.categories import category_table
from goalnet_data.sources.registry import SourcePlugin, option


@dataclasses.dataclass(frozen=True)
class McapOptions:
    """Options of ``--source mcap``."""

    input: tuple[str, ...] | None = option(
        "--input", "input files or directories (mcap: .mcap logs)", nargs="+", metavar="FILE_OR_DIR"
    )
    map_root: str | None = option("--map-root", "nuScenes maps directory for nuscenes2mcap logs", metavar="DIR")
    objects_topic: str | None = option("--objects-topic", "tracked-object topic (default /markers/annotations)")
    split: str | None = option("--split", "split name written into the rows (mcap default: train)")


def _factory(options: McapOptions) -> SceneSource:
    from goalnet_data.sources.mcap.build_source import source_from_options

    return source_from_options(options.input, options.objects_topic, options.map_root, options.split)


def _input_files(source: Any) -> list[tuple[str, Path]]:
    files: list[tuple[str, Path]] = source.input_files()
    return files


def _schema_files() -> dict[str, Any]:
    from goalnet_data.sources.mcap import contract

    return {
        "mcap_lane_map.schema.json": contract.lane_map_schema,
        "mcap_traffic_light_states.schema.json": contract.traffic_light_states_schema,
    }


PLUGIN = SourcePlugin(
    name="mcap",
    summary="MCAP logs (Foxglove SceneUpdate + /tf + goalnet lane map, or nuscenes2mcap with --map-root)",
    options=McapOptions,
    factory=_factory,
    categories=category_table,
    input_files=_input_files,
    category_note="the contract's category names are nuScenes names, mapped by prefix; others: OTHER",
    schema_files=_schema_files,
)
