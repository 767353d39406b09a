"""goalnet_model: GoalNet and the paper's baselines in PyTorch, trained from goalnet_data shards.

Modules: ``batch`` (Arrow rows -> padded tensors), ``loader`` (worker/rank-sharded streaming loader),
``geometry`` (torch path-frame inverse), ``bev`` (the baselines' opencv raster), ``goalnet`` (Sec. 3.5-3.6),
``baselines`` (MTP, MultiPath, CoverNet, constant velocity), ``trajectory_sets`` (k-means anchors,
epsilon-coverage sets), ``metrics`` (App. C), ``checkpoint``, ``train``, ``evaluate``, ``cli``
(``goalnet-train``, ``goalnet-eval``) and ``experiment`` (the two-city experiment).
"""

from __future__ import annotations

__version__ = "0.1.0"
