"""Arcline paths (the nuScenes map expansion v1.3 ``arcline_path_3`` record) and their discretization.

Shared by the nuScenes map reader and the synthetic-world generator, which writes such records.

An arcline path starts at a pose ``(x, y, yaw)`` and runs through three constant-curvature parts whose
turn directions are given by ``shape`` (``L`` = left / counter-clockwise, ``R`` = right, ``S`` =
straight); the curved parts share one ``radius``. Part ``i`` has signed curvature ``k_i = sign_i / radius``.

Two evaluators are provided:

- :func:`pose_at`, :func:`discretize` and :func:`discretize_lane` repeat the arithmetic of nuscenes-devkit
  1.2.0 (``map_expansion/arcline_path_utils.py``) operation for operation in Python ``math``, so that
  their output is bit-equal to ``NuScenesMap.discretize_lanes`` (tested against the devkit in its own
  virtualenv). They are the reference, and slow (a Python loop per point).
- :func:`sample_path` / :func:`sample_lane` are vectorized over the arc lengths asked for and evaluate the
  same closed form from the start pose of the part that holds each arc length. They agree with
  :func:`pose_at` to about 1e-12 m / rad (not bit for bit) and are what the map reader uses.

Conventions: poses are ``(x_m, y_m, yaw_rad)`` in the map's global frame, yaw wrapped to [-pi, pi).
"""

from __future__ import annotations

import dataclasses
import math
from collections.abc import Sequence
from typing import Any

import numpy as np
from numpy.typing import ArrayLike, NDArray

Pose = tuple[float, float, float]
"""``(x_m, y_m, yaw_rad)``."""

SHAPES = ("LSL", "LSR", "RSL", "RSR", "LRL", "RLR")
"""The arcline shapes the map expansion uses."""

STRAIGHT_RADIUS_M = 999.999
"""Radius nuScenes writes for straight lanes (the curved parts then have zero or tiny length)."""

_STRAIGHT_CURVATURE = 1e-6
"""Below this |curvature| (1/m) a part is evaluated as a straight line, as the devkit does."""


def principal_value(angle_rad: float) -> float:
    """Wrap an angle to [-pi, pi), with the devkit's arithmetic."""
    interval_min = -math.pi
    two_pi = 2 * math.pi
    return (angle_rad - interval_min) % two_pi + interval_min


def segment_signs(shape: str) -> tuple[int, int, int]:
    """Curvature signs (+1 left, -1 right, 0 straight) of the three parts of ``shape``."""
    s0 = 1 if shape in ("LRL", "LSL", "LSR") else -1
    s1 = 1 if shape == "RLR" else (-1 if shape == "LRL" else 0)
    s2 = 1 if shape in ("LRL", "LSL", "RSL") else -1
    return s0, s1, s2


@dataclasses.dataclass(frozen=True)
class ArclinePath:
    """One ``arcline_path_3`` record.

    Attributes:
        start_pose: ``(x, y, yaw)`` at the start (finite).
        shape: one of :data:`SHAPES`.
        radius: radius of the curved parts, metres, finite and > 0.
        segment_length: lengths of the three parts, metres, each finite and >= 0.
    """

    start_pose: Pose
    shape: str
    radius: float
    segment_length: tuple[float, float, float]

    def __post_init__(self) -> None:
        """Check the fields (raises ValueError naming the bad one) and store them as float tuples."""
        pose = tuple(float(v) for v in self.start_pose)
        if len(pose) != 3 or not all(math.isfinite(v) for v in pose):
            raise ValueError(f"arcline path: start_pose must be 3 finite numbers, got {self.start_pose}")
        if self.shape not in SHAPES:
            raise ValueError(f"arcline path: shape must be one of {SHAPES}, got {self.shape!r}")
        if not (math.isfinite(self.radius) and self.radius > 0):
            raise ValueError(f"arcline path: radius must be finite and > 0, got {self.radius}")
        seg = tuple(float(v) for v in self.segment_length)
        if len(seg) != 3 or not all(math.isfinite(v) and v >= 0 for v in seg):
            raise ValueError(f"arcline path: segment_length must be 3 finite numbers >= 0, got {seg}")
        if not math.isfinite(sum(seg)):
            raise ValueError(f"arcline path: total length of {seg} is not finite")
        object.__setattr__(self, "start_pose", pose)
        object.__setattr__(self, "segment_length", seg)
        object.__setattr__(self, "radius", float(self.radius))

    @property
    def length_m(self) -> float:
        """Total arc length, summed as the devkit sums it."""
        return float(sum(self.segment_length))

    def curvatures(self) -> tuple[float, float, float]:
        """Signed curvatures ``k_i = sign_i / radius`` (1/m) of the three parts."""
        s0, s1, s2 = segment_signs(self.shape)
        return s0 / self.radius, s1 / self.radius, s2 / self.radius

    def pose_at(self, s_m: float) -> Pose:
        """:func:`pose_at` of this path."""
        return pose_at(self, s_m)

    @property
    def end_pose(self) -> Pose:
        """Pose at the end (the record's ``end_pose``)."""
        return pose_at(self, self.length_m)

    def discretize(self, resolution_m: float) -> list[Pose]:
        """:func:`discretize` of this path."""
        return discretize(self, resolution_m)

    def to_record(self) -> dict[str, Any]:
        """The map-expansion JSON record."""
        return {
            "start_pose": list(self.start_pose),
            "end_pose": list(self.end_pose),
            "shape": self.shape,
            "radius": self.radius,
            "segment_length": list(self.segment_length),
        }


def _step(k: float, step: float) -> Pose:
    # devkit get_transformation_at_step with the Lie algebra element (1.0, 0.0, k)
    theta = k * step
    ctheta = math.cos(theta)
    stheta = math.sin(theta)
    if abs(k) < _STRAIGHT_CURVATURE:
        return 1.0 * step, 0.0 * step, theta
    new_x = (0.0 * (ctheta - 1.0) + 1.0 * stheta) / k
    new_y = (1.0 * (1.0 - ctheta) + 0.0 * stheta) / k
    return new_x, new_y, theta


def _compose(pose: Pose, t: Pose) -> Pose:
    # devkit apply_affine_transformation
    new_x = math.cos(pose[2]) * t[0] - math.sin(pose[2]) * t[1] + pose[0]
    new_y = math.sin(pose[2]) * t[0] + math.cos(pose[2]) * t[1] + pose[1]
    return new_x, new_y, principal_value(pose[2] + t[2])


def pose_at(path: ArclinePath, s_m: float) -> Pose:
    """The pose ``s_m`` metres along ``path`` (clamped to [0, length]), bit-equal to the devkit.

    Args:
        path: the arcline path.
        s_m: arc length from the path start, metres.

    Returns:
        ``(x, y, yaw)``.
    """
    pos = max(0.0, min(s_m, path.length_m))
    result = path.start_pose
    ks = path.curvatures()
    for i in range(3):
        length = path.segment_length[i]
        if pos <= length:
            return _compose(result, _step(ks[i], pos))
        result = _compose(result, _step(ks[i], length))
        pos -= length
    return result


def num_points(length_m: float, resolution_m: float) -> int:
    """Number of points the devkit's ``discretize`` puts on a path: ``ceil(L / res) + 1``, at least 2.

    Callers that discretize untrusted paths check this count against their limits first (the map readers use
    :class:`goalnet_data.limits.InputLimits`): ``[0, 1e7, 0]`` at 0.25 m is 4e7 points.

    Raises:
        ValueError: ``length_m / resolution_m`` is not finite.
    """
    ratio = length_m / resolution_m
    if not math.isfinite(ratio):
        raise ValueError(f"num_points: {length_m} m at {resolution_m} m resolution is not a finite point count")
    return int(max(math.ceil(ratio) + 1.5, 2))


def discretize(path: ArclinePath, resolution_m: float) -> list[Pose]:
    """Poses every ``h <= resolution_m`` metres along ``path``, both ends included, bit-equal to the devkit.

    ``n = ceil(L / resolution_m) + 1`` points (at least 2) at ``s_j = j * h``, ``h = L / (n - 1)``.

    Args:
        path: the arcline path.
        resolution_m: the largest spacing, metres, > 0.

    Returns:
        n poses ``(x, y, yaw)``.

    Raises:
        ValueError: ``resolution_m`` is not > 0.
    """
    if not resolution_m > 0:
        raise ValueError(f"discretize: resolution_m must be > 0, got {resolution_m}")
    path_length = path.length_m
    n = num_points(path_length, resolution_m)
    h = path_length / (n - 1)
    seg = path.segment_length
    cumulative = (seg[0], seg[0] + seg[1], path_length + h)
    ks = path.curvatures()
    anchor = path.start_pose
    g_i = 0
    g_s = 0.0
    out: list[Pose] = []
    for j in range(n):
        s = j * h
        if s > cumulative[g_i]:  # at most one part advance per sample, as in the devkit
            anchor = pose_at(path, s)
            g_s = s
            g_i += 1
        out.append(_compose(anchor, _step(ks[g_i], s - g_s)))
    return out


def discretize_lane(paths: Sequence[ArclinePath], resolution_m: float) -> NDArray[np.float64]:
    """The devkit's ``discretize_lane``: :func:`discretize` of each path, concatenated.

    Junction points are duplicated (the end of path i and the start of path i + 1 are both kept).

    Args:
        paths: the lane's arcline paths, in order.
        resolution_m: the largest spacing, metres.

    Returns:
        (N, 3) float64 poses ``(x, y, yaw)``; (0, 3) for no paths.
    """
    poses = [p for path in paths for p in discretize(path, resolution_m)]
    return np.array(poses, dtype=np.float64).reshape(-1, 3)


def lane_length(paths: Sequence[ArclinePath]) -> float:
    """Total arc length of a lane (sum of its paths' lengths), metres."""
    return float(sum(path.length_m for path in paths))


def sample_path(path: ArclinePath, s_m: ArrayLike) -> NDArray[np.float64]:
    """Poses at arc lengths ``s_m`` along ``path``, vectorized (equal to :func:`pose_at` to ~1e-12).

    Args:
        path: the arcline path.
        s_m: (S,) arc lengths, metres; clamped to [0, length].

    Returns:
        (S, 3) float64 poses ``(x, y, yaw)``, yaw in [-pi, pi).
    """
    s = np.clip(np.asarray(s_m, dtype=np.float64).reshape(-1), 0.0, path.length_m)
    ks = path.curvatures()
    starts = [path.start_pose]
    for i in range(2):
        starts.append(_compose(starts[-1], _step(ks[i], path.segment_length[i])))
    bounds = np.array([path.segment_length[0], path.segment_length[0] + path.segment_length[1]])
    part = np.searchsorted(bounds, s, side="left")  # s <= bound stays in the earlier part, as in pose_at
    base = np.concatenate([[0.0], bounds])[part]
    start = np.array(starts, dtype=np.float64)[part]
    k = np.array(ks, dtype=np.float64)[part]
    ds = s - base
    theta = k * ds
    straight = np.abs(k) < _STRAIGHT_CURVATURE
    safe_k = np.where(straight, 1.0, k)
    dx = np.where(straight, ds, np.sin(theta) / safe_k)
    dy = np.where(straight, 0.0, (1.0 - np.cos(theta)) / safe_k)
    c, sn = np.cos(start[:, 2]), np.sin(start[:, 2])
    out = np.empty((len(s), 3), dtype=np.float64)
    out[:, 0] = c * dx - sn * dy + start[:, 0]
    out[:, 1] = sn * dx + c * dy + start[:, 1]
    out[:, 2] = np.mod(start[:, 2] + theta + np.pi, 2 * np.pi) - np.pi
    return out


def sample_lane(paths: Sequence[ArclinePath], s_m: ArrayLike) -> NDArray[np.float64]:
    """Poses at arc lengths ``s_m`` along a lane made of several paths (exact arcline points).

    Arc length runs over the concatenated paths; a value on a junction belongs to the earlier path.
    Use this for exactly spaced points (e.g. goal paths at 1 m) instead of resampling a polyline.

    Args:
        paths: the lane's arcline paths, in order (at least one).
        s_m: (S,) arc lengths from the lane start, metres; clamped to [0, lane length].

    Returns:
        (S, 3) float64 poses.

    Raises:
        ValueError: ``paths`` is empty.
    """
    if not paths:
        raise ValueError("sample_lane: a lane needs at least one arcline path")
    s = np.asarray(s_m, dtype=np.float64).reshape(-1)
    ends = np.cumsum([p.length_m for p in paths])
    which = np.minimum(np.searchsorted(ends, s, side="left"), len(paths) - 1)
    starts = np.concatenate([[0.0], ends[:-1]])
    out = np.empty((len(s), 3), dtype=np.float64)
    for i, path in enumerate(paths):
        sel = which == i
        if sel.any():
            out[sel] = sample_path(path, s[sel] - starts[i])
    return out


def lane_centerline(paths: Sequence[ArclinePath], resolution_m: float) -> NDArray[np.float64]:
    """A lane centerline polyline: each path sampled like the devkit does, junction duplicates dropped.

    Each path gets ``ceil(L / resolution_m) + 1`` evenly spaced points (spacing ``h <= resolution_m``),
    evaluated with :func:`sample_path`; the first point of every path after the first is dropped (it
    repeats the previous path's end). For a chord of length ``h`` on an arc of radius ``R`` the polyline
    is at most the sagitta ``R (1 - cos(h / 2R)) <= h^2 / (8 R)`` from the arc and shorter by about
    ``h^3 / (24 R^2)`` per chord: at 0.25 m and R >= 8 m that is < 1 mm off the arc and < 3.3 mm of
    length lost over 80 m of such a curve (none on straights).

    Args:
        paths: the lane's arcline paths, in order.
        resolution_m: the largest spacing, metres, > 0.

    Returns:
        (K, 3) float64 poses ``(x, y, yaw)``; (0, 3) for no paths.

    Raises:
        ValueError: ``resolution_m`` is not > 0.
    """
    if not resolution_m > 0:
        raise ValueError(f"lane_centerline: resolution_m must be > 0, got {resolution_m}")
    parts: list[NDArray[np.float64]] = []
    for i, path in enumerate(paths):
        n = num_points(path.length_m, resolution_m)
        s = np.arange(n, dtype=np.float64) * (path.length_m / (n - 1))
        poses = sample_path(path, s)
        parts.append(poses[1:] if i else poses)
    if not parts:
        return np.zeros((0, 3), dtype=np.float64)
    return np.concatenate(parts)
