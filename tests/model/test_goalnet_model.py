"""GoalNet: shapes, permutation equivariance over goals, padding invariance, the Sec. 3.6 loss by hand."""

from __future__ import annotations

import dataclasses
from pathlib import Path

import pytest
import torch
import torch.nn.functional as F

from goalnet_data.shards.dataset import open_dataset
from goalnet_model.batch import Batch, batch_from_arrow
from goalnet_model.config import BevConfig, ModelConfig, ModelKind
from goalnet_model.goalnet import GoalNet, GoalNetOutput
from goalnet_model.models import build_model


@pytest.fixture(scope="module")
def batch(toy_shards: Path) -> Batch:
    table = open_dataset(str(toy_shards)).read_shard(0)
    table = table.filter(table.column("num_goals").to_numpy() >= 2).slice(0, 16)
    return batch_from_arrow(table, BevConfig())


def permute_goals(b: Batch, perm: torch.Tensor) -> Batch:
    per_goal = (
        "goal_paths_xy",
        "goal_paths_valid",
        "goal_rasters",
        "goal_rollouts_ac",
        "future_ac",
        "goal_mask",
        "target_goal",
    )
    return dataclasses.replace(b, **{k: getattr(b, k)[:, perm] for k in per_goal})


def pad_goals(b: Batch, extra: int) -> Batch:
    def pad(x: torch.Tensor) -> torch.Tensor:
        return torch.cat([x, torch.zeros((x.shape[0], extra, *x.shape[2:]), dtype=x.dtype)], dim=1)

    per_goal = (
        "goal_paths_xy",
        "goal_paths_valid",
        "goal_rasters",
        "goal_rollouts_ac",
        "future_ac",
        "goal_mask",
        "target_goal",
    )
    return dataclasses.replace(b, **{k: pad(getattr(b, k)) for k in per_goal})


@pytest.mark.parametrize("modes", [1, 2])
def test_shapes_and_probabilities(batch: Batch, modes: int) -> None:
    model = GoalNet(ModelConfig(temporal_modes=modes, hidden=16))
    pred = model.predict(batch)
    n = batch.goal_mask.shape[1]
    assert pred.trajectories.shape == (16, (n + 1) * modes, 12, 2)
    torch.testing.assert_close(pred.probabilities.sum(-1), torch.ones(16))
    expected_modes = (batch.goal_mask.sum(1) + 1) * modes
    assert pred.mode_valid.sum(1).tolist() == expected_modes.tolist()
    assert (pred.probabilities[~pred.mode_valid] == 0).all()


def test_goal_permutation_equivariance_and_padding_invariance(batch: Batch) -> None:
    torch.manual_seed(0)
    model = GoalNet(ModelConfig(temporal_modes=2, hidden=16)).eval()
    with torch.no_grad():
        base = model(batch)
        n = batch.goal_mask.shape[1]
        perm = torch.randperm(n)
        permuted = model(permute_goals(batch, perm))
        padded = model(pad_goals(batch, 2))
        loss = model.loss(batch).loss
        loss_perm = model.loss(permute_goals(batch, perm)).loss
        loss_pad = model.loss(pad_goals(batch, 2)).loss
    torch.testing.assert_close(permuted.trajectories[:, :n], base.trajectories[:, perm], atol=1e-5, rtol=1e-5)
    torch.testing.assert_close(permuted.trajectories[:, n], base.trajectories[:, n], atol=1e-5, rtol=1e-5)
    lp, lb = model.log_probs(permuted), model.log_probs(base)
    torch.testing.assert_close(lp[:, :n], lb[:, perm], atol=1e-5, rtol=1e-5)
    torch.testing.assert_close(model.log_probs(padded)[:, :n], lb[:, :n], atol=1e-5, rtol=1e-5)
    torch.testing.assert_close(model.log_probs(padded)[:, -1], lb[:, -1], atol=1e-5, rtol=1e-5)
    torch.testing.assert_close(loss_perm, loss, atol=1e-5, rtol=1e-5)
    torch.testing.assert_close(loss_pad, loss, atol=1e-5, rtol=1e-5)


def test_goal_modes_map_back_through_their_path(batch: Batch) -> None:
    model = GoalNet(ModelConfig(hidden=16))
    out = model(batch)
    out = dataclasses.replace(
        out, trajectories=torch.cat([batch.future_ac[:, :, None], out.trajectories[:, -1:]], dim=1)
    )
    xy = model.to_actor_frame(out, batch)  # the ground truth in each followed path frame maps back to future_xy
    followed = batch.target_goal > 0
    err = (xy[:, :-1, 0] - batch.future_xy[:, None]).norm(dim=-1).amax(-1)  # (B, N)
    assert followed.any() and (err[followed] < 1e-3).all()


def test_loss_by_hand() -> None:
    cfg = ModelConfig(temporal_modes=2, hidden=8, cross_track_weight=3.0, regression_weight=0.5)
    model = GoalNet(cfg)
    t = 12
    zeros = torch.zeros(1, t, 2)
    future_ac = torch.stack([torch.stack([torch.full((t,), 1.0), torch.zeros(t)], -1)] * 2)[None]  # (1, 2, T, 2)
    future_xy = torch.stack([torch.full((t,), 2.0), torch.full((t,), 1.0)], -1)[None]  # (1, T, 2)
    traj = torch.zeros(1, 3, 2, t, 2)
    traj[0, 0, 0, :, 0] = 1.5  # goal 0, mode 0: along error 0.5 -> dist 0.5 (closest)
    traj[0, 0, 1, :, 1] = 1.0  # goal 0, mode 1: along 1, cross 1 -> dist 1 + 3 = 4
    traj[0, 1, 1, :, 0] = 1.0  # goal 1 (not followed): irrelevant
    traj[0, 2, 1] = future_xy[0]  # goal-free mode 1 exact (target 0): irrelevant
    spatial = torch.tensor([[0.2, -0.1, 0.3]])
    temporal = torch.tensor([[[0.5, -0.5], [0.0, 0.0], [1.0, 2.0]]])
    fake = GoalNetOutput(spatial, temporal, traj, torch.ones(1, 3, dtype=torch.bool))
    b = Batch(
        history_xy=torch.zeros(1, 5, 2),
        history_valid=torch.ones(1, 5, dtype=torch.bool),
        state=torch.zeros(1, 10),
        category=torch.zeros(1, dtype=torch.long),
        speed_mps=torch.zeros(1),
        yaw_rate_rps=torch.zeros(1),
        rollout_xy=zeros,
        future_xy=future_xy,
        future_valid=torch.ones(1, t, dtype=torch.bool),
        goal_paths_xy=torch.zeros(1, 2, 80, 2),
        goal_paths_valid=torch.ones(1, 2, 80, dtype=torch.bool),
        goal_rasters=torch.zeros(1, 2, 8, 80, 4),
        goal_rollouts_ac=torch.zeros(1, 2, t, 2),
        future_ac=future_ac,
        goal_mask=torch.ones(1, 2, dtype=torch.bool),
        target_goal=torch.tensor([[1.0, 0.0]]),
        target_free=torch.zeros(1),
        world_from_actor=torch.zeros(1, 3, dtype=torch.float64),
        bev=None,
        scene_id=["s"],
        sample_id=["x"],
        actor_id=["a"],
    )
    model.forward = lambda batch: fake  # type: ignore[method-assign]
    out = model.loss(b)
    logp = F.log_softmax(spatial, -1)[0, 0] + F.log_softmax(temporal[0, 0], -1)[0]
    assert out.parts["cls"] == pytest.approx(-float(logp), rel=1e-5)
    assert out.parts["reg"] == pytest.approx(0.5, rel=1e-5)
    assert float(out.loss) == pytest.approx(-float(logp) + 0.5 * 0.5, rel=1e-5)


@pytest.mark.parametrize("kind", [k for k in ModelKind if k is not ModelKind.GOALNET])
def test_baselines_predict_and_loss(batch: Batch, kind: ModelKind) -> None:
    torch.manual_seed(0)
    cfg = ModelConfig(kind=kind, hidden=16, num_anchors=8)
    model = build_model(cfg, torch.randn(8, 12, 2) if kind in (ModelKind.MULTIPATH, ModelKind.COVERNET) else None)
    pred = model.predict(batch)
    k = {ModelKind.MTP: 3, ModelKind.MULTIPATH: 8, ModelKind.COVERNET: 8}.get(kind, 1)
    assert pred.trajectories.shape == (16, k, 12, 2)
    torch.testing.assert_close(pred.probabilities.sum(-1), torch.ones(16))
    out = model.loss(batch)
    assert torch.isfinite(out.loss)
    if kind.trainable:
        out.loss.backward()
        assert any(p.grad is not None and p.grad.abs().sum() > 0 for p in model.parameters())


def test_constant_velocity_matches_the_devkit_formulas(batch: Batch) -> None:
    b = dataclasses.replace(batch, speed_mps=torch.full((16,), 2.0), yaw_rate_rps=torch.full((16,), 0.2))
    cv = build_model(ModelConfig(kind=ModelKind.CV)).predict(b).trajectories[0, 0]
    assert cv[-1].tolist() == pytest.approx([12.0, 0.0])
    ctrv = build_model(ModelConfig(kind=ModelKind.CTRV)).predict(b).trajectories[0, 0]
    x = y = yaw = 0.0
    for _ in range(12):  # devkit: position first, then yaw
        x += 0.5 * 2.0 * torch.cos(torch.tensor(yaw)).item()
        y += 0.5 * 2.0 * torch.sin(torch.tensor(yaw)).item()
        yaw += 0.5 * 0.2
    assert ctrv[-1].tolist() == pytest.approx([x, y], rel=1e-5)
