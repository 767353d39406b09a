"""Training-time augmentation: annotated-track noise on clean synthetic rows, and BEV variation (:func:`bev_augment`).

Not in the paper. Synthetic tracks are exact, so the finite-difference velocity and acceleration a row carries
(``goalnet_data.kinematics``: backward differences over 0.5 s at 2 Hz) are the simulator's true state, and a
model trained on them learns to trust the acceleration and the kinematic rollout it drives (Sec. 3.3:
``s0 + v0 t + a0 t^2 / 2``). On annotated boxes the same estimator differences position noise twice: with
independent noise of standard deviation sigma on each box, the acceleration's noise has sigma * sqrt(6) / 0.25 s^2
(about 2 m/s^2 at sigma = 0.2 m), and the transfer diagnosis (``results/realism/transfer.md``) found GoalNet's
loss to constant velocity on real nuScenes-mini concentrated on the rows with the largest estimated acceleration.

:func:`observation_noise` adds that noise to a training batch consistently: every *past* history point (the
current position stays the actor-frame origin, so the future, the goal paths and their targets are unchanged)
moves by independent N(0, sigma^2) per axis, and every quantity the pipeline derives from those points is updated
with the same estimator: the velocity ``v = (p_0 - p_-1) / dt`` (where the row has one), the acceleration
``a = (v_0 - v_-1) / dt`` (where it has one), the speed, the kinematic rollout in the actor frame, and the
rollout in each goal path's frame (re-projected with the paper's operator, ends extended, as the pipeline does).
"""

from __future__ import annotations

import dataclasses
import math

import cv2
import numpy as np
import torch
import torch.nn.functional as F

from goalnet_data.geometry.frenet import path_from_world_rows
from goalnet_model.batch import Batch
from goalnet_model.config import BevChannel

DT_S = 0.5
"""History and future step (2 Hz)."""


def observation_noise(
    batch: Batch,
    sigma_m: float,
    generator: torch.Generator,
    acceleration_fit_s: float | None = None,
    window_s: float = DT_S,
) -> Batch:
    """A copy of ``batch`` whose past history carries N(0, sigma_m^2) position noise and derived states follow.

    The acceleration follows the estimator the shards were built with (their pipeline's
    ``KinematicsConfig``): the second backward difference, or with ``acceleration_fit_s`` set, ``2 c`` of the
    least-squares fit ``p ~ a + b t + c t^2`` through the valid history points of the fit's window (the
    pipeline's rule: t - F - w / 2 <= t' <= t, at least 4 points, the earliest at most t - F + w / 2). The fit
    is linear in the points, so its change is the fit of the noise. This is the pipeline's estimate exactly when
    the track's frames are the history's points (2 Hz sources such as nuScenes); a row whose history cannot
    carry the fit keeps its acceleration.

    Args:
        batch: a CPU training batch (actor frame).
        sigma_m: per-axis standard deviation of the position noise, metres (0 returns ``batch`` itself).
        generator: the random source (seeded by the caller, so a run is deterministic).
        acceleration_fit_s: the shards' ``KinematicsConfig.acceleration_fit_s`` (None: backward differences).
        window_s: the shards' ``KinematicsConfig.window_s`` (the fit window's margin).

    Returns:
        The augmented batch (new tensors for the changed fields; the others are shared).
    """
    if sigma_m <= 0:
        return batch
    b, h = batch.history_valid.shape
    valid = batch.history_valid
    eps = torch.randn((b, h, 2), generator=generator, dtype=batch.history_xy.dtype) * sigma_m
    eps[:, -1] = 0.0  # the current position is the frame's origin
    eps = torch.where(valid[..., None], eps, torch.zeros_like(eps))
    history = batch.history_xy + eps
    vel_ok = batch.state[:, 8] > 0.5
    acc_ok = batch.state[:, 9] > 0.5
    e1, e2 = eps[:, -2], eps[:, -3]  # the points the backward differences use
    dv = torch.where(vel_ok[:, None], -e1 / DT_S, torch.zeros_like(e1))  # v' = v - e1 / dt
    if acceleration_fit_s is None:  # a' = a + (e2 - 2 e1) / dt^2
        da = torch.where(acc_ok[:, None], (e2 - 2.0 * e1) / DT_S**2, torch.zeros_like(e1))
    else:
        fitted = _fitted_change(eps, valid, acceleration_fit_s, window_s)
        da = torch.where(acc_ok[:, None], fitted, torch.zeros_like(e1))
    return with_state_change(batch, history, dv, da)


def _fitted_change(eps: torch.Tensor, valid: torch.Tensor, fit_s: float, window_s: float) -> torch.Tensor:
    """(B, 2) ``2 c`` of the least-squares quadratic through the noise ``eps`` (B, H, 2) of the fit's points."""
    h = valid.shape[1]
    tau = (torch.arange(h, dtype=torch.float64) - (h - 1)) * DT_S  # history times relative to now, s
    used = valid & (tau >= -(fit_s + window_s / 2.0) - 1e-9)[None, :]
    earliest = torch.where(used, tau[None, :], torch.full_like(tau, math.inf)[None, :]).amin(dim=1)
    ok = (used.sum(dim=1) >= 4) & (earliest <= -fit_s + window_s / 2.0 + 1e-9)
    x = torch.stack([torch.ones_like(tau), tau, tau * tau], dim=-1)  # (H, 3)
    w = used.to(torch.float64)
    xtwx = torch.einsum("hi,bh,hj->bij", x, w, x)
    xtwx[~ok] = torch.eye(3, dtype=torch.float64)  # rows without a fit: any solvable system, result dropped
    coef = torch.linalg.solve(xtwx, torch.einsum("hi,bh,bhk->bik", x, w, eps.to(torch.float64)))  # (B, 3, 2)
    return torch.where(ok[:, None], 2.0 * coef[:, 2], torch.zeros_like(coef[:, 2])).to(eps.dtype)


def acceleration_noise(batch: Batch, sigma_mps2: float, generator: torch.Generator) -> Batch:
    """A copy of ``batch`` whose acceleration (where the row has one) carries N(0, sigma_mps2^2) per axis.

    The kinematic rollouts (actor frame and every goal path's frame) follow; positions, velocity and speed do
    not change. This is the part of an annotated track's state estimate that does not predict its future: on
    real nuScenes-mini the finite-difference acceleration's slope against the mean acceleration realised over
    the next 2 s is -0.05 (synthetic grid: 0.74; ``results/realism/transfer.md``), so a model should learn to
    shrink it, which additive noise on the training input teaches (the least-squares slope it can learn is
    var(a) / (var(a) + sigma^2)).
    """
    if sigma_mps2 <= 0:
        return batch
    acc_ok = batch.state[:, 9] > 0.5
    noise = torch.randn((len(batch), 2), generator=generator, dtype=batch.state.dtype) * sigma_mps2
    da = torch.where(acc_ok[:, None], noise, torch.zeros_like(noise))
    return with_state_change(batch, batch.history_xy, torch.zeros_like(da), da)


def without_acceleration(batch: Batch) -> Batch:
    """A copy of ``batch`` with the acceleration set to 0 and the rollouts recomputed (a diagnosis ablation)."""
    da = -batch.state[:, 2:4]
    return with_state_change(batch, batch.history_xy, torch.zeros_like(da), da)


def with_state_change(batch: Batch, history: torch.Tensor, dv: torch.Tensor, da: torch.Tensor) -> Batch:
    """``batch`` with a new history and velocity / acceleration changes (B, 2) in the actor frame.

    The speed, the actor-frame kinematic rollout and the rollout in each goal path's frame follow.
    """
    state = batch.state.clone()
    state[:, 0:2] += dv
    state[:, 2:4] += da
    changed = (dv != 0).any(-1)  # rows whose velocity moved keep |v| as their speed; the others their stored one
    speed = torch.where(changed, torch.linalg.vector_norm(state[:, 0:2], dim=-1), batch.speed_mps)
    state[:, 4] = torch.where(changed, speed, batch.state[:, 4])
    t = torch.arange(1, batch.rollout_xy.shape[1] + 1, dtype=dv.dtype)[None, :, None] * DT_S  # (1, T, 1)
    rollout = batch.rollout_xy + dv[:, None] * t + 0.5 * da[:, None] * t**2  # (B, T, 2)
    goal_rollouts = batch.goal_rollouts_ac.clone()
    mask = batch.goal_mask.numpy()
    rows, goals = np.nonzero(mask)
    if len(rows):
        paths = batch.goal_paths_xy.numpy()[rows, goals].astype(np.float64)  # (P, L, 2)
        ok = batch.goal_paths_valid.numpy()[rows, goals]
        pc = path_from_world_rows(
            rollout.numpy()[rows].astype(np.float64), np.arange(len(rows)), paths, ok, extend_ends=True
        )
        ac = torch.from_numpy(np.stack([pc.along_m, pc.cross_m], axis=-1).astype(np.float32))
        goal_rollouts[torch.from_numpy(rows), torch.from_numpy(goals)] = ac
    return dataclasses.replace(
        batch,
        history_xy=history,
        state=state,
        speed_mps=speed,
        rollout_xy=rollout,
        goal_rollouts_ac=goal_rollouts,
    )


# --- BEV raster augmentation (the baselines' input, App. B.2) --------------------------------------------------

BEV_DROP_GROUPS: dict[str, tuple[int, ...]] = {
    "lanes": (
        BevChannel.VEHICLE_LANE,
        BevChannel.LANE_COS,
        BevChannel.LANE_SIN,
        BevChannel.INTERSECTION_LANE,
        BevChannel.BIKE_LANE,
    ),
    "areas": (BevChannel.CROSSWALK, BevChannel.DRIVABLE_AREA),
    "controls": (
        BevChannel.STOP_LINE,
        BevChannel.STOP_SIGN,
        BevChannel.YIELD_SIGN,
        BevChannel.RED_LIGHT,
        BevChannel.YELLOW_LIGHT,
        BevChannel.GREEN_LIGHT,
        BevChannel.LIGHT,
    ),
    "neighbours": (BevChannel.NEIGHBOR_BOX, BevChannel.NEIGHBOR_SPEED, BevChannel.NEIGHBOR_HISTORY),
}
"""Channel groups :func:`bev_augment` drops as a whole (the target's own history and box are never dropped)."""

_LANE_MASKS = (BevChannel.VEHICLE_LANE, BevChannel.INTERSECTION_LANE, BevChannel.BIKE_LANE)
_NEIGHBOR_CHANNELS = list(BEV_DROP_GROUPS["neighbours"])


def bev_augment(
    batch: Batch,
    group_dropout: float,
    lane_dilation: float,
    neighbor_drop: float,
    generator: torch.Generator,
) -> Batch:
    """A copy of ``batch`` whose map-context BEV raster is perturbed as a map or a tracker of another source would.

    Not in the paper. The raster's statistics differ between sources (real nuScenes-mini draws more lane,
    intersection-lane and neighbour pixels than the synthetic worlds, and no stop line, sign or light pixel;
    ``results/realism/transfer.md``), so the baselines are trained on rasters that vary in those ways:

    - ``group_dropout``: per row, each group of :data:`BEV_DROP_GROUPS` is set to 0 with this probability;
    - ``lane_dilation``: per row, with this probability, the lane layers are drawn 2 px thick instead of 1
      (a 2 x 2 dilation of the lane masks; the new pixels take the lane direction of the lane pixel they grew from);
    - ``neighbor_drop``: per row, every connected blob of neighbour pixels (a box with its history; boxes that
      touch form one blob) is removed with this probability, as a tracker that misses actors.

    Args:
        batch: a CPU training batch with a map-context raster (``BevConfig.map_context``).
        group_dropout: probability of dropping each channel group of a row, in [0, 1].
        lane_dilation: probability of a row's lanes drawn 2 px thick, in [0, 1].
        neighbor_drop: probability of removing each neighbour blob, in [0, 1] (all three 0 returns ``batch``).
        generator: the random source (seeded by the caller, so a run is deterministic).

    Raises:
        ValueError: a probability is outside [0, 1], or the batch has no map-context raster.
    """
    probs = {"group_dropout": group_dropout, "lane_dilation": lane_dilation, "neighbor_drop": neighbor_drop}
    for name, p in probs.items():
        if not 0.0 <= p <= 1.0:
            raise ValueError(f"bev_augment: {name} must be in [0, 1], got {p}")
    if not any(probs.values()):
        return batch
    if batch.bev is None or batch.bev.shape[1] != len(BevChannel):
        raise ValueError("bev_augment: needs the map-context BEV raster (BevConfig.map_context = True)")
    bev = batch.bev.clone()
    b = len(bev)
    if group_dropout > 0:
        drop = torch.rand((b, len(BEV_DROP_GROUPS)), generator=generator) < group_dropout  # (B, G)
        for g, channels in enumerate(BEV_DROP_GROUPS.values()):
            bev[:, list(channels)] *= (~drop[:, g]).to(bev.dtype)[:, None, None, None]
    if lane_dilation > 0:
        rows = torch.nonzero(torch.rand(b, generator=generator) < lane_dilation).flatten()
        if len(rows):
            bev[rows] = _dilate_lanes(bev[rows])
    if neighbor_drop > 0:
        bev = _drop_neighbors(bev, neighbor_drop, generator)
    return dataclasses.replace(batch, bev=bev)


def _dilate_lanes(bev: torch.Tensor) -> torch.Tensor:
    """(R, C, P, P) rasters with the lane masks dilated by a 2 x 2 kernel and the direction carried along."""
    out = bev.clone()
    p = bev.shape[-1]
    padded = F.pad(bev, (0, 1, 0, 1))  # (R, C, P + 1, P + 1): out (r, c) = max of in (r..r+1, c..c+1): grows up-left
    for ch in _LANE_MASKS:
        out[:, ch] = F.max_pool2d(padded[:, ch : ch + 1], 2, stride=1)[:, 0]
    # direction: from the vehicle-lane pixel the new one grew from (the first lane pixel of its 2 x 2 window)
    lane = padded[:, BevChannel.VEHICLE_LANE : BevChannel.VEHICLE_LANE + 1]
    _, idx = F.max_pool2d(lane, 2, stride=1, return_indices=True)
    new = (bev[:, BevChannel.VEHICLE_LANE] == 0) & (out[:, BevChannel.VEHICLE_LANE] > 0)  # (R, P, P)
    for ch in (BevChannel.LANE_COS, BevChannel.LANE_SIN):
        src = padded[:, ch].flatten(1).gather(1, idx[:, 0].flatten(1)).view(-1, p, p)
        out[:, ch] = torch.where(new, src, bev[:, ch])
    return out


def _drop_neighbors(bev: torch.Tensor, prob: float, generator: torch.Generator) -> torch.Tensor:
    """(B, C, P, P) rasters with each 8-connected blob of neighbour pixels removed with probability ``prob``."""
    occupied = (bev[:, _NEIGHBOR_CHANNELS] != 0).any(1).numpy().astype(np.uint8)  # (B, P, P)
    for r in range(len(bev)):
        count, labels = cv2.connectedComponents(occupied[r], connectivity=8)
        if count <= 1:
            continue
        gone = torch.rand(count - 1, generator=generator) < prob  # label 0 is the background
        if not gone.any():
            continue
        keep = torch.from_numpy(np.concatenate([[True], ~gone.numpy()])[labels])  # (P, P)
        bev[r, _NEIGHBOR_CHANNELS] *= keep.to(bev.dtype)
    return bev
