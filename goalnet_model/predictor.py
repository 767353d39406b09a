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
