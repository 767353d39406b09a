"""Synthetic driving worlds (two city styles, simulated traffic), written out in the real on-disk formats.

World generation (:func:`generate_world`) is independent of the writers; :mod:`.nuscenes_writer` writes a
world as a nuScenes v1.0 dataset with map expansion v1.3.
"""

from goalnet_data.sources.synthetic.network import MAP_NAME_OF_STYLE, CityStyle, RoadNetwork
from goalnet_data.sources.synthetic.world import (
    AgentInfo,
    SyntheticScene,
    World,
    WorldConfig,
    generate_world,
    iter_scenes,
)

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
