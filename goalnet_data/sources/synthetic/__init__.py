"""Synthetic driving worlds (two city styles, simulated traffic), written out in the real on-disk formats.

World generation (:func:`generate_world`) is independent of the writers; :mod:`.nuscenes_writer` writes a
world as a nuScenes v1.0 dataset with map expansion v1.3.
"""

from __future__ import annotations

import importlib
from typing import TYPE_CHECKING, Any

if TYPE_CHECKING:
    from goalnet_data.sources.synthetic.network import MAP_NAME_OF_STYLE, CityStyle, RoadNetwork
    from goalnet_data.sources.synthetic.world import (
        AgentInfo,
        SyntheticScene,
        World,
        WorldConfig,
        generate_world,
        iter_scenes,
    )

_LAZY = {
    "MAP_NAME_OF_STYLE": "network",
    "CityStyle": "network",
    "RoadNetwork": "network",
    "AgentInfo": "world",
    "SyntheticScene": "world",
    "World": "world",
    "WorldConfig": "world",
    "generate_world": "world",
    "iter_scenes": "world",
}
"""Names imported on first use: a build reads the embedded sample's files from this package without generating."""


def __getattr__(name: str) -> Any:
    module = _LAZY.get(name)
    if module is None:
        raise AttributeError(f"module {__name__!r} has no attribute {name!r}")
    return getattr(importlib.import_module(f"{__name__}.{module}"), name)


__all__ = [
    "MAP_NAME_OF_STYLE",
    "AgentInfo",
    "CityStyle",
    "RoadNetwork",
    "SyntheticScene",
    "World",
    "WorldConfig",
    "generate_world",
    "iter_scenes",
]
