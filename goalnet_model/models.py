"""Build a predictor from its config (the one place that maps :class:`ModelKind` to a class)."""

from __future__ import annotations

from torch import Tensor

from goalnet_model.baselines import MTP, ConstantVelocity, CoverNet, MultiPath
from goalnet_model.config import ModelConfig, ModelKind
from goalnet_model.goalnet import GoalNet
from goalnet_model.predictor import Predictor


def build_model(cfg: ModelConfig, trajectory_set: Tensor | None = None) -> Predictor:
    """A fresh model.

    Args:
        cfg: the architecture.
        trajectory_set: (K, T, 2) MultiPath anchors or the CoverNet set; None leaves zeros of
            ``cfg.num_anchors`` rows, to be filled from a checkpoint's state dict.
    """
    if cfg.kind is ModelKind.GOALNET:
        return GoalNet(cfg)
    if cfg.kind is ModelKind.MTP:
        return MTP(cfg)
    if cfg.kind is ModelKind.MULTIPATH:
        return MultiPath(cfg, trajectory_set)
    if cfg.kind is ModelKind.COVERNET:
        return CoverNet(cfg, trajectory_set)
    return ConstantVelocity(cfg, yaw_rate=cfg.kind is ModelKind.CTRV)
