"""goalnet_model: GoalNet and the paper's baselines in PyTorch, trained from goalnet_data shards.

Modules: ``batch`` (Arrow rows -> padded tensors), ``loader`` (worker/rank-sharded streaming loader),
``dataset`` (map-style ``GoalNetDataset`` and ``collate``), ``geometry`` (torch path-frame inverse), ``bev`` (the
baselines' opencv raster), ``goalnet`` (Sec. 3.5-3.6), ``baselines`` (MTP, MultiPath, CoverNet, constant
velocity), ``trajectory_sets`` (k-means anchors, epsilon-coverage sets), ``metrics`` (App. C), ``checkpoint``,
``train``, ``evaluate``, ``cli`` (``goalnet-train``, ``goalnet-eval``) and ``experiment`` (the two-city
experiment).

The Python loaders are importable from here::

    from goalnet_model import Batch, GoalNetDataset, Selection, ShardStream, collate, make_loader
"""

from __future__ import annotations

from goalnet_model.batch import Batch, batch_from_arrow
from goalnet_model.dataset import GoalNetDataset, collate
from goalnet_model.loader import SceneFilter, Selection, ShardStream, make_loader

__version__ = "0.1.0"

__all__ = [
    "Batch",
    "GoalNetDataset",
    "SceneFilter",
    "Selection",
    "ShardStream",
    "__version__",
    "batch_from_arrow",
    "collate",
    "make_loader",
]
