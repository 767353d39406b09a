"""goalnet_data: preprocessing for map-adaptive goal-based trajectory prediction (GoalNet, CoRL 2020).

This package never imports torch. The model lives in ``goalnet_model``.
"""

from __future__ import annotations

__version__ = "0.1.0"

__all__ = ["__version__"]
