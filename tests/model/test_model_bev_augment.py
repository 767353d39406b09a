"""BEV raster augmentation of the baselines (goalnet_model.augment.bev_augment, TrainConfig.bev_*)."""

from __future__ import annotations

import dataclasses
from pathlib import Path

import numpy as np
import pytest
import torch
from scipy import ndimage

from goalnet_model.augment import BEV_DROP_GROUPS, bev_augment
from goalnet_model.batch import Batch
from goalnet_model.config import BevChannel as C
from goalnet_model.config import BevConfig, ModelConfig, ModelKind, TrainConfig
from goalnet_model.loader import Selection, ShardStream

NEIGHBOURS = [C.NEIGHBOR_BOX, C.NEIGHBOR_SPEED, C.NEIGHBOR_HISTORY]
LANE_MASKS = [C.VEHICLE_LANE, C.INTERSECTION_LANE, C.BIKE_LANE]


@pytest.fixture(scope="module")
def batch(toy_shards: Path) -> Batch:
    b = next(iter(ShardStream(str(toy_shards), 128, Selection.TRAIN, bev=BevConfig())))
    assert b.bev is not None
    assert (b.bev[:, C.VEHICLE_LANE] > 0).sum() > 1000, "the toy world draws lanes"
    assert (b.bev[:, C.NEIGHBOR_BOX] > 0).flatten(1).any(1).sum() > 20, "and neighbours"
    return b


def _aug(batch: Batch, g: float = 0.0, d: float = 0.0, n: float = 0.0, seed: int = 0) -> torch.Tensor:
    out = bev_augment(batch, g, d, n, torch.Generator().manual_seed(seed)).bev
    assert out is not None
    return out


def test_off_is_identity_and_bad_input_is_refused(batch: Batch) -> None:
    assert bev_augment(batch, 0.0, 0.0, 0.0, torch.Generator()) is batch
    with pytest.raises(ValueError, match="lane_dilation"):
        bev_augment(batch, 0.0, 1.5, 0.0, torch.Generator())
    legacy = dataclasses.replace(batch, bev=torch.zeros(len(batch), 4, 48, 48))
    with pytest.raises(ValueError, match="map-context"):
        bev_augment(legacy, 0.1, 0.0, 0.0, torch.Generator())
    with pytest.raises(ValueError, match="bev_neighbor_drop"):
        TrainConfig(bev_neighbor_drop=-0.1)
    cfg = TrainConfig(bev_group_dropout=0.2, bev_lane_dilation=0.5, bev_neighbor_drop=0.1)
    assert TrainConfig.from_dict(cfg.to_dict()) == cfg


def test_group_dropout_zeroes_whole_groups_and_keeps_the_actor(batch: Batch) -> None:
    assert batch.bev is not None
    assert torch.all(_aug(batch, g=1.0)[:, [ch for chs in BEV_DROP_GROUPS.values() for ch in chs]] == 0)
    out = _aug(batch, g=0.5, seed=3)
    assert torch.equal(out, _aug(batch, g=0.5, seed=3)), "deterministic for a seed"
    assert not torch.equal(out, _aug(batch, g=0.5, seed=4))
    torch.testing.assert_close(out[:, [C.ACTOR_HISTORY, C.ACTOR_BOX]], batch.bev[:, [C.ACTOR_HISTORY, C.ACTOR_BOX]])
    dropped = 0
    for channels in BEV_DROP_GROUPS.values():
        idx = list(channels)
        same = (out[:, idx] == batch.bev[:, idx]).flatten(1).all(1)
        zero = (out[:, idx] == 0).flatten(1).all(1)
        assert torch.all(same | zero), "a group is either kept as it is or dropped entirely"
        had = (batch.bev[:, idx] != 0).flatten(1).any(1)
        dropped += int((zero & had).sum())
        assert 0 < int((zero & had).sum()) < int(had.sum()) or not had.any()
    assert dropped > 20


def test_lane_dilation_thickens_lanes_with_their_direction(batch: Batch) -> None:
    assert batch.bev is not None
    out = _aug(batch, d=1.0)
    for ch in LANE_MASKS:  # oracle: out (r, c) = max of in over (r..r+1, c..c+1), zero outside the image
        src = np.pad(batch.bev[:, ch].numpy(), ((0, 0), (0, 1), (0, 1)))
        expected = np.maximum.reduce([src[:, :-1, :-1], src[:, 1:, :-1], src[:, :-1, 1:], src[:, 1:, 1:]])
        np.testing.assert_array_equal(out[:, ch].numpy(), expected)
    before, after = batch.bev[:, C.VEHICLE_LANE] > 0, out[:, C.VEHICLE_LANE] > 0
    assert torch.all(after[before]) and after.sum() > 1.5 * before.sum()
    direction = torch.stack([out[:, C.LANE_COS], out[:, C.LANE_SIN]], -1)
    torch.testing.assert_close(direction[after].norm(dim=-1), torch.ones(int(after.sum())), atol=1e-5, rtol=0)
    # every new pixel's direction is that of a lane pixel of its 2 x 2 window
    orig = torch.stack([batch.bev[:, C.LANE_COS], batch.bev[:, C.LANE_SIN]], -1)
    rows, r, c = torch.nonzero(after & ~before, as_tuple=True)
    found = torch.zeros(len(rows), dtype=torch.bool)
    for dr in (0, 1):
        for dc in (0, 1):
            rr, cc = (r + dr).clamp(max=47), (c + dc).clamp(max=47)
            ok = before[rows, rr, cc] & ((orig[rows, rr, cc] - direction[rows, r, c]).abs().max(-1).values < 1e-6)
            found |= ok
    assert len(rows) > 100 and bool(found.all())
    torch.testing.assert_close(direction[before], orig[before])
    others = [ch for ch in C if ch not in (*LANE_MASKS, C.LANE_COS, C.LANE_SIN)]
    assert torch.equal(out[:, others], batch.bev[:, others])


def test_neighbor_drop_removes_whole_blobs(batch: Batch) -> None:
    assert batch.bev is not None
    assert torch.all(_aug(batch, n=1.0)[:, NEIGHBOURS] == 0)
    out = _aug(batch, n=0.5, seed=1)
    others = [ch for ch in C if ch not in NEIGHBOURS]
    assert torch.equal(out[:, others], batch.bev[:, others])
    occupied = (batch.bev[:, NEIGHBOURS] != 0).any(1).numpy()
    kept_blobs = dropped_blobs = 0
    for r in range(len(batch)):
        labels, count = ndimage.label(occupied[r], structure=np.ones((3, 3)))  # 8-connected blobs (oracle)
        for k in range(1, count + 1):
            blob = torch.from_numpy(labels == k)
            now, was = out[r, NEIGHBOURS][:, blob], batch.bev[r, NEIGHBOURS][:, blob]
            if torch.equal(now, was):
                kept_blobs += 1
            else:
                assert torch.all(now == 0), "a blob is kept as it is or removed entirely"
                dropped_blobs += 1
    assert kept_blobs > 20 and dropped_blobs > 20


def test_bev_augmented_training_is_deterministic_and_changes_training(toy_shards: Path, tmp_path: Path) -> None:
    from goalnet_model.checkpoint import load_checkpoint
    from goalnet_model.train import train

    model = ModelConfig(kind=ModelKind.MTP)
    aug = TrainConfig(model=model, epochs=1, max_steps=3, batch_size=32, cache_mb=0, bev_group_dropout=0.3,
                      bev_lane_dilation=0.5, bev_neighbor_drop=0.3)  # fmt: skip
    weights = []
    for name, cfg in (("a", aug), ("b", aug), ("plain", dataclasses.replace(aug, bev_group_dropout=0.0,
                      bev_lane_dilation=0.0, bev_neighbor_drop=0.0))):  # fmt: skip
        train(str(toy_shards), tmp_path / name, cfg, device_name="cpu", progress=False)
        weights.append(load_checkpoint(tmp_path / name)[1]["model"])
    assert all(torch.equal(weights[0][k], weights[1][k]) for k in weights[0])
    assert any(not torch.equal(weights[0][k], weights[2][k]) for k in weights[0]), "the augmentation changes training"


def test_bev_dropout_acts_in_training_only_and_keeps_the_weights_layout(batch: Batch) -> None:
    from goalnet_model.models import build_model

    torch.manual_seed(0)
    plain = build_model(ModelConfig(kind=ModelKind.MTP))
    dropped = build_model(ModelConfig(kind=ModelKind.MTP, bev_dropout=0.5))
    dropped.load_state_dict(plain.state_dict())  # strict: the same keys and shapes
    plain.eval(), dropped.eval()
    with torch.no_grad():
        torch.testing.assert_close(dropped.predict(batch).trajectories, plain.predict(batch).trajectories)
        dropped.train()
        assert not torch.allclose(dropped.predict(batch).trajectories, plain.predict(batch).trajectories)
    with pytest.raises(ValueError, match="bev_dropout"):
        ModelConfig(bev_dropout=1.0)


def test_bev_settings_leave_goalnet_training_unchanged(toy_shards: Path, tmp_path: Path) -> None:
    """The experiment's [train] / [model] sections are shared by every model: GoalNet reads no BEV raster."""
    from goalnet_model.checkpoint import load_checkpoint
    from goalnet_model.train import train

    plain = TrainConfig(epochs=1, max_steps=2, batch_size=32, cache_mb=0)
    bev = dataclasses.replace(
        plain, model=ModelConfig(bev_dropout=0.3), bev_group_dropout=0.5, bev_lane_dilation=0.5, bev_neighbor_drop=0.5
    )
    weights = []
    for name, cfg in (("plain", plain), ("bev", bev)):
        train(str(toy_shards), tmp_path / name, cfg, device_name="cpu", progress=False)
        weights.append(load_checkpoint(tmp_path / name)[1]["model"])
    assert weights[0].keys() == weights[1].keys()
    assert all(torch.equal(weights[0][k], weights[1][k]) for k in weights[0])
