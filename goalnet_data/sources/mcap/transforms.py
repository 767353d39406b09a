"""Frames through ``/tf``: poses of entities in other frames than ``map``, and the ego pose.

Quaternions here are in Foxglove order ``[x, y, z, w]`` (the contract's wire order); yaw is counter-clockwise
from +x, wrapped to [-pi, pi).

A frame's pose in the world at time t is found by walking from the frame to its parent, and so on up to
``map`` (at most :data:`MAX_DEPTH` links). Each link ``parent_from_child`` at time t is:

- the link's only sample, when it has one (a static transform);
- else interpolated between the samples bracketing t when they are at most ``max_gap_ns`` apart:
  translation linearly, rotation by normalised linear interpolation (on the shorter arc);
- else the nearest sample when it is within ``match_tolerance_ns`` of t (just outside the recorded range);
- else unresolved (never extrapolated further).

A child listed under several parents uses the parent of most samples.
"""

from __future__ import annotations

import dataclasses

import numpy as np
from numpy.typing import NDArray

from goalnet_data.sources.mcap.collect import Transforms

Array = NDArray[np.float64]

MAX_DEPTH = 16
"""Longest chain of frames followed to the world frame."""


def yaw_from_quaternion(q: Array) -> Array:
    """Heading of rotations ``q`` (..., 4) [x, y, z, w] (need not be normalised): (...) rad in [-pi, pi)."""
    x, y, z, w = q[..., 0], q[..., 1], q[..., 2], q[..., 3]
    yaw = np.arctan2(2.0 * (w * z + x * y), 1.0 - 2.0 * (y * y + z * z))
    return _wrap(yaw)


def _wrap(a: Array) -> Array:
    out: Array = (a + np.pi) % (2.0 * np.pi) - np.pi
    return out


def normalize_quaternion(q: Array) -> Array:
    """(..., 4) unit quaternions; all-zero quaternions (unset fields) become the identity."""
    n = np.linalg.norm(q, axis=-1, keepdims=True)
    ident = np.zeros_like(q)
    ident[..., 3] = 1.0
    out: Array = np.where(n > 1e-12, q / np.where(n > 1e-12, n, 1.0), ident)
    return out


def quaternion_multiply(a: Array, b: Array) -> Array:
    """Hamilton product ``a * b`` of (..., 4) [x, y, z, w] quaternions (rotation b first, then a)."""
    ax, ay, az, aw = np.moveaxis(a, -1, 0)
    bx, by, bz, bw = np.moveaxis(b, -1, 0)
    return np.stack(
        [
            aw * bx + ax * bw + ay * bz - az * by,
            aw * by - ax * bz + ay * bw + az * bx,
            aw * bz + ax * by - ay * bx + az * bw,
            aw * bw - ax * bx - ay * by - az * bz,
        ],
        axis=-1,
    )


def rotate(q: Array, v: Array) -> Array:
    """Rotate vectors ``v`` (..., 3) by unit quaternions ``q`` (..., 4)."""
    u = q[..., :3]
    w = q[..., 3:4]
    t = 2.0 * np.cross(u, v)
    out: Array = v + w * t + np.cross(u, t)
    return out


@dataclasses.dataclass(frozen=True)
class _Link:
    parent: str
    time_ns: NDArray[np.int64]  # (S,) ascending
    translation: Array  # (S, 3)
    rotation: Array  # (S, 4), unit, sign-continuous


@dataclasses.dataclass(frozen=True)
class FramePoses:
    """World poses of one frame at N times.

    Attributes:
        valid: (N,) bool, the frame could be resolved at that time.
        translation: (N, 3) float64 ``world_from_frame`` translation (zeros where invalid).
        rotation: (N, 4) float64 ``world_from_frame`` rotation [x, y, z, w] (identity where invalid).
    """

    valid: NDArray[np.bool_]
    translation: Array
    rotation: Array


class FrameTree:
    """The ``/tf`` links of a log, for resolving frames to the world frame (see the module docstring)."""

    def __init__(self, transforms: Transforms, world_frame: str, match_tolerance_ns: int, max_gap_ns: int) -> None:
        """Index ``transforms`` by child frame."""
        self.world_frame = world_frame
        self.match_tolerance_ns = int(match_tolerance_ns)
        self.max_gap_ns = int(max_gap_ns)
        self.links: dict[str, _Link] = {}
        names = transforms.frame_ids
        for c in np.unique(transforms.child):
            rows = np.flatnonzero(transforms.child == c)
            parents, counts = np.unique(transforms.parent[rows], return_counts=True)
            parent = int(parents[np.argmax(counts)])
            rows = rows[transforms.parent[rows] == parent]
            order = np.argsort(transforms.time_ns[rows], kind="stable")
            rows = rows[order]
            t = transforms.time_ns[rows]
            keep = np.ones(len(rows), dtype=bool)
            keep[1:] = np.diff(t) > 0  # one sample per time (the first)
            rows, t = rows[keep], t[keep]
            rot = normalize_quaternion(transforms.rotation[rows])
            # make consecutive quaternions lie in one hemisphere, so interpolation takes the shorter arc
            if len(rot) > 1:
                dots = np.einsum("ij,ij->i", rot[1:], rot[:-1])
                sign = np.concatenate([[1.0], np.cumprod(np.where(dots < 0, -1.0, 1.0))])
                rot = rot * sign[:, None]
            self.links[names[int(c)]] = _Link(names[parent], t, transforms.translation[rows], rot)

    def has_frame(self, frame_id: str) -> bool:
        """Whether ``frame_id`` is the world frame or has a link toward it."""
        return frame_id == self.world_frame or frame_id in self.links

    def _link_at(self, link: _Link, times_ns: NDArray[np.int64]) -> FramePoses:
        n = len(times_ns)
        s = len(link.time_ns)
        if s == 1:
            return FramePoses(
                np.ones(n, dtype=bool), np.repeat(link.translation, n, axis=0), np.repeat(link.rotation, n, axis=0)
            )
        ts = link.time_ns
        hi = np.clip(np.searchsorted(ts, times_ns, side="left"), 1, s - 1)
        lo = hi - 1
        err_lo = np.abs(times_ns - ts[lo])
        err_hi = np.abs(ts[hi] - times_ns)
        near = np.where(err_lo <= err_hi, lo, hi)
        exact = np.minimum(err_lo, err_hi) <= self.match_tolerance_ns
        inside = (ts[lo] <= times_ns) & (times_ns <= ts[hi]) & (ts[hi] - ts[lo] <= self.max_gap_ns)
        frac = np.clip((times_ns - ts[lo]) / np.maximum(ts[hi] - ts[lo], 1), 0.0, 1.0)[:, None]
        lerp_tr = (1 - frac) * link.translation[lo] + frac * link.translation[hi]
        lerp_rot = (1 - frac) * link.rotation[lo] + frac * link.rotation[hi]
        tr = np.where(inside[:, None], lerp_tr, link.translation[near])
        rot = np.where(inside[:, None], lerp_rot, link.rotation[near])
        valid = exact | inside
        return FramePoses(
            valid, np.where(valid[:, None], tr, 0.0), normalize_quaternion(np.where(valid[:, None], rot, 0.0))
        )

    def world_from(self, frame_id: str, times_ns: NDArray[np.int64]) -> FramePoses:
        """``world_from_frame`` of ``frame_id`` at ``times_ns`` (N,)."""
        times = np.asarray(times_ns, dtype=np.int64).reshape(-1)
        n = len(times)
        valid = np.ones(n, dtype=bool)
        tr = np.zeros((n, 3))
        rot = np.zeros((n, 4))
        rot[:, 3] = 1.0
        frame = frame_id
        for _ in range(MAX_DEPTH):
            if frame == self.world_frame:
                return FramePoses(valid, tr, rot)
            link = self.links.get(frame)
            if link is None:
                break
            step = self._link_at(link, times)
            # world_from_child = parent_from_child composed after what is accumulated (child_from_frame)
            tr = step.translation + rotate(step.rotation, tr)
            rot = normalize_quaternion(quaternion_multiply(step.rotation, rot))
            valid &= step.valid
            frame = link.parent
        return FramePoses(np.zeros(n, dtype=bool), np.zeros((n, 3)), rot)


def to_world(
    tree: FrameTree, frame_id: str, times_ns: NDArray[np.int64], pose: Array
) -> tuple[Array, Array, NDArray[np.bool_]]:
    """Poses (N, 7) [x, y, z, qx, qy, qz, qw] in ``frame_id`` at ``times_ns`` -> world xy (N, 2), yaw (N,), ok (N,)."""
    q = normalize_quaternion(pose[:, 3:])
    if frame_id == tree.world_frame:
        return pose[:, :2].copy(), yaw_from_quaternion(q), np.ones(len(pose), dtype=bool)
    wf = tree.world_from(frame_id, times_ns)
    xyz = wf.translation + rotate(wf.rotation, pose[:, :3])
    yaw = yaw_from_quaternion(quaternion_multiply(wf.rotation, q))
    return xyz[:, :2], yaw, wf.valid
