"""Arcline paths (nuScenes map expansion ``arcline_path_3``): Dubins-style curves made of three parts.

An arcline path starts at a pose ``(x, y, yaw)`` and runs through three constant-curvature parts whose turn
directions are given by ``shape`` (``L`` = left / counter-clockwise, ``R`` = right, ``S`` = straight) and
whose lengths are ``segment_length``; all curved parts share ``radius``. The evaluation below repeats the
arithmetic of nuscenes-devkit 1.2.0 (``arcline_path_utils``) operation for operation, in pure Python
``math``, so that a centerline discretized here is bit-equal to ``NuScenesMap.discretize_lanes``.

Lanes are built from *pieces*: one constant-curvature part each (a straight, a left arc or a right arc),
exported as one arcline path per piece. Pieces can be offset sideways (parallel lanes of a road) and
reversed (the opposite direction) exactly, which a three-part Dubins path with a single radius cannot.
"""

from __future__ import annotations

import dataclasses
import math
from collections.abc import Sequence
from typing import Any

import numpy as np
from numpy.typing import NDArray

Pose = tuple[float, float, float]
"""``(x_m, y_m, yaw_rad)`` in the world frame."""

STRAIGHT_RADIUS_M = 999.999
"""Radius nuScenes writes for straight lanes (the curved parts then have zero length)."""

SHAPES = ("LSL", "LSR", "RSL", "RSR", "LRL", "RLR")


def principal_value(angle_rad: float) -> float:
    """Wrap an angle to [-pi, pi) exactly as the devkit does."""
    interval_min = -math.pi
    two_pi = 2 * math.pi
    return (angle_rad - interval_min) % two_pi + interval_min


def segment_signs(shape: str) -> tuple[int, int, int]:
    """Curvature signs (+1 left, -1 right, 0 straight) of the three parts of ``shape``."""
    s0 = 1 if shape in ("LRL", "LSL", "LSR") else -1
    s1 = 1 if shape == "RLR" else (-1 if shape == "LRL" else 0)
    s2 = 1 if shape in ("LRL", "LSL", "RSL") else -1
    return s0, s1, s2


def _step(k: float, step: float) -> Pose:
    # devkit get_transformation_at_step with the Lie algebra element (1, 0, k)
    theta = k * step
    ctheta = math.cos(theta)
    stheta = math.sin(theta)
    if abs(k) < 1e-6:
        return 1.0 * step, 0.0 * step, theta
    new_x = (0.0 * (ctheta - 1.0) + 1.0 * stheta) / k
    new_y = (1.0 * (1.0 - ctheta) + 0.0 * stheta) / k
    return new_x, new_y, theta


def _compose(pose: Pose, t: Pose) -> Pose:
    new_x = math.cos(pose[2]) * t[0] - math.sin(pose[2]) * t[1] + pose[0]
    new_y = math.sin(pose[2]) * t[0] + math.cos(pose[2]) * t[1] + pose[1]
    return new_x, new_y, principal_value(pose[2] + t[2])


@dataclasses.dataclass(frozen=True)
class ArclinePath:
    """One ``arcline_path_3`` record.

    Attributes:
        start_pose: ``(x, y, yaw)`` at the start.
        shape: one of :data:`SHAPES`.
        radius: radius of the curved parts, metres, > 0.
        segment_length: lengths of the three parts, metres, each >= 0, sum > 0.
    """

    start_pose: Pose
    shape: str
    radius: float
    segment_length: tuple[float, float, float]

    def __post_init__(self) -> None:
        """Check the record."""
        if self.shape not in SHAPES:
            raise ValueError(f"ArclinePath: shape must be one of {SHAPES}, got {self.shape!r}")
        if not self.radius > 0:
            raise ValueError(f"ArclinePath: radius must be > 0, got {self.radius}")
        seg = tuple(float(s) for s in self.segment_length)
        if len(seg) != 3 or min(seg) < 0 or not sum(seg) > 0:
            raise ValueError(f"ArclinePath: segment_length must be 3 lengths >= 0 with a positive sum, got {seg}")
        pose = tuple(float(v) for v in self.start_pose)
        if len(pose) != 3 or not all(math.isfinite(v) for v in pose):
            raise ValueError(f"ArclinePath: start_pose must be 3 finite numbers, got {self.start_pose}")
        object.__setattr__(self, "segment_length", seg)
        object.__setattr__(self, "start_pose", pose)
        object.__setattr__(self, "radius", float(self.radius))

    @property
    def length_m(self) -> float:
        """Total length (the devkit's ``sum(segment_length)``)."""
        return sum(self.segment_length)

    def pose_at(self, s_m: float) -> Pose:
        """Pose at arc length ``s_m`` (clamped to the path), as devkit ``pose_at_length``."""
        pos = max(0.0, min(s_m, self.length_m))
        result = self.start_pose
        signs = segment_signs(self.shape)
        for i in range(3):
            length = self.segment_length[i]
            k = signs[i] / self.radius
            if pos <= length:
                return _compose(result, _step(k, pos))
            result = _compose(result, _step(k, length))
            pos -= length
        return result

    @property
    def end_pose(self) -> Pose:
        """Pose at the end."""
        return self.pose_at(self.length_m)

    def discretize(self, resolution_m: float) -> list[Pose]:
        """Poses every ``<= resolution_m`` metres including both ends, exactly as devkit ``discretize``."""
        path_length = self.length_m
        n_points = int(max(math.ceil(path_length / resolution_m) + 1.5, 2))
        h = path_length / (n_points - 1)
        seg = self.segment_length
        cumulative = [seg[0], seg[0] + seg[1], path_length + h]
        signs = segment_signs(self.shape)
        ks = [signs[0] / self.radius, signs[1] / self.radius, signs[2] / self.radius]
        anchor = self.start_pose
        g_i = 0
        g_s = 0.0
        out: list[Pose] = []
        for step in range(n_points):
            s = step * h
            if s > cumulative[g_i]:
                anchor = self.pose_at(s)
                g_s = s
                g_i += 1
            out.append(_compose(anchor, _step(ks[g_i], s - g_s)))
        return out

    def to_record(self) -> dict[str, Any]:
        """The map-expansion JSON record."""
        return {
            "start_pose": list(self.start_pose),
            "end_pose": list(self.end_pose),
            "shape": self.shape,
            "radius": self.radius,
            "segment_length": list(self.segment_length),
        }


def discretize_lane(paths: Sequence[ArclinePath], resolution_m: float) -> list[Pose]:
    """Concatenated discretization of a lane's paths (junction poses duplicated), as devkit ``discretize_lane``."""
    out: list[Pose] = []
    for p in paths:
        out.extend(p.discretize(resolution_m))
    return out


@dataclasses.dataclass(frozen=True)
class Piece:
    """A constant-curvature part of a lane: straight (``turn`` 0), left arc (+1) or right arc (-1).

    Attributes:
        start_pose: ``(x, y, yaw)`` at the start.
        turn: +1 left, -1 right, 0 straight.
        radius_m: arc radius (ignored for straights).
        length_m: arc length, > 0.
    """

    start_pose: Pose
    turn: int
    radius_m: float
    length_m: float

    def to_arcline(self) -> ArclinePath:
        """The equivalent one-part arcline path."""
        if self.turn == 0:
            return ArclinePath(self.start_pose, "LSR", STRAIGHT_RADIUS_M, (0.0, self.length_m, 0.0))
        shape = "LSL" if self.turn > 0 else "RSR"
        return ArclinePath(self.start_pose, shape, self.radius_m, (self.length_m, 0.0, 0.0))

    @property
    def end_pose(self) -> Pose:
        """Pose at the end."""
        return self.to_arcline().end_pose

    def offset(self, left_m: float) -> Piece:
        """The parallel piece ``left_m`` metres to the left (negative: to the right)."""
        x, y, yaw = self.start_pose
        start = (x - left_m * math.sin(yaw), y + left_m * math.cos(yaw), yaw)
        if self.turn == 0:
            return Piece(start, 0, self.radius_m, self.length_m)
        radius = self.radius_m - self.turn * left_m
        if not radius > 0.5:
            raise ValueError(f"Piece.offset: offset {left_m} m collapses a radius {self.radius_m} m arc")
        return Piece(start, self.turn, radius, self.length_m * radius / self.radius_m)

    def reversed(self) -> Piece:
        """The same curve driven the other way."""
        x, y, yaw = self.end_pose
        return Piece((x, y, principal_value(yaw + math.pi)), -self.turn, self.radius_m, self.length_m)


def pieces_from_arcline(path: ArclinePath) -> list[Piece]:
    """Split a three-part path into its non-empty constant-curvature pieces."""
    out: list[Piece] = []
    pose = path.start_pose
    for sign, length in zip(segment_signs(path.shape), path.segment_length, strict=True):
        if length <= 1e-9:
            continue
        p = Piece(pose, sign, path.radius, length)
        out.append(p)
        pose = p.end_pose
    return out


def straight(start: Pose, length_m: float) -> Piece:
    """A straight piece."""
    return Piece(start, 0, STRAIGHT_RADIUS_M, length_m)


def chain(start: Pose, parts: Sequence[tuple[int, float, float]]) -> list[Piece]:
    """Pieces ``(turn, radius_m, length_m)`` laid end to end from ``start``."""
    out: list[Piece] = []
    pose = start
    for turn, radius, length in parts:
        p = Piece(pose, turn, radius, length)
        out.append(p)
        pose = p.end_pose
    return out


def _mod2pi(a: float) -> float:
    return a - 2.0 * math.pi * math.floor(a / (2.0 * math.pi))


def _dubins_words(alpha: float, beta: float, d: float) -> dict[str, tuple[float, float, float]]:
    sa, sb, ca, cb = math.sin(alpha), math.sin(beta), math.cos(alpha), math.cos(beta)
    cab = math.cos(alpha - beta)
    out: dict[str, tuple[float, float, float]] = {}
    p2 = 2 + d * d - 2 * cab + 2 * d * (sa - sb)
    if p2 >= -1e-9:
        tmp = math.atan2(cb - ca, d + sa - sb)
        out["LSL"] = (_mod2pi(-alpha + tmp), math.sqrt(max(p2, 0.0)), _mod2pi(beta - tmp))
    p2 = 2 + d * d - 2 * cab + 2 * d * (sb - sa)
    if p2 >= -1e-9:
        tmp = math.atan2(ca - cb, d - sa + sb)
        out["RSR"] = (_mod2pi(alpha - tmp), math.sqrt(max(p2, 0.0)), _mod2pi(-beta + tmp))
    p2 = -2 + d * d + 2 * cab + 2 * d * (sa + sb)
    if p2 >= -1e-9:
        p = math.sqrt(max(p2, 0.0))
        tmp = math.atan2(-ca - cb, d + sa + sb) - math.atan2(-2.0, p)
        out["LSR"] = (_mod2pi(-alpha + tmp), p, _mod2pi(-_mod2pi(beta) + tmp))
    p2 = d * d - 2 + 2 * cab - 2 * d * (sa + sb)
    if p2 >= -1e-9:
        p = math.sqrt(max(p2, 0.0))
        tmp = math.atan2(ca + cb, d - sa - sb) - math.atan2(2.0, p)
        out["RSL"] = (_mod2pi(alpha - tmp), p, _mod2pi(beta - tmp))
    tmp = (6.0 - d * d + 2 * cab + 2 * d * (sa - sb)) / 8.0
    if abs(tmp) <= 1:
        p = _mod2pi(2 * math.pi - math.acos(tmp))
        t = _mod2pi(alpha - math.atan2(ca - cb, d - sa + sb) + p / 2.0)
        out["RLR"] = (t, p, _mod2pi(alpha - beta - t + p))
    tmp = (6.0 - d * d + 2 * cab + 2 * d * (sb - sa)) / 8.0
    if abs(tmp) <= 1:
        p = _mod2pi(2 * math.pi - math.acos(tmp))
        t = _mod2pi(-alpha - math.atan2(ca - cb, d + sa - sb) + p / 2.0)
        out["LRL"] = (t, p, _mod2pi(_mod2pi(beta) - alpha - t + p))
    return out


def dubins(start: Pose, end: Pose, radius_m: float, tolerance_m: float = 1e-6) -> ArclinePath | None:
    """The shortest Dubins path from ``start`` to ``end`` with turning radius ``radius_m``.

    Returns:
        The path as one arcline record, or None when no word reaches ``end`` within ``tolerance_m``.
        A path that is straight (both arcs shorter than a nanometre) is written as a straight record.
    """
    dx, dy = end[0] - start[0], end[1] - start[1]
    dist = math.hypot(dx, dy)
    phi = math.atan2(dy, dx)
    d = dist / radius_m
    alpha, beta = _mod2pi(start[2] - phi), _mod2pi(end[2] - phi)
    best: ArclinePath | None = None
    for word, (t, p, q) in sorted(_dubins_words(alpha, beta, d).items()):
        # numerical noise can turn a zero-length arc into a full circle
        t = 0.0 if t > 2 * math.pi - 1e-9 else t
        q = 0.0 if q > 2 * math.pi - 1e-9 else q
        if word[1] == "S" and t * radius_m < 1e-9 and q * radius_m < 1e-9:
            if p * radius_m <= 0:
                continue
            cand = ArclinePath(start, "LSR", STRAIGHT_RADIUS_M, (0.0, p * radius_m, 0.0))
        else:
            seg = (t * radius_m, p * radius_m, q * radius_m)
            if sum(seg) <= 0:
                continue
            cand = ArclinePath(start, word, radius_m, seg)
        e = cand.end_pose
        if math.hypot(e[0] - end[0], e[1] - end[1]) > tolerance_m:
            continue
        if abs(principal_value(e[2] - end[2])) > 1e-6:
            continue
        if best is None or cand.length_m < best.length_m - 1e-12:
            best = cand
    return best


CONNECTOR_RADII_M = (60.0, 40.0, 30.0, 24.0, 19.0, 15.0, 12.0, 10.0, 8.5, 7.0, 6.0, 5.0, 4.2)


def turning_rad(path: ArclinePath) -> float:
    """Total absolute heading change along ``path``."""
    if path.radius == STRAIGHT_RADIUS_M and path.shape == "LSR" and path.segment_length[0] == 0.0:
        return path.segment_length[2] / path.radius
    signs = segment_signs(path.shape)
    return sum(seg / path.radius for sign, seg in zip(signs, path.segment_length, strict=True) if sign != 0)


def connect(start: Pose, end: Pose, radii_m: Sequence[float] = CONNECTOR_RADII_M) -> ArclinePath:
    """A smooth connector from ``start`` to ``end``: a Dubins path with the largest radius that does not loop.

    A radius qualifies when its shortest path turns (in total) at most 0.15 rad + 70 % of the least
    necessary extra turning more than the least-turning candidate and is at most 1.6 x the chord (+ 2 m); the
    largest qualifying radius wins, so a turn between perpendicular lanes becomes a single arc where it fits
    and an S-bend stays gentle.

    Raises:
        ValueError: no radius connects the poses.
    """
    cands = [(r, p) for r in radii_m if (p := dubins(start, end, r)) is not None]
    if not cands:
        raise ValueError(f"connect: no Dubins path from {start} to {end}")
    need = abs(principal_value(end[2] - start[2]))
    t_min = min(turning_rad(p) for _, p in cands)
    chord = math.hypot(end[0] - start[0], end[1] - start[1])
    limit = t_min + 0.15 + 0.7 * max(t_min - need, 0.0)
    ok = [(r, p) for r, p in cands if turning_rad(p) <= limit + 1e-9 and p.length_m <= 1.6 * chord + 2.0]
    if not ok:
        ok = [min(cands, key=lambda rp: turning_rad(rp[1]))]
    best = max(ok, key=lambda rp: rp[0])[1]
    if turning_rad(best) > need + 1.2 and min(radii_m) > 2.0:
        # a loop: the poses are too close for these radii; accept a tighter turn instead
        tight = connect(start, end, (3.5, 3.0, 2.5, 2.0))
        if turning_rad(tight) < turning_rad(best):
            return tight
    return best


def poses_array(poses: Sequence[Pose]) -> NDArray[np.float64]:
    """(N, 3) float64 array of poses."""
    return np.asarray(poses, dtype=np.float64).reshape(-1, 3)
