"""The paper's baselines (Sec. 4.2, App. B.2) over the same rows: MTP, MultiPath, CoverNet, and physics models.

The learned baselines share one input representation (App. B.2): a CNN over the actor-centric BEV raster
(:mod:`goalnet_model.bev`: every lane in the window with its direction, intersection flag and light state,
stop lines, stop / yield signs, lights, crosswalks and drivable area, the 20 closest actors' boxes, speeds and
2 s histories, the actor's history and box; channels in :class:`goalnet_model.config.BevChannel`), its pooled
features concatenated with the actor's state, then an MLP. They differ only in the output:

- MTP (3 modes): regresses every mode; the loss trains only the mode closest to the ground truth (by ADE)
  and classifies it;
- MultiPath (64 anchors from k-means on training futures): classifies the closest anchor and regresses the
  offsets from it (L1; the paper's Gaussian likelihood with fixed unit variance up to a constant);
- CoverNet: classification over a fixed epsilon-coverage trajectory set built from the training futures (or a
  published set loaded from a file, ``ModelConfig.trajectory_set_path``), no regression;

With ``ModelConfig.residual`` (the default) every model's output is an offset from the constant-velocity base:
MTP regresses offsets from it, MultiPath's anchors and CoverNet's set are fitted to the training futures minus
the base and added to each actor's base (:func:`goalnet_model.trajectory_sets.build_trajectory_set`), as GoalNet
regresses offsets from constant-speed lane following.
- constant velocity (nuscenes-devkit's ``ConstantVelocityHeading``: speed along the box heading) and constant
  velocity + yaw rate (devkit ``_constant_speed_and_yaw_rate``): one mode, no parameters.
"""

from __future__ import annotations

import torch
import torch.nn.functional as F
from torch import Tensor, nn

from goalnet_data.shards import schema as S
from goalnet_model.batch import STATE_FEATURES, Batch
from goalnet_model.config import ModelConfig
from goalnet_model.predictor import LossOutput, Prediction, Predictor, constant_speed_base, mlp, state_features

DT_S = 0.5
"""Future step (2 Hz)."""


class BevEncoder(nn.Module):
    """Small CNN over the BEV raster plus the actor state -> one feature vector."""

    def __init__(self, cfg: ModelConfig) -> None:
        super().__init__()
        self.cfg = cfg
        c = cfg.cnn_channels
        self.cnn = nn.Sequential(
            nn.Conv2d(cfg.bev.channels, c, 3, stride=2, padding=1),
            nn.ReLU(),
            nn.Conv2d(c, 2 * c, 3, stride=2, padding=1),
            nn.ReLU(),
            nn.Conv2d(2 * c, 2 * c, 3, stride=2, padding=1),
            nn.ReLU(),
            nn.AdaptiveAvgPool2d(4),
        )
        self.head = mlp([2 * c * 16 + STATE_FEATURES, cfg.hidden * 2, cfg.hidden * 2])
        self.out_features = cfg.hidden * 2

    def forward(self, batch: Batch) -> Tensor:
        """Run the module (shapes in the class docstring and the shape comments)."""
        if batch.bev is None:
            raise ValueError("BevEncoder: the batch has no BEV raster (build the loader with bev=...)")
        x = self.cnn(batch.bev).flatten(1)  # (B, 2c * 16)
        p = self.cfg.bev_dropout
        if p > 0:  # functional, so the module and its state-dict keys are those of the model without dropout
            x = F.dropout(x, p, self.training)
        out: Tensor = self.head(torch.cat([x, state_features(batch, self.cfg.input_scale_m)], dim=-1))  # (B, F)
        if p > 0:
            out = F.dropout(out, p, self.training)
        return out


def ade(a: Tensor, b: Tensor) -> Tensor:
    """Mean L2 over the last two axes' points: (..., T, 2) x (..., T, 2) -> (...)."""
    out: Tensor = torch.linalg.vector_norm(a - b, dim=-1).mean(-1)
    return out


class MTP(Predictor):
    """Multiple Trajectory Prediction (Cui et al. 2019) with ``mtp_modes`` modes."""

    def __init__(self, cfg: ModelConfig) -> None:
        super().__init__()
        self.cfg = cfg
        self.encoder = BevEncoder(cfg)
        k, t = cfg.mtp_modes, S.FUTURE_STEPS
        self.head = nn.Linear(self.encoder.out_features, k + k * t * 2)

    def forward(self, batch: Batch) -> tuple[Tensor, Tensor]:
        """Run the module (shapes in the class docstring and the shape comments)."""
        k, t = self.cfg.mtp_modes, S.FUTURE_STEPS
        out = self.head(self.encoder(batch))  # (B, K + 2KT)
        logits = out[:, :k]  # (B, K)
        traj = out[:, k:].unflatten(-1, (k, t, 2)) * self.cfg.output_scale_m  # (B, K, T, 2)
        if self.cfg.residual:
            traj = traj + constant_speed_base(batch)[:, None]
        return logits, traj

    def predict(self, batch: Batch) -> Prediction:
        """K = ``mtp_modes`` trajectories."""
        logits, traj = self.forward(batch)
        return Prediction(traj, logits.softmax(-1), torch.ones_like(logits, dtype=torch.bool))

    def loss(self, batch: Batch) -> LossOutput:
        """CE to the closest mode plus L1 (along x, gamma-weighted y) on that mode only."""
        logits, traj = self.forward(batch)
        best = ade(traj, batch.future_xy[:, None]).detach().argmin(-1)  # (B,)
        chosen = traj[torch.arange(len(best)), best]  # (B, T, 2)
        err = (chosen - batch.future_xy).abs()  # (B, T, 2)
        reg = (err[..., 0] + self.cfg.cross_track_weight * err[..., 1]).mean(-1)  # (B,)
        cls = F.cross_entropy(logits, best, reduction="none")  # (B,)
        loss = (cls + self.cfg.regression_weight * reg).mean()
        return LossOutput(loss, {"cls": float(cls.detach().mean()), "reg": float(reg.detach().mean())})


class MultiPath(Predictor):
    """MultiPath (Chai et al. 2019): fixed k-means anchors, classification plus per-anchor offsets."""

    anchors: Tensor  # (K, T, 2) buffer

    def __init__(self, cfg: ModelConfig, anchors: Tensor | None = None) -> None:
        super().__init__()
        self.cfg = cfg
        self.encoder = BevEncoder(cfg)
        k, t = cfg.num_anchors, S.FUTURE_STEPS
        self.register_buffer("anchors", torch.zeros(k, t, 2) if anchors is None else anchors.float().clone())
        self.head = nn.Linear(self.encoder.out_features, k + k * t * 2)

    def forward(self, batch: Batch) -> tuple[Tensor, Tensor]:
        """Run the module (shapes in the class docstring and the shape comments)."""
        k, t = self.cfg.num_anchors, S.FUTURE_STEPS
        out = self.head(self.encoder(batch))  # (B, K + 2KT)
        offsets = out[:, k:].unflatten(-1, (k, t, 2)) * self.cfg.output_scale_m  # (B, K, T, 2)
        return out[:, :k], self.absolute_anchors(batch) + offsets

    def absolute_anchors(self, batch: Batch) -> Tensor:
        """(B, K, T, 2) anchors in the actor frame (residual anchors plus each actor's constant-velocity base)."""
        anchors = self.anchors[None]
        if self.cfg.residual:
            return anchors + constant_speed_base(batch)[:, None]
        return anchors.expand(len(batch), -1, -1, -1)

    def predict(self, batch: Batch) -> Prediction:
        """K = ``num_anchors`` trajectories."""
        logits, traj = self.forward(batch)
        return Prediction(traj, logits.softmax(-1), torch.ones_like(logits, dtype=torch.bool))

    def loss(self, batch: Batch) -> LossOutput:
        """CE to the closest anchor (by ADE) plus the L1 of that anchor's regressed trajectory."""
        logits, traj = self.forward(batch)
        best = ade(self.absolute_anchors(batch), batch.future_xy[:, None]).argmin(-1)  # (B,)
        chosen = traj[torch.arange(len(best)), best]  # (B, T, 2)
        err = (chosen - batch.future_xy).abs()
        reg = (err[..., 0] + self.cfg.cross_track_weight * err[..., 1]).mean(-1)  # (B,)
        cls = F.cross_entropy(logits, best, reduction="none")
        loss = (cls + self.cfg.regression_weight * reg).mean()
        return LossOutput(loss, {"cls": float(cls.detach().mean()), "reg": float(reg.detach().mean())})


class CoverNet(Predictor):
    """CoverNet (Phan-Minh et al. 2020), fixed set: classification over a trajectory set, no regression."""

    trajectory_set: Tensor  # (K, T, 2) buffer

    def __init__(self, cfg: ModelConfig, trajectory_set: Tensor | None = None) -> None:
        super().__init__()
        self.cfg = cfg
        self.encoder = BevEncoder(cfg)
        k, t = cfg.num_anchors, S.FUTURE_STEPS
        self.register_buffer(
            "trajectory_set", torch.zeros(k, t, 2) if trajectory_set is None else trajectory_set.float().clone()
        )
        self.head = nn.Linear(self.encoder.out_features, k)

    def members(self, batch: Batch) -> Tensor:
        """(B, K, T, 2) the set in each actor's frame (residual members plus the base; a published set as is)."""
        traj = self.trajectory_set[None]
        if self.cfg.residual and not self.cfg.trajectory_set_path:
            return traj + constant_speed_base(batch)[:, None]
        return traj.expand(len(batch), -1, -1, -1)

    def predict(self, batch: Batch) -> Prediction:
        """K = set size trajectories (the set itself), probabilities from the classifier."""
        logits = self.head(self.encoder(batch))  # (B, K)
        return Prediction(self.members(batch), logits.softmax(-1), torch.ones_like(logits, dtype=torch.bool))

    def loss(self, batch: Batch) -> LossOutput:
        """CE to the set member closest to the ground truth (mean L2, as nuscenes-devkit's lattice loss)."""
        logits = self.head(self.encoder(batch))
        best = ade(self.members(batch), batch.future_xy[:, None]).argmin(-1)  # (B,)
        cls = F.cross_entropy(logits, best)
        return LossOutput(cls, {"cls": float(cls.detach())})


class ConstantVelocity(Predictor):
    """Speed along the current heading (nuscenes-devkit ``ConstantVelocityHeading``), or with yaw rate."""

    def __init__(self, cfg: ModelConfig, yaw_rate: bool = False) -> None:
        super().__init__()
        self.cfg = cfg
        self.yaw_rate = yaw_rate

    def predict(self, batch: Batch) -> Prediction:
        """One mode with probability 1."""
        t = S.FUTURE_STEPS
        v = batch.speed_mps[:, None]  # (B, 1)
        if self.yaw_rate:
            # devkit loop: x += dt v cos(yaw); y += dt v sin(yaw); then yaw += dt w
            yaw = torch.arange(t, dtype=v.dtype, device=v.device)[None] * DT_S * batch.yaw_rate_rps[:, None]  # (B, T)
            step = torch.stack([torch.cos(yaw), torch.sin(yaw)], dim=-1) * (v * DT_S)[..., None]  # (B, T, 2)
            traj = torch.cumsum(step, dim=1)
        else:
            times = torch.arange(1, t + 1, dtype=v.dtype, device=v.device)[None] * DT_S  # (1, T)
            traj = torch.stack([v * times, torch.zeros_like(v * times)], dim=-1)  # (B, T, 2)
        b = traj.shape[0]
        ones = torch.ones(b, 1, dtype=traj.dtype, device=traj.device)
        return Prediction(traj[:, None], ones, ones.bool())

    def loss(self, batch: Batch) -> LossOutput:
        """No parameters: the loss is the ADE, for logging only."""
        p = self.predict(batch)
        err = ade(p.trajectories[:, 0], batch.future_xy).mean()
        return LossOutput(err, {"ade": float(err.detach())})
