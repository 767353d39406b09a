"""What every model returns: K trajectories in the actor frame with probabilities, and the training loss."""

from __future__ import annotations

import abc
import dataclasses

import torch
from torch import Tensor, nn

from goalnet_model.batch import Batch


@dataclasses.dataclass
class Prediction:
    """Multi-modal predictions for B actors.

    Attributes:
        trajectories: (B, K, T, 2) actor frame, metres.
        probabilities: (B, K), summing to 1 over valid modes.
        mode_valid: (B, K) bool (GoalNet pads to the batch's largest mode count).
    """

    trajectories: Tensor
    probabilities: Tensor
    mode_valid: Tensor

    def detach_cpu(self) -> Prediction:
        """Detached CPU copy."""
        return Prediction(
            self.trajectories.detach().cpu(), self.probabilities.detach().cpu(), self.mode_valid.detach().cpu()
        )


@dataclasses.dataclass
class LossOutput:
    """A training loss and its parts (for logging)."""

    loss: Tensor
    parts: dict[str, float]


class Predictor(nn.Module, abc.ABC):
    """A trajectory predictor: ``predict`` for inference, ``loss`` for training."""

    @abc.abstractmethod
    def predict(self, batch: Batch) -> Prediction:
        """Trajectories and probabilities for the batch."""

    @abc.abstractmethod
    def loss(self, batch: Batch) -> LossOutput:
        """Training loss, averaged over the batch."""

    @property
    def trainable(self) -> bool:
        """Whether the model has parameters to train."""
        return any(p.requires_grad for p in self.parameters())


def history_features(batch: Batch, input_scale_m: float) -> Tensor:
    """(B, H, 3) history input for an RNN: scaled positions and the valid flag."""
    return torch.cat([batch.history_xy / input_scale_m, batch.history_valid[..., None].float()], dim=-1)


def state_features(batch: Batch, input_scale_m: float) -> Tensor:
    """(B, 10) current state, scaled to roughly unit range."""
    s = batch.state
    scale = torch.tensor(
        [input_scale_m, input_scale_m, 5.0, 5.0, input_scale_m, 1.0, 5.0, 2.0, 1.0, 1.0], dtype=s.dtype, device=s.device
    )
    return s / scale


def mlp(sizes: list[int], last_activation: bool = True) -> nn.Sequential:
    """Linear layers with ReLU between them (and after the last when ``last_activation``)."""
    layers: list[nn.Module] = []
    for i in range(len(sizes) - 1):
        layers.append(nn.Linear(sizes[i], sizes[i + 1]))
        if i < len(sizes) - 2 or last_activation:
            layers.append(nn.ReLU())
    return nn.Sequential(*layers)


def constant_speed_base(batch: Batch) -> Tensor:
    """(B, T, 2) ``(v t, 0)``: the current speed held along +x of a frame (heading, or a goal path's along-track)."""
    t = torch.arange(1, batch.future_xy.shape[1] + 1, dtype=batch.future_xy.dtype, device=batch.future_xy.device)
    along = batch.speed_mps[:, None] * t[None] * 0.5  # (B, T), 2 Hz
    return torch.stack([along, torch.zeros_like(along)], dim=-1)


HISTORY_DT_S = 0.5
"""History step (2 Hz)."""


def history_speed(batch: Batch, estimate: str) -> Tensor:
    """(B,) speed estimate for a constant-speed base (diagnosis and ``ModelConfig.base_speed``).

    ``row``: the row's ``speed_mps`` (0.5 s backward difference, the devkit's). ``lastK`` / ``fitK`` for K in 2..H:
    the norm of the least-squares velocity over the last K history points at 2 Hz (``last2`` is the backward
    difference recomputed from the history; a fit over K points has the variance of annotation noise divided by
    sum (t - mean t)^2, 4x lower for K = 3 than for K = 2). Points that are not valid are left out of the fit;
    a row with fewer than two valid points among the last K keeps its ``speed_mps``.
    """
    if estimate == "row":
        return batch.speed_mps
    if not (estimate.startswith(("last", "fit")) and estimate[-1:].isdigit()):
        raise ValueError(f"speed estimate must be row, lastK or fitK, got {estimate!r}")
    k = int(estimate.removeprefix("last").removeprefix("fit"))
    h = batch.history_xy.shape[1]
    if not 2 <= k <= h:
        raise ValueError(f"speed estimate {estimate!r}: K must be in 2..{h}")
    xy = batch.history_xy[:, h - k :]  # (B, K, 2)
    w = batch.history_valid[:, h - k :].to(xy.dtype)  # (B, K)
    t = torch.arange(k, dtype=xy.dtype, device=xy.device)[None] * HISTORY_DT_S  # (1, K)
    n = w.sum(1, keepdim=True)  # (B, 1)
    t_bar = (w * t).sum(1, keepdim=True) / n.clamp(min=1.0)  # (B, 1)
    x_bar = (w[..., None] * xy).sum(1, keepdim=True) / n[..., None].clamp(min=1.0)  # (B, 1, 2)
    dt = (t - t_bar) * w  # (B, K)
    denom = (dt * (t - t_bar)).sum(1)  # (B,)
    slope = (dt[..., None] * (xy - x_bar)).sum(1) / denom.clamp(min=1e-9)[:, None]  # (B, 2)
    speed = torch.linalg.vector_norm(slope, dim=-1)  # (B,)
    return torch.where((n[:, 0] >= 2) & (denom > 1e-9), speed, batch.speed_mps)
