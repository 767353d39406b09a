"""Agent categories: a small source-agnostic taxonomy (each source maps its own type names onto it)."""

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
