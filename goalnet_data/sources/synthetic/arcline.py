"""Building lanes from arcline paths: constant-curvature pieces and Dubins connectors.

The arcline record itself and its devkit-exact evaluation live in :mod:`goalnet_data.geometry.arcline`
(shared with the nuScenes map reader), so that a centerline discretized here is bit-equal to
``NuScenesMap.discretize_lanes``.

Lanes are built from *pieces*: one constant-curvature part each (a straight, a left arc or a right arc),
exported as one arcline path per piece. Pieces can be offset sideways (parallel lanes of a road) and
reversed (the opposite direction) exactly, which a three-part Dubins path with a single radius cannot.
"""

from __future__ import annotations

import dataclasses
import math
from collections.abc import Sequence

import numpy as np
from numpy.typing import NDArray

from goalnet_data.geometry.arcline import (
    STRAIGHT_RADIUS_M,
    ArclinePath,
    Pose,
    principal_value,
    segment_signs,
)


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
