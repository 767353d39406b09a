"""Rigid 2D transforms between the world frame and an actor frame."""

from __future__ import annotations

import numpy as np
from numpy.typing import ArrayLike, NDArray

Array = NDArray[np.float64]


def wrap_angle(angle_rad: ArrayLike) -> Array:
    """Wrap angles to [-pi, pi).

    Args:
        angle_rad: angles of any shape, radians.

    Returns:
        Float64 array of the same shape in [-pi, pi).
    """
    a = np.asarray(angle_rad, dtype=np.float64)
    out: Array = np.mod(a + np.pi, 2.0 * np.pi) - np.pi
    return out


def rotation(yaw_rad: ArrayLike) -> Array:
    """Rotation matrices for yaws of shape (...,) -> (..., 2, 2)."""
    yaw = np.asarray(yaw_rad, dtype=np.float64)
    c, s = np.cos(yaw), np.sin(yaw)
    return np.stack([np.stack([c, -s], axis=-1), np.stack([s, c], axis=-1)], axis=-2)


def world_from_actor(points_actor: ArrayLike, pose_world: ArrayLike) -> Array:
    """Map actor-frame points to the world.

    Args:
        points_actor: (..., T, 2) points in the actor frame.
        pose_world: (..., 3) actor pose ``[x_m, y_m, yaw_rad]`` in the world, leading shape matching ``points``.

    Returns:
        (..., T, 2) world points.
    """
    p = np.asarray(points_actor, dtype=np.float64)
    pose = np.asarray(pose_world, dtype=np.float64)
    c, s = np.cos(pose[..., 2])[..., None], np.sin(pose[..., 2])[..., None]
    x = c * p[..., 0] - s * p[..., 1] + pose[..., 0:1]
    y = s * p[..., 0] + c * p[..., 1] + pose[..., 1:2]
    return np.stack([x, y], axis=-1)


def actor_from_world(points_world: ArrayLike, pose_world: ArrayLike) -> Array:
    """Map world points into the actor frame; the inverse of :func:`world_from_actor`.

    Args:
        points_world: (..., T, 2) world points.
        pose_world: (..., 3) actor pose ``[x_m, y_m, yaw_rad]``.

    Returns:
        (..., T, 2) points with +x along the actor heading and +y to its left.
    """
    p = np.asarray(points_world, dtype=np.float64)
    pose = np.asarray(pose_world, dtype=np.float64)
    dx = p[..., 0] - pose[..., 0:1]
    dy = p[..., 1] - pose[..., 1:2]
    c, s = np.cos(pose[..., 2])[..., None], np.sin(pose[..., 2])[..., None]
    return np.stack([c * dx + s * dy, -s * dx + c * dy], axis=-1)
