"""Fair comparisons: GoalNet's Table 3 ablation switches, one output parameterisation, published trajectory sets."""

from __future__ import annotations

import dataclasses
import json
from pathlib import Path

import numpy as np
import pytest
import torch

from goalnet_data.errors import GoalnetError
from goalnet_data.shards.dataset import open_dataset
from goalnet_model.baselines import CoverNet, MultiPath
from goalnet_model.batch import Batch, batch_from_arrow
from goalnet_model.config import BevConfig, ModelConfig, ModelKind
from goalnet_model.goalnet import GoalNet
from goalnet_model.predictor import constant_speed_base
from goalnet_model.trajectory_sets import build_trajectory_set, constant_velocity_base, load_trajectory_set


@pytest.fixture(scope="module")
def batch(toy_shards: Path) -> Batch:
    table = open_dataset(str(toy_shards)).read_shard(0)
    table = table.filter(table.column("num_goals").to_numpy() >= 2).slice(0, 12)
    return batch_from_arrow(table, BevConfig())


def perturbed(b: Batch, field: str) -> Batch:
    g = torch.Generator().manual_seed(0)
    x = getattr(b, field)
    return dataclasses.replace(b, **{field: x + torch.randn(x.shape, generator=g)})


@pytest.mark.parametrize(
    ("switch", "field"),
    [("path_rasters", "goal_rasters"), ("rollout_edges", "goal_rollouts_ac")],
)
def test_ablation_removes_exactly_its_input(batch: Batch, switch: str, field: str) -> None:
    torch.manual_seed(0)
    full = GoalNet(ModelConfig(hidden=16))
    torch.manual_seed(0)
    ablated = GoalNet(ModelConfig(hidden=16, **{switch: False}))
    with torch.no_grad():
        a, b2 = ablated.predict(batch), ablated.predict(perturbed(batch, field))
        f1, f2 = full.predict(batch), full.predict(perturbed(batch, field))
    assert torch.allclose(a.trajectories, b2.trajectories) and torch.allclose(a.probabilities, b2.probabilities)
    assert not torch.allclose(f1.probabilities, f2.probabilities)  # the full model does read it
    assert sum(p.numel() for p in ablated.parameters()) < sum(p.numel() for p in full.parameters())
    loss = ablated.loss(batch).loss
    loss.backward()
    assert torch.isfinite(loss)
    assert ablated.cfg.display_name.startswith("GoalNet-1T (no ")


def test_actor_frame_ablation_regresses_xy_and_sees_the_path(batch: Batch) -> None:
    torch.manual_seed(0)
    model = GoalNet(ModelConfig(hidden=16, path_frame=False))
    with torch.no_grad():
        out = model.forward(batch)
        xy = model.to_actor_frame(out, batch)
        moved = model.predict(perturbed(batch, "goal_paths_xy"))
        ignores_targets = model.predict(perturbed(batch, "future_ac"))
    assert torch.equal(xy, out.trajectories)  # no path-frame conversion
    assert not torch.allclose(moved.probabilities, model.predict(batch).probabilities)  # the path is an input
    assert torch.allclose(ignores_targets.trajectories, model.predict(batch).trajectories)
    # its loss regresses every goal mode onto the actor-frame future
    loss = model.loss(batch)
    assert torch.isfinite(loss.loss) and model.cfg.display_name == "GoalNet-1T (actor frame)"


def test_multipath_and_covernet_add_the_constant_velocity_base(batch: Batch) -> None:
    anchors = torch.randn(8, 12, 2)
    base = constant_speed_base(batch)
    for residual in (True, False):
        cfg = ModelConfig(kind=ModelKind.MULTIPATH, num_anchors=8, residual=residual, hidden=8)
        mp = MultiPath(cfg, anchors)
        want = anchors[None] + (base[:, None] if residual else 0.0)
        assert torch.allclose(mp.absolute_anchors(batch), want.expand(len(batch), -1, -1, -1))
        cn = CoverNet(dataclasses.replace(cfg, kind=ModelKind.COVERNET), anchors)
        assert torch.allclose(cn.predict(batch).trajectories, want.expand(len(batch), -1, -1, -1))
    published = CoverNet(ModelConfig(kind=ModelKind.COVERNET, num_anchors=8, trajectory_set_path="set.npy"), anchors)
    assert torch.allclose(published.predict(batch).trajectories[0], anchors)  # a published set is absolute


def test_residual_sets_are_fitted_to_offsets_from_the_base() -> None:
    rng = np.random.default_rng(0)
    speeds = rng.uniform(0.0, 15.0, 400)
    base = constant_velocity_base(speeds, 12)
    futures = base + rng.normal(0.0, 0.05, base.shape)  # everybody holds their speed
    cfg = ModelConfig(kind=ModelKind.MULTIPATH, num_anchors=4)
    residual = build_trajectory_set(cfg, futures, speeds)
    absolute = build_trajectory_set(dataclasses.replace(cfg, residual=False), futures, speeds)
    assert np.abs(residual).max() < 0.3  # offsets near zero
    assert np.abs(absolute).max() > 10.0  # absolute anchors spread over the speeds
    cover = build_trajectory_set(dataclasses.replace(cfg, kind=ModelKind.COVERNET), futures, speeds)
    assert len(cover) == 1  # one residual member covers everybody within 2 m


def test_load_published_trajectory_sets(tmp_path: Path) -> None:
    sets = np.random.default_rng(0).normal(0.0, 5.0, (5, 12, 2))
    np.save(tmp_path / "ours.npy", sets)
    np.testing.assert_allclose(load_trajectory_set(tmp_path / "ours.npy"), sets, rtol=1e-6)
    # nuscenes-devkit agent frame: +y forward, +x right -> ours: +x forward, +y left
    devkit = np.stack([-sets[..., 1], sets[..., 0]], axis=-1)
    (tmp_path / "devkit.json").write_text(json.dumps({"frame": "y_forward", "trajectories": devkit.tolist()}))
    np.testing.assert_allclose(load_trajectory_set(tmp_path / "devkit.json"), sets, rtol=1e-5, atol=1e-5)
    cfg = ModelConfig(kind=ModelKind.COVERNET, trajectory_set_path=str(tmp_path / "devkit.json"))
    assert build_trajectory_set(cfg, np.zeros((3, 12, 2)), np.zeros(3)).shape == (5, 12, 2)


@pytest.mark.parametrize(
    ("name", "content", "match"),
    [
        ("bad.json", {"frame": "z_up", "trajectories": [[[0, 0]] * 12]}, "frame"),
        ("short.json", {"trajectories": [[[0, 0]] * 6]}, "shape"),
        ("nan.json", {"trajectories": [[[float("nan"), 0]] * 12]}, "non-finite"),
        ("list.json", [1, 2], "trajectories"),
        ("set.pkl", None, r"\.npy or \.json"),
    ],
)
def test_bad_trajectory_set_files(tmp_path: Path, name: str, content: object, match: str) -> None:
    path = tmp_path / name
    path.write_text(json.dumps(content) if content is not None else "x")
    with pytest.raises(GoalnetError, match=match):
        load_trajectory_set(path)


def test_pickled_npy_is_refused(tmp_path: Path) -> None:
    np.save(tmp_path / "obj.npy", np.array([{"a": 1}], dtype=object), allow_pickle=True)
    with pytest.raises(GoalnetError, match=r"obj\.npy"):
        load_trajectory_set(tmp_path / "obj.npy")
