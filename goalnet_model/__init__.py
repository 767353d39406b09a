"""goalnet_model: GoalNet and the paper's baselines in PyTorch, trained from goalnet_data shards."""

from __future__ import annotations

__version__ = "0.1.0"
