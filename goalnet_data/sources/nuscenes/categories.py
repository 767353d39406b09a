"""nuScenes category names mapped onto :class:`~goalnet_data.scene.AgentCategory` (also the MCAP contract's names)."""

from __future__ import annotations

from goalnet_data.scene.categories import AgentCategory

NUSCENES_PREFIXES: tuple[tuple[str, AgentCategory], ...] = (
    ("vehicle.car", AgentCategory.CAR),
    ("vehicle.truck", AgentCategory.TRUCK),
    ("vehicle.bus", AgentCategory.BUS),
    ("vehicle.trailer", AgentCategory.TRAILER),
    ("vehicle.construction", AgentCategory.CONSTRUCTION),
    ("vehicle.emergency", AgentCategory.EMERGENCY),
    ("vehicle.motorcycle", AgentCategory.MOTORCYCLE),
    ("vehicle.bicycle", AgentCategory.BICYCLE),
    ("human.pedestrian", AgentCategory.PEDESTRIAN),
    ("animal", AgentCategory.ANIMAL),
)
"""A name equal to a prefix or starting with ``prefix.`` gets its category."""


def category_from_nuscenes(name: str) -> AgentCategory:
    """Map a nuScenes category name (``vehicle.bus.rigid``, ``human.pedestrian.adult``, ...) to a category.

    Names matching no known prefix (``movable_object.*``, ``static_object.*``, unknown) map to OTHER.
    """
    for prefix, cat in NUSCENES_PREFIXES:
        if name == prefix or name.startswith(prefix + "."):
            return cat
    return AgentCategory.OTHER


def category_table() -> dict[str, AgentCategory]:
    """The prefixes as a table (for the registry and the README)."""
    return dict(NUSCENES_PREFIXES)
