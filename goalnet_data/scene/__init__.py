"""Scene model: agent tracks, categories and the Scene record."""

from goalnet_data.scene.categories import AgentCategory
from goalnet_data.scene.scene import Scene
from goalnet_data.scene.tracks import AgentTracks

__all__ = ["AgentCategory", "AgentTracks", "Scene"]
