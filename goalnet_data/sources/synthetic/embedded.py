"""The small synthetic nuScenes dataset shipped inside the package (the default when no --dataroot is given).

It is the output of::

    goalnet-data synth --format nuscenes --out goalnet_data/sources/synthetic/sample/nuscenes \
        --scenes 4 --city grid --seed 0 --version-name mini --overwrite

(:data:`SAMPLE_CONFIG`, version :data:`SAMPLE_VERSION`); a test checks that the shipped files equal a fresh
generation byte for byte, so regenerate it with that command whenever the generator changes.
"""

from __future__ import annotations

from importlib import resources
from pathlib import Path

from goalnet_data.errors import GoalnetError
from goalnet_data.sources.synthetic.network import CityStyle
from goalnet_data.sources.synthetic.world import WorldConfig

SAMPLE_CONFIG = WorldConfig(style=CityStyle.GRID, num_scenes=4, seed=0)
SAMPLE_VERSION = "v1.0-mini"
"""Folder name of the tables: ``v1.0-mini``."""
SAMPLE_MAP_NAME = "boston-seaport"


def sample_dataroot() -> Path:
    """The nuScenes dataroot of the embedded sample dataset.

    Raises:
        GoalnetError: the package data is missing (a broken install) or not on a file system.
    """
    root = Path(str(resources.files(__package__).joinpath("sample", "nuscenes")))
    if not (root / SAMPLE_VERSION / "scene.json").is_file():
        raise GoalnetError(f"embedded sample dataset missing at {root}: reinstall goalnet")
    return root
