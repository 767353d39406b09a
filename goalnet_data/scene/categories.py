"""Agent categories: a small source-agnostic taxonomy, with the nuScenes names mapped onto it."""

from __future__ import annotations

import enum


class AgentCategory(enum.Enum):
    """What an agent is. Model vocabularies are ``len(AgentCategory)``."""

    CAR = 0
    TRUCK = 1
    BUS = 2
    TRAILER = 3
    CONSTRUCTION = 4
    EMERGENCY = 5
    MOTORCYCLE = 6
    BICYCLE = 7
    PEDESTRIAN = 8
    ANIMAL = 9
    OTHER = 10

    @property
    def is_vehicle(self) -> bool:
        """Motor vehicles (the actors GoalNet predicts): CAR through MOTORCYCLE; bicycles are not."""
        return self.value <= AgentCategory.MOTORCYCLE.value


_NUSCENES_PREFIXES: tuple[tuple[str, AgentCategory], ...] = (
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


def category_from_nuscenes(name: str) -> AgentCategory:
    """Map a nuScenes category name (``vehicle.bus.rigid``, ``human.pedestrian.adult``, ...) to a category.

    Names matching no known prefix (``movable_object.*``, ``static_object.*``, unknown) map to OTHER.
    """
    for prefix, cat in _NUSCENES_PREFIXES:
        if name == prefix or name.startswith(prefix + "."):
            return cat
    return AgentCategory.OTHER
