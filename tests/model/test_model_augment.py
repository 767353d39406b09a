"""Observation-noise augmentation (TrainConfig.observation_noise_m) and the history speed estimates."""

from __future__ import annotations

import dataclasses
import math
from pathlib import Path

import numpy as np
import pytest
import torch

from goalnet_model.augment import DT_S, observation_noise
from goalnet_model.batch import Batch
from goalnet_model.config import TrainConfig
from goalnet_model.loader import Selection, ShardStream
from goalnet_model.predictor import history_speed


@pytest.fixture(scope="module")
def batch(toy_shards: Path) -> Batch:
    return next(iter(ShardStream(str(toy_shards), 256, Selection.TRAIN)))


def _noisy(batch: Batch, sigma: float, seed: int = 0) -> Batch:
    return observation_noise(batch, sigma, torch.Generator().manual_seed(seed))


def test_zero_sigma_is_identity(batch: Batch) -> None:
    assert _noisy(batch, 0.0) is batch


def test_noise_moves_past_points_only_and_is_deterministic(batch: Batch) -> None:
    a, b, c = _noisy(batch, 0.3, 1), _noisy(batch, 0.3, 1), _noisy(batch, 0.3, 2)
    assert torch.equal(a.history_xy, b.history_xy) and torch.equal(a.goal_rollouts_ac, b.goal_rollouts_ac)
    assert not torch.equal(a.history_xy, c.history_xy)
    delta = a.history_xy - batch.history_xy
    assert torch.all(delta[:, -1] == 0), "the current position is the actor frame's origin"
    assert torch.all(delta[~batch.history_valid] == 0), "invalid history points stay zero"
    moved = delta[:, :-1][batch.history_valid[:, :-1]]
    assert len(moved) > 100 and abs(float(moved.std()) - 0.3) < 0.05
    # what the noise must not touch: targets, goal paths, labels
    for name in ("future_xy", "future_ac", "goal_paths_xy", "target_goal", "target_free", "goal_rasters"):
        assert getattr(a, name) is getattr(batch, name)


def test_states_follow_the_pipelines_backward_differences(batch: Batch) -> None:
    """The velocity / acceleration changes are those of v = (p0 - p-1) / dt, a = (v0 - v-1) / dt on the points."""
    out = _noisy(batch, 0.5, 3)
    h0, h1 = batch.history_xy, out.history_xy
    vel_ok = batch.state[:, 8] > 0.5
    acc_ok = batch.state[:, 9] > 0.5
    assert vel_ok.sum() > 50 and acc_ok.sum() > 50
    dv_expected = ((h1[:, -1] - h1[:, -2]) - (h0[:, -1] - h0[:, -2])) / DT_S
    dv = out.state[:, 0:2] - batch.state[:, 0:2]
    torch.testing.assert_close(dv[vel_ok], dv_expected[vel_ok], atol=1e-4, rtol=0)
    assert torch.all(dv[~vel_ok] == 0)
    second = lambda h: (h[:, -1] - 2 * h[:, -2] + h[:, -3]) / DT_S**2  # noqa: E731
    da = out.state[:, 2:4] - batch.state[:, 2:4]
    torch.testing.assert_close(da[acc_ok], (second(h1) - second(h0))[acc_ok], atol=1e-3, rtol=0)
    torch.testing.assert_close(out.speed_mps, torch.linalg.vector_norm(out.state[:, 0:2], dim=-1))
    torch.testing.assert_close(out.state[:, 4], out.speed_mps)
    t = torch.arange(1, 13, dtype=torch.float32)[None, :, None] * DT_S
    expected_rollout = batch.rollout_xy + dv[:, None] * t + 0.5 * da[:, None] * t**2
    torch.testing.assert_close(out.rollout_xy, expected_rollout, atol=1e-4, rtol=1e-5)


def test_fitted_acceleration_follows_the_least_squares_fit(batch: Batch) -> None:
    """With acceleration_fit_s (pipelines/goalnet-tracked.toml) the change is 2 c of the quadratic fit's change."""
    fit_s, window_s = 2.0, 0.5
    out = observation_noise(batch, 0.5, torch.Generator().manual_seed(7), fit_s, window_s)
    plain = observation_noise(batch, 0.5, torch.Generator().manual_seed(7))
    assert torch.equal(out.history_xy, plain.history_xy)  # the same draws; only the estimator differs
    acc_ok = batch.state[:, 9] > 0.5
    full = batch.history_valid.all(1) & acc_ok
    assert full.sum() > 50
    tau = (np.arange(batch.history_xy.shape[1]) - (batch.history_xy.shape[1] - 1)) * DT_S
    keep = tau >= -(fit_s + window_s / 2)

    def two_c(h: torch.Tensor) -> np.ndarray:
        pts = h.numpy().astype(np.float64)[:, keep]  # (B, n, 2)
        return np.stack([2 * np.polyfit(tau[keep], pts[i], 2)[0] for i in range(len(pts))])

    da = (out.state[:, 2:4] - batch.state[:, 2:4]).numpy()
    expected = two_c(out.history_xy) - two_c(batch.history_xy)
    np.testing.assert_allclose(da[full.numpy()], expected[full.numpy()], atol=2e-3, rtol=0)
    assert np.all(da[~acc_ok.numpy()] == 0)
    fitted_rms = float(np.sqrt((da[full.numpy()] ** 2).mean()))
    second_rms = float(np.sqrt(((plain.state[:, 2:4] - batch.state[:, 2:4]).numpy()[full.numpy()] ** 2).mean()))
    assert fitted_rms < 0.5 * second_rms  # the fit averages the noise the second difference amplifies
    # a row whose history cannot carry the fit (fewer than 4 points in the window) keeps its acceleration
    short = dataclasses.replace(batch, history_valid=batch.history_valid.clone())
    short.history_valid[:, :2] = False
    kept = observation_noise(short, 0.5, torch.Generator().manual_seed(7), fit_s, window_s)
    assert torch.equal(kept.state[:, 2:4], short.state[:, 2:4])


def test_goal_rollouts_reprojected_like_the_pipeline(batch: Batch) -> None:
    """With a negligible noise the re-projected path-frame rollouts equal the pipeline's stored ones."""
    out = _noisy(batch, 1e-7, 4)
    mask = batch.goal_mask
    assert mask.sum() > 50
    err = (out.goal_rollouts_ac - batch.goal_rollouts_ac).abs()[mask]
    assert float(err.max()) < 0.05, float(err.max())
    noisy = _noisy(batch, 0.5, 4)
    assert not torch.allclose(noisy.goal_rollouts_ac[mask], batch.goal_rollouts_ac[mask])
    assert torch.all(noisy.goal_rollouts_ac[~mask] == batch.goal_rollouts_ac[~mask])


def test_history_speed_estimates(batch: Batch) -> None:
    full = batch.history_valid.all(1)
    last2 = history_speed(batch, "last2")
    ok = full & (batch.state[:, 8] > 0.5)
    torch.testing.assert_close(last2[ok], torch.linalg.vector_norm(batch.state[ok, 0:2], dim=-1), atol=0.3, rtol=0.05)
    assert torch.equal(history_speed(batch, "row"), batch.speed_mps)
    # a straight line at 4 m/s with noise: the 5-point fit is closer to 4 than the 2-point difference on average
    line = dataclasses.replace(
        batch,
        history_xy=torch.stack([torch.arange(-4, 1) * 2.0, torch.zeros(5)], -1)[None].repeat(len(batch), 1, 1),
        history_valid=torch.ones_like(batch.history_valid),
    )
    noisy = _noisy(line, 0.3, 5)
    e2 = (history_speed(noisy, "last2") - 4).abs().mean()
    e5 = (history_speed(noisy, "fit5") - 4).abs().mean()
    assert float(e5) < 0.6 * float(e2)
    with pytest.raises(ValueError, match="speed estimate"):
        history_speed(batch, "fit9")


def test_train_config_field_round_trips_and_is_checked() -> None:
    cfg = TrainConfig(observation_noise_m=0.25)
    assert TrainConfig.from_dict(cfg.to_dict()) == cfg
    with pytest.raises(ValueError, match="observation_noise_m"):
        TrainConfig(observation_noise_m=-1.0)
    assert math.isfinite(TrainConfig().observation_noise_m)


def test_noisy_training_runs_and_is_deterministic(toy_shards: Path, tmp_path: Path) -> None:
    from goalnet_model.checkpoint import load_checkpoint
    from goalnet_model.train import train

    cfg = TrainConfig(epochs=1, max_steps=3, batch_size=32, observation_noise_m=0.3, cache_mb=0)
    weights = []
    for name in ("a", "b"):
        train(str(toy_shards), tmp_path / name, cfg, device_name="cpu", progress=False)
        _, state = load_checkpoint(tmp_path / name)
        weights.append(state["model"])
    for k in weights[0]:
        assert torch.equal(weights[0][k], weights[1][k]), k
    plain = TrainConfig(epochs=1, max_steps=3, batch_size=32, cache_mb=0)
    train(str(toy_shards), tmp_path / "c", plain, device_name="cpu", progress=False)
    _, state = load_checkpoint(tmp_path / "c")
    assert any(not torch.equal(weights[0][k], state["model"][k]) for k in weights[0]), "the noise changes training"
    assert np.isfinite([float(v.float().abs().sum()) for v in state["model"].values()]).all()


def test_without_acceleration_leaves_constant_velocity_rollouts(batch: Batch) -> None:
    from goalnet_model.augment import without_acceleration

    out = without_acceleration(batch)
    assert torch.all(out.state[:, 2:4] == 0)
    t = torch.arange(1, 13, dtype=torch.float32)[None, :, None] * DT_S
    torch.testing.assert_close(out.rollout_xy, batch.state[:, None, 0:2] * t, atol=2e-3, rtol=1e-4)
    moving = batch.goal_mask & (batch.state[:, 2:4].abs().sum(-1) > 0.5)[:, None]
    assert moving.sum() > 10
    assert not torch.allclose(out.goal_rollouts_ac[moving], batch.goal_rollouts_ac[moving])


def test_acceleration_noise_changes_acceleration_and_rollouts_only(batch: Batch) -> None:
    from goalnet_model.augment import acceleration_noise

    assert acceleration_noise(batch, 0.0, torch.Generator()) is batch
    out = acceleration_noise(batch, 2.0, torch.Generator().manual_seed(7))
    again = acceleration_noise(batch, 2.0, torch.Generator().manual_seed(7))
    assert torch.equal(out.state, again.state) and torch.equal(out.goal_rollouts_ac, again.goal_rollouts_ac)
    acc_ok = batch.state[:, 9] > 0.5
    da = out.state[:, 2:4] - batch.state[:, 2:4]
    assert torch.all(da[~acc_ok] == 0)
    assert abs(float(da[acc_ok].std()) - 2.0) < 0.4
    untouched = torch.cat([out.state[:, :2] - batch.state[:, :2], out.state[:, 4:] - batch.state[:, 4:]], dim=1)
    assert torch.all(untouched == 0), "velocity, speed, yaw rate, size and flags stay"
    assert out.history_xy is batch.history_xy and out.speed_mps.equal(batch.speed_mps)
    t = torch.arange(1, 13, dtype=torch.float32)[None, :, None] * DT_S
    torch.testing.assert_close(out.rollout_xy, batch.rollout_xy + 0.5 * da[:, None] * t**2, atol=1e-4, rtol=1e-5)
    mask = batch.goal_mask & acc_ok[:, None]
    along_change = (out.goal_rollouts_ac - batch.goal_rollouts_ac)[..., -1, 0][mask]
    # along a goal path the end of the rollout moves by about the along-heading part of 0.5 da t^2 (18 da_x m)
    expected = (18.0 * da[:, 0])[:, None].expand_as(batch.goal_mask)[mask]
    assert float(torch.corrcoef(torch.stack([along_change, expected]))[0, 1]) > 0.6  # paths that turn bend the rest


def test_training_uses_acceleration_noise(toy_shards: Path, tmp_path: Path) -> None:
    from goalnet_model.checkpoint import load_checkpoint
    from goalnet_model.train import train

    runs = {}
    for name, sigma in (("plain", 0.0), ("noisy", 2.0)):
        cfg = TrainConfig(epochs=1, max_steps=2, batch_size=32, acceleration_noise_mps2=sigma, cache_mb=0)
        train(str(toy_shards), tmp_path / name, cfg, device_name="cpu", progress=False)
        meta, state = load_checkpoint(tmp_path / name)
        assert meta.config.acceleration_noise_mps2 == sigma
        runs[name] = state["model"]
    assert any(not torch.equal(runs["plain"][k], runs["noisy"][k]) for k in runs["plain"])
