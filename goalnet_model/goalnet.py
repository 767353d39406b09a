"""GoalNet (Sec. 3.5, App. A.2): a graph of one actor node and N goal nodes, goal -> actor edges.

- actor node ``a``: a GRU over the history and an MLP over the current state;
- goal nodes ``g_j``: three (3, 1) convolutions over the path raster, then max pooling;
- edges ``e_j``: the kinematic rollout in the path frame of goal j;
- two graph layers ``e~_j = phi_e(a, e_j, g_j)``, ``e_bar = mean_j e~_j`` (masked), ``a~ = phi_a(a, e_bar)``;
- edge heads: goal-based spatial score, M temporal scores and M trajectories in the path frame;
  actor head: the goal-free spatial score, M temporal scores and M trajectories in the actor frame;
- p(j, m) = softmax_j(spatial)_j * softmax_m(temporal_j)_m over the N + 1 spatial modes (goal-free last).

Table 3's ablations are :class:`ModelConfig` switches: ``path_rasters = False`` gives the goal nodes no raster
features, ``rollout_edges = False`` drops the edge features, ``path_frame = False`` feeds each edge the rollout in
the actor frame plus the goal path's points (actor frame) and regresses the goal modes in the actor frame.
"""

from __future__ import annotations

import dataclasses

import torch
import torch.nn.functional as F
from torch import Tensor, nn

from goalnet_data.scene.categories import AgentCategory
from goalnet_data.shards import schema as S
from goalnet_model.batch import STATE_FEATURES, Batch
from goalnet_model.config import ModelConfig
from goalnet_model.geometry import world_from_path
from goalnet_model.predictor import (
    LossOutput,
    Prediction,
    Predictor,
    constant_speed_base,
    history_features,
    mlp,
    state_features,
)

PATH_POINT_STRIDE = 8
"""Actor-frame ablation: the goal path enters the edge as every 8th of its 80 points (10 points, 8 m apart)."""

MASKED_LOGIT = -1e4
"""Score of padded goals: exp() of it is 0 in float32, without the NaNs of -inf."""


@dataclasses.dataclass
class GoalNetOutput:
    """Raw GoalNet outputs over the N + 1 spatial modes (N padded goals, then goal-free).

    Attributes:
        spatial_logits: (B, N + 1), padded goals at :data:`MASKED_LOGIT`.
        temporal_logits: (B, N + 1, M).
        trajectories: (B, N + 1, M, T, 2): goal modes in their path frame [a, c] (actor frame with
            ``path_frame = False``), goal-free in the actor frame.
        mode_valid: (B, N + 1).
    """

    spatial_logits: Tensor
    temporal_logits: Tensor
    trajectories: Tensor
    mode_valid: Tensor


class ActorEncoder(nn.Module):
    """phi_s: GRU over the history plus an MLP over the current state (and category)."""

    def __init__(self, cfg: ModelConfig) -> None:
        super().__init__()
        self.cfg = cfg
        self.rnn = nn.GRU(input_size=3, hidden_size=cfg.hidden, batch_first=True)
        self.state = mlp([STATE_FEATURES + len(AgentCategory), cfg.hidden, cfg.hidden])
        self.out = mlp([2 * cfg.hidden, cfg.hidden])

    def forward(self, batch: Batch) -> Tensor:
        """Run the module (shapes in the class docstring and the shape comments)."""
        _, h = self.rnn(history_features(batch, self.cfg.input_scale_m))  # (1, B, D)
        category = F.one_hot(batch.category.clamp(0, len(AgentCategory) - 1), len(AgentCategory)).float()
        s = self.state(torch.cat([state_features(batch, self.cfg.input_scale_m), category], dim=-1))  # (B, D)
        out: Tensor = self.out(torch.cat([h[0], s], dim=-1))  # (B, D)
        return out


class GoalEncoder(nn.Module):
    """phi_g: three (3, 1) convolutions along the path, then max pooling (App. A.2).

    A (3, 1) kernel never mixes cross-track cells, so the convolutions run as Conv1d over the along-track axis
    with the W cross-track columns folded into the batch (the same function as Conv2d with a (3, 1) kernel,
    several times faster on CPU). Max pooling then takes the max over the columns and over along-track blocks.
    """

    _CHANNEL_SCALE = (1.0, 1.0, 0.1, 1.0, 1.0, 1.0, 1.0, 1.0)  # speed channel m/s -> ~unit range
    channel_scale: Tensor  # (1, C, 1, 1) buffer

    def __init__(self, cfg: ModelConfig) -> None:
        super().__init__()
        c_in, c = S.RASTER_SHAPE[0], cfg.cnn_channels
        self.conv = nn.Sequential(
            nn.Conv1d(c_in, c, 3, padding=1),
            nn.ReLU(),
            nn.Conv1d(c, c, 3, padding=1),
            nn.ReLU(),
            nn.Conv1d(c, c, 3, padding=1),
            nn.ReLU(),
        )
        self.pool = nn.AdaptiveMaxPool1d(cfg.pool_along)
        self.register_buffer("channel_scale", torch.tensor(self._CHANNEL_SCALE).view(1, -1, 1, 1), persistent=False)
        self.out_features = c * cfg.pool_along

    def forward(self, rasters: Tensor) -> Tensor:
        """Run the module (shapes in the class docstring and the shape comments)."""
        b, n, c_in, length, width = rasters.shape
        x = rasters.flatten(0, 1) * self.channel_scale  # (B * N, C, L, W)
        x = x.permute(0, 3, 1, 2).reshape(b * n * width, c_in, length)  # (B * N * W, C, L)
        x = self.conv(x)  # (B * N * W, c, L)
        x = x.reshape(b * n, width, -1, length).amax(1)  # (B * N, c, L): max over cross-track cells
        pooled: Tensor = self.pool(x)  # (B * N, c, pool_along)
        return pooled.reshape(b, n, self.out_features)  # (B, N, G)


class GraphLayer(nn.Module):
    """One graph update: phi_e on each edge, masked-mean psi, phi_a on the actor (Sec. 3.5)."""

    def __init__(self, actor_dim: int, edge_dim: int, goal_dim: int, hidden: int) -> None:
        super().__init__()
        self.phi_e = mlp([actor_dim + edge_dim + goal_dim, hidden, hidden])
        self.phi_a = mlp([actor_dim + hidden, hidden, hidden])

    def forward(self, a: Tensor, e: Tensor, g: Tensor, mask: Tensor) -> tuple[Tensor, Tensor]:
        """Run the module (shapes in the class docstring and the shape comments)."""
        n = e.shape[1]
        a_rep = a[:, None, :].expand(-1, n, -1)  # (B, N, D)
        e_new: Tensor = self.phi_e(torch.cat([a_rep, e, g], dim=-1))  # (B, N, D)
        w = mask[..., None].float()  # (B, N, 1)
        e_bar = (e_new * w).sum(1) / w.sum(1).clamp(min=1.0)  # (B, D)
        a_new: Tensor = self.phi_a(torch.cat([a, e_bar], dim=-1))  # (B, D)
        return a_new, e_new


class GoalNet(Predictor):
    """GoalNet-MT: N + 1 spatial modes x M temporal modes."""

    def __init__(self, cfg: ModelConfig) -> None:
        super().__init__()
        self.cfg = cfg
        d, m, t = cfg.hidden, cfg.temporal_modes, S.FUTURE_STEPS
        self.actor = ActorEncoder(cfg)
        self.goal = GoalEncoder(cfg) if cfg.path_rasters else None
        g = self.goal.out_features if self.goal is not None else 0
        self.layers = nn.ModuleList([GraphLayer(d, self.edge_features(), g, d), GraphLayer(d, d, g, d)])
        self.edge_head = mlp([d, d, 1 + m + m * t * 2], last_activation=False)
        self.actor_head = mlp([d, d, 1 + m + m * t * 2], last_activation=False)

    def edge_features(self) -> int:
        """Width of the first layer's edge input for this configuration (0 without rollout edges)."""
        t = S.FUTURE_STEPS
        if not self.cfg.rollout_edges:
            return 0
        return 2 * t if self.cfg.path_frame else 2 * t + 2 * (S.GOAL_POINTS // PATH_POINT_STRIDE)

    def _edges(self, batch: Batch) -> Tensor:
        """(B, N, E) edge inputs (E = :meth:`edge_features`)."""
        cfg = self.cfg
        b, n = batch.goal_mask.shape
        if not cfg.rollout_edges:
            return batch.goal_rollouts_ac.new_zeros(b, n, 0)
        if cfg.path_frame:
            return (batch.goal_rollouts_ac / cfg.input_scale_m).flatten(2)  # (B, N, 2T)
        rollout = (batch.rollout_xy / cfg.input_scale_m).flatten(1)[:, None].expand(-1, n, -1)  # (B, N, 2T)
        pts = batch.goal_paths_xy[:, :, ::PATH_POINT_STRIDE] / cfg.input_scale_m  # (B, N, L', 2)
        ok = batch.goal_paths_valid[:, :, ::PATH_POINT_STRIDE, None]
        return torch.cat([rollout, torch.where(ok, pts, torch.zeros_like(pts)).flatten(2)], dim=-1)

    def _split(self, out: Tensor) -> tuple[Tensor, Tensor, Tensor]:
        m, t = self.cfg.temporal_modes, S.FUTURE_STEPS
        score = out[..., 0]  # (...,)
        temporal = out[..., 1 : 1 + m]  # (..., M)
        traj = out[..., 1 + m :].reshape(*out.shape[:-1], m, t, 2) * self.cfg.output_scale_m  # (..., M, T, 2)
        return score, temporal, traj

    def forward(self, batch: Batch) -> GoalNetOutput:
        """Run the module (shapes in the class docstring and the shape comments)."""
        cfg = self.cfg
        mask = batch.goal_mask  # (B, N)
        a = self.actor(batch)  # (B, D)
        if self.goal is not None:
            g = self.goal(batch.goal_rasters)  # (B, N, G)
        else:
            g = batch.goal_rasters.new_zeros(*mask.shape, 0)
        e = self._edges(batch)  # (B, N, E)
        for layer in self.layers:
            a, e = layer(a, e, g, mask)
        goal_score, goal_temporal, goal_traj = self._split(self.edge_head(e))  # (B, N), (B, N, M), (B, N, M, T, 2)
        free_score, free_temporal, free_traj = self._split(self.actor_head(a))  # (B,), (B, M), (B, M, T, 2)
        if cfg.residual:
            base = constant_speed_base(batch)  # (B, T, 2)
            goal_traj = goal_traj + base[:, None, None]
            free_traj = free_traj + base[:, None]
        goal_score = goal_score.masked_fill(~mask, MASKED_LOGIT)
        valid = torch.cat([mask, torch.ones_like(mask[:, :1])], dim=1)  # (B, N + 1)
        return GoalNetOutput(
            spatial_logits=torch.cat([goal_score, free_score[:, None]], dim=1),
            temporal_logits=torch.cat([goal_temporal, free_temporal[:, None]], dim=1),
            trajectories=torch.cat([goal_traj, free_traj[:, None]], dim=1),
            mode_valid=valid,
        )

    def log_probs(self, out: GoalNetOutput) -> Tensor:
        """(B, N + 1, M) joint log p(spatial j) + log p(temporal m | j)."""
        spatial = F.log_softmax(out.spatial_logits, dim=-1)  # (B, N + 1)
        temporal = F.log_softmax(out.temporal_logits, dim=-1)  # (B, N + 1, M)
        return spatial[..., None] + temporal

    def to_actor_frame(self, out: GoalNetOutput, batch: Batch) -> Tensor:
        """(B, N + 1, M, T, 2) trajectories in the actor frame (goal modes mapped back from their path)."""
        m, n = self.cfg.temporal_modes, batch.goal_mask.shape[1]
        if not self.cfg.path_frame:
            return out.trajectories
        ac = out.trajectories[:, :n]  # (B, N, M, T, 2)
        paths = batch.goal_paths_xy[:, :, None].expand(-1, -1, m, -1, -1)  # (B, N, M, L, 2)
        valid = batch.goal_paths_valid[:, :, None].expand(-1, -1, m, -1)  # (B, N, M, L)
        xy = world_from_path(ac[..., 0], ac[..., 1], paths, valid)  # (B, N, M, T, 2)
        return torch.cat([xy, out.trajectories[:, n:]], dim=1)

    def predict(self, batch: Batch) -> Prediction:
        """K = (N + 1) M trajectories: goal j's temporal modes at j * M .. j * M + M - 1, goal-free last."""
        out = self.forward(batch)
        logp = self.log_probs(out)  # (B, N + 1, M)
        xy = self.to_actor_frame(out, batch)  # (B, N + 1, M, T, 2)
        m = self.cfg.temporal_modes
        valid = out.mode_valid[..., None].expand(-1, -1, m)  # (B, N + 1, M)
        probs = torch.where(valid, logp.exp(), torch.zeros_like(logp))
        return Prediction(xy.flatten(1, 2), probs.flatten(1, 2), valid.flatten(1, 2))

    def loss(self, batch: Batch) -> LossOutput:
        """Sec. 3.6: cross-entropy against p(j) 1[m = m*_j] plus the target-weighted L1 in each mode's frame."""
        cfg = self.cfg
        out = self.forward(batch)
        target_spatial = torch.cat([batch.target_goal, batch.target_free[:, None]], dim=1)  # (B, N + 1)
        goal_target = batch.future_ac if cfg.path_frame else batch.future_xy[:, None].expand_as(batch.future_ac)
        target_traj = torch.cat([goal_target, batch.future_xy[:, None]], dim=1)  # (B, N + 1, T, 2)
        err = (out.trajectories - target_traj[:, :, None]).abs()  # (B, N + 1, M, T, 2)
        dist = (err[..., 0] + cfg.cross_track_weight * err[..., 1]).mean(-1)  # (B, N + 1, M)
        best = dist.detach().argmin(-1, keepdim=True)  # (B, N + 1, 1): the temporal target (closest mode, MTP)
        best_dist = dist.gather(-1, best)[..., 0]  # (B, N + 1)
        best_logp = self.log_probs(out).gather(-1, best)[..., 0]  # (B, N + 1)
        used = target_spatial > 0
        zero = torch.zeros_like(best_dist)
        cls = -torch.where(used, target_spatial * best_logp, zero).sum(-1)  # (B,)
        reg = torch.where(used, target_spatial * best_dist, zero).sum(-1)  # (B,)
        loss = (cls + cfg.regression_weight * reg).mean()
        return LossOutput(loss, {"cls": float(cls.detach().mean()), "reg": float(reg.detach().mean())})
