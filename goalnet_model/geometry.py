"""Torch geometry for the model: path frame -> actor frame (the inverse of the paper's Eqs. 1-2), batched.

Same conventions as ``goalnet_data.geometry`` (which is numpy and float64): ``(a, c)`` maps to the point at arc
length ``a`` along the path polyline plus ``c`` times the left normal of the segment holding it; ``a`` before the
start or past the last valid point continues the first or last segment straight. Differentiable in ``a``
and ``c``.
"""

from __future__ import annotations

import torch
from torch import Tensor

_MIN_SEGMENT_M = 1e-6


def world_from_path(along: Tensor, cross: Tensor, path: Tensor, path_valid: Tensor) -> Tensor:
    """Map path-frame coordinates to the frame the path is given in.

    Args:
        along: (..., T) along-track, metres.
        cross: (..., T) cross-track, positive left.
        path: (..., L, 2) path points (same leading shape as ``along``).
        path_valid: (..., L) bool, a valid prefix; paths with fewer than 2 valid points map along +x from
            their first point (callers mask such goals out).

    Returns:
        (..., T, 2) points.
    """
    lead = along.shape[:-1]
    if cross.shape != along.shape or path.shape[:-2] != lead or path_valid.shape != path.shape[:-1]:
        raise ValueError(
            f"world_from_path: shapes along {tuple(along.shape)}, cross {tuple(cross.shape)}, "
            f"path {tuple(path.shape)}, path_valid {tuple(path_valid.shape)} do not match"
        )
    n_points = path.shape[-2]
    seg = path[..., 1:, :] - path[..., :-1, :]  # (..., S, 2)
    seg_len = torch.linalg.vector_norm(seg, dim=-1)  # (..., S)
    seg_ok = path_valid[..., 1:] & path_valid[..., :-1] & (seg_len > _MIN_SEGMENT_M)  # (..., S)
    safe_len = torch.where(seg_ok, seg_len, torch.ones_like(seg_len))
    unit = torch.where(seg_ok[..., None], seg / safe_len[..., None], torch.tensor([1.0, 0.0], dtype=seg.dtype))
    cum = torch.cat([torch.zeros_like(seg_len[..., :1]), torch.cumsum(torch.where(seg_ok, seg_len, 0.0), -1)], -1)
    n_valid = path_valid.sum(-1)  # (...,)
    point_idx = torch.arange(n_points, device=path.device)
    cum_search = torch.where(point_idx < n_valid[..., None], cum, torch.full_like(cum, float("inf")))  # (..., L)
    k = torch.searchsorted(cum_search.contiguous(), along.detach().contiguous(), right=True) - 1  # (..., T)
    last_seg = torch.clamp(n_valid - 2, min=0)[..., None]  # (..., 1)
    k = torch.minimum(torch.clamp(k, min=0), last_seg)
    # a zero-length (repeated-point) segment never holds a point: searchsorted skips it, except at the path end
    start = torch.gather(path[..., :-1, :], -2, k[..., None].expand(*k.shape, 2))  # (..., T, 2)
    u = torch.gather(unit, -2, k[..., None].expand(*k.shape, 2))  # (..., T, 2)
    ck = torch.gather(cum, -1, k)  # (..., T)
    normal = torch.stack([-u[..., 1], u[..., 0]], dim=-1)  # (..., T, 2)
    return start + (along - ck)[..., None] * u + cross[..., None] * normal


def rotate(points: Tensor, yaw: Tensor) -> Tensor:
    """Rotate (..., T, 2) points counter-clockwise by (...,) yaw."""
    c, s = torch.cos(yaw)[..., None], torch.sin(yaw)[..., None]
    x, y = points[..., 0], points[..., 1]
    return torch.stack([c * x - s * y, s * x + c * y], dim=-1)
