"""The torch path -> actor frame transform equals goalnet_data's numpy world_from_path."""

from __future__ import annotations

import numpy as np
import pytest
import torch

from goalnet_data.geometry.frenet import path_from_world
from goalnet_data.geometry.frenet import world_from_path as np_world_from_path
from goalnet_model.geometry import rotate, world_from_path


def random_paths(rng: np.random.Generator, batch: int, points: int) -> tuple[np.ndarray, np.ndarray]:
    heading = np.cumsum(rng.normal(0.0, 0.15, size=(batch, points - 1)), axis=1)
    steps = np.stack([np.cos(heading), np.sin(heading)], axis=-1) * rng.uniform(0.5, 1.5, size=(batch, points - 1, 1))
    paths = np.concatenate([rng.normal(0, 3, size=(batch, 1, 2)), steps], axis=1).cumsum(axis=1)
    n_valid = rng.integers(2, points + 1, size=batch)
    valid = np.arange(points)[None] < n_valid[:, None]
    paths = np.where(valid[..., None], paths, 0.0)  # padding, as the loader writes it
    return paths, valid


def test_matches_numpy_including_extrapolation() -> None:
    rng = np.random.default_rng(0)
    paths, valid = random_paths(rng, 64, 20)
    along = rng.uniform(-5.0, 30.0, size=(64, 12))  # before the start, inside, and past the end
    cross = rng.uniform(-3.0, 3.0, size=(64, 12))
    want = np_world_from_path(along, cross, paths, valid)
    got = world_from_path(
        torch.from_numpy(along), torch.from_numpy(cross), torch.from_numpy(paths), torch.from_numpy(valid)
    )
    np.testing.assert_allclose(got.numpy(), want, atol=1e-9)


def test_inverts_the_projection_and_is_differentiable() -> None:
    rng = np.random.default_rng(1)
    paths, valid = random_paths(rng, 8, 30)
    points = rng.normal(0.0, 5.0, size=(8, 12, 2))
    ac = path_from_world(points, paths, valid, extend_ends=True)
    along = torch.tensor(ac.along_m, requires_grad=True)
    cross = torch.tensor(ac.cross_m, requires_grad=True)
    back = world_from_path(along, cross, torch.from_numpy(paths), torch.from_numpy(valid))
    # points in the fan of a convex vertex share (a, c) with others and do not round trip, in numpy either
    ref = np_world_from_path(ac.along_m, ac.cross_m, paths, valid)
    exact = np.linalg.norm(ref - points, axis=-1) < 1e-8
    assert exact.mean() > 0.7
    np.testing.assert_allclose(back.detach().numpy()[exact], points[exact], atol=1e-8)
    # (a, c) exactly at a vertex's arc length may take either adjacent segment's normal (last-ulp arc lengths)
    back.sum().backward()
    assert along.grad is not None and torch.isfinite(along.grad).all()
    assert cross.grad is not None and torch.isfinite(cross.grad).all()


def test_batched_leading_dims_and_float32() -> None:
    path = torch.tensor([[0.0, 0.0], [1.0, 0.0], [1.0, 1.0], [0.0, 0.0]])  # last point is padding
    valid = torch.tensor([True, True, True, False])
    along = torch.tensor([[0.5, 1.5, 3.0]])
    cross = torch.tensor([[1.0, 1.0, 0.0]])
    p = path.expand(2, 3, 4, 2)
    v = valid.expand(2, 3, 4)
    out = world_from_path(along.expand(2, 3, 3), cross.expand(2, 3, 3), p, v)
    assert out.shape == (2, 3, 3, 2) and out.dtype == torch.float32
    # 0.5 m along the first segment, 1 m to its left; 0.5 m up the second segment, 1 m left of it (-x);
    # 3 m along: 1 m past the end of the second segment, extrapolated straight
    expected = torch.tensor([[0.5, 1.0], [0.0, 0.5], [1.0, 2.0]])
    torch.testing.assert_close(out[1, 2], expected)


def test_shape_mismatch_is_an_error() -> None:
    with pytest.raises(ValueError, match="shapes"):
        world_from_path(torch.zeros(2, 3), torch.zeros(2, 3), torch.zeros(3, 5, 2), torch.ones(3, 5, dtype=torch.bool))


def test_rotate() -> None:
    out = rotate(torch.tensor([[[1.0, 0.0]]]), torch.tensor([np.pi / 2]))
    torch.testing.assert_close(out, torch.tensor([[[0.0, 1.0]]]), atol=1e-7, rtol=0)
