"""AV2 object types -> :class:`~goalnet_data.scene.AgentCategory`, parked types and assumed box sizes.

AV2 motion forecasting has no box sizes: every object gets the typical size of its type (the same class
dimensions the MCAP copies of AV2 scenarios assume), recorded in the source description.
"""

from __future__ import annotations

from goalnet_data.scene.categories import AgentCategory

OBJECT_TYPES: dict[str, AgentCategory] = {
    "vehicle": AgentCategory.CAR,
    "bus": AgentCategory.BUS,
    "motorcyclist": AgentCategory.MOTORCYCLE,
    "cyclist": AgentCategory.BICYCLE,
    "riderless_bicycle": AgentCategory.BICYCLE,
    "pedestrian": AgentCategory.PEDESTRIAN,
    "static": AgentCategory.OTHER,
    "background": AgentCategory.OTHER,
    "construction": AgentCategory.OTHER,
    "unknown": AgentCategory.OTHER,
}
"""Every AV2 ``object_type`` (av2 ``ObjectType``); AV2 has no truck class (trucks are ``vehicle``)."""

PARKED_TYPES = frozenset({"static", "background", "riderless_bicycle"})
"""Types that are never moving traffic: flagged parked at every step."""

BOX_SIZE_M: dict[AgentCategory, tuple[float, float]] = {
    AgentCategory.CAR: (4.6, 1.95),
    AgentCategory.BUS: (11.0, 2.9),
    AgentCategory.MOTORCYCLE: (2.1, 0.8),
    AgentCategory.BICYCLE: (1.7, 0.6),
    AgentCategory.PEDESTRIAN: (0.73, 0.67),
    AgentCategory.OTHER: (1.0, 1.0),
}
"""Assumed (length, width) per category: typical nuScenes class dimensions (as the MCAP copies of AV2 use); the
ego ``AV`` gets the CAR size."""

TRACK_CATEGORIES = ("TRACK_FRAGMENT", "UNSCORED_TRACK", "SCORED_TRACK", "FOCAL_TRACK")
"""``object_category`` values 0..3 (av2 ``TrackCategory``)."""

EGO_TRACK_ID = "AV"


def category_table() -> dict[str, AgentCategory]:
    """The object-type table (for the registry and the README)."""
    return dict(OBJECT_TYPES)
