"""Source-side screening of agent tracks: agents with non-physical values are dropped and counted by reason.

A source calls :func:`screen_tracks` on the tracks it built, before the scene reaches feature computation. An agent
is dropped (all of its frames) for the first reason that applies, checked in this order over its valid frames:

- ``bad_quaternion``: the source flagged a rotation that is not a unit quaternion (zero, or norm far from 1);
- ``position_out_of_range``: ``|x|`` or ``|y|`` beyond :attr:`InputLimits.max_coordinate_m`;
- ``size_out_of_range``: a length or width outside ``(0, max_size_m]``;
- ``speed_out_of_range``: the distance between two consecutive observations over their time gap exceeds
  :attr:`InputLimits.max_speed_mps`.

Dropping the agent (not one frame) keeps histories and futures honest: a box that teleports 1e15 m once says
nothing trustworthy about its other frames. The ego is screened like any agent.
"""

from __future__ import annotations

import dataclasses

import numpy as np
from numpy.typing import ArrayLike, NDArray

from goalnet_data.limits import DEFAULT_LIMITS, InputLimits
from goalnet_data.scene.tracks import AgentTracks

REASONS = ("bad_quaternion", "position_out_of_range", "size_out_of_range", "speed_out_of_range")
"""Drop reasons, in the order they are checked."""


@dataclasses.dataclass(frozen=True)
class ScreenedTracks:
    """Tracks with the non-physical agents removed.

    Attributes:
        tracks: the kept agents, in their original order.
        kept: (A,) int64 indices of the kept agents in the input tracks.
        dropped: reason -> number of agents dropped for it (every reason of :data:`REASONS` present).
        dropped_ids: ids of the dropped agents.
    """

    tracks: AgentTracks
    kept: NDArray[np.int64]
    dropped: dict[str, int]
    dropped_ids: tuple[str, ...]

    def report(self) -> dict[str, object]:
        """JSON-ready counts for the ingest report."""
        return {"agents_dropped": dict(self.dropped), "dropped_agent_ids": list(self.dropped_ids[:20])}


def _quaternion_ok(q: NDArray[np.float64], tolerance: float) -> NDArray[np.bool_]:
    """(...,) whether (..., 4) quaternions are finite with a norm within ``tolerance`` of 1."""
    norm = np.sqrt(np.sum(np.square(q), axis=-1))
    out: NDArray[np.bool_] = np.isfinite(norm) & (np.abs(norm - 1.0) <= tolerance)
    return out


def quaternion_flags(
    q: NDArray[np.float64], agent: ArrayLike, num_agents: int, limits: InputLimits = DEFAULT_LIMITS
) -> NDArray[np.bool_]:
    """(A,) True for agents owning at least one bad quaternion among the (N, 4) ``q`` of observations ``agent``."""
    bad = ~_quaternion_ok(np.asarray(q, dtype=np.float64).reshape(-1, 4), limits.quaternion_norm_tolerance)
    out = np.zeros(num_agents, dtype=bool)
    out[np.asarray(agent, dtype=np.int64)[bad]] = True
    return out


def screen_tracks(
    tracks: AgentTracks,
    limits: InputLimits = DEFAULT_LIMITS,
    bad_quaternion: NDArray[np.bool_] | None = None,
) -> ScreenedTracks:
    """Drop the agents with non-physical values (see the module docstring).

    Args:
        tracks: the tracks a source built.
        limits: the bounds (positions, sizes, speeds).
        bad_quaternion: (A,) agents the source found a bad rotation quaternion for; None: none.

    Returns:
        :class:`ScreenedTracks`.
    """
    a = tracks.num_agents
    valid = tracks.valid
    reason = np.full(a, -1, dtype=np.int64)

    def mark(k: int, bad: NDArray[np.bool_] | np.bool_) -> None:
        reason[(reason < 0) & bad] = k

    if bad_quaternion is not None:
        mark(0, np.asarray(bad_quaternion, dtype=bool).reshape(a))
    far = (np.abs(tracks.x) > limits.max_coordinate_m) | (np.abs(tracks.y) > limits.max_coordinate_m)
    mark(1, (far & valid).any(axis=1))
    size_ok = (tracks.length > 0) & (tracks.length <= limits.max_size_m)
    size_ok &= (tracks.width > 0) & (tracks.width <= limits.max_size_m)
    mark(2, (~size_ok & valid).any(axis=1))
    mark(3, _too_fast(tracks, limits.max_speed_mps))
    kept = np.flatnonzero(reason < 0).astype(np.int64)
    counts = {name: int((reason == k).sum()) for k, name in enumerate(REASONS)}
    dropped_ids = tuple(tracks.ids[reason >= 0].tolist())
    if len(kept) == a:
        return ScreenedTracks(tracks, kept, counts, ())
    sub = AgentTracks(
        ids=tracks.ids[kept],
        category=tracks.category[kept],
        timestamps_us=tracks.timestamps_us,
        x=tracks.x[kept],
        y=tracks.y[kept],
        yaw=tracks.yaw[kept],
        length=tracks.length[kept],
        width=tracks.width[kept],
        valid=tracks.valid[kept],
        parked=tracks.parked[kept],
        is_ego=tracks.is_ego[kept],
    )
    return ScreenedTracks(sub, kept, counts, dropped_ids)


def _too_fast(tracks: AgentTracks, max_speed_mps: float) -> NDArray[np.bool_]:
    """(A,) agents whose speed between consecutive valid observations exceeds ``max_speed_mps``."""
    a, t = tracks.valid.shape
    out = np.zeros(a, dtype=bool)
    if t < 2 or a == 0:
        return out
    ts = tracks.timestamps_us.astype(np.float64) * 1e-6
    frame = np.broadcast_to(np.arange(t), (a, t))
    # index of the last valid frame at or before each frame (-1 before the first)
    last = np.maximum.accumulate(np.where(tracks.valid, frame, -1), axis=1)
    prev = np.concatenate([np.full((a, 1), -1), last[:, :-1]], axis=1)
    pair = tracks.valid & (prev >= 0)
    ai, fi = np.nonzero(pair)
    pi = prev[ai, fi]
    dist = np.hypot(tracks.x[ai, fi] - tracks.x[ai, pi], tracks.y[ai, fi] - tracks.y[ai, pi])
    fast = dist > max_speed_mps * (ts[fi] - ts[pi])
    out[ai[fast]] = True
    return out
