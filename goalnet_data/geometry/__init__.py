"""Planar geometry: polylines, the path-relative (Frenet) frame of the paper, and rigid transforms.

Conventions, written once:

- All geometry is float64. Points are ``(..., 2)`` arrays ``[x, y]`` in metres; polylines are ``(L, 2)`` or
  ``(..., L, 2)``.
- Yaw is counter-clockwise from +x, in radians, wrapped to [-pi, pi).
- Path frame (paper Eqs. 1-2): along-track ``a`` in metres from the path start, cross-track ``c`` signed,
  positive to the left of the direction of travel.
- Actor frame: origin at the actor's box centre, +x along its heading, +y to its left.
- Transforms are named ``<dst>_from_<src>``.
- Degenerate input (fewer than two points, zero-length segments, repeated points, non-finite values) raises
  ``ValueError``; no function returns NaN for finite, valid input.
"""

from goalnet_data.geometry.frenet import (
    path_from_world,
    path_from_world_masked,
    path_from_world_rows,
    prepare_paths,
    world_from_path,
)
from goalnet_data.geometry.polyline import (
    arc_lengths,
    check_polyline,
    polyline_curvature,
    remove_repeated_points,
    resample_polyline,
)
from goalnet_data.geometry.transforms import actor_from_world, rotation, world_from_actor, wrap_angle

__all__ = [
    "actor_from_world",
    "arc_lengths",
    "check_polyline",
    "path_from_world",
    "path_from_world_masked",
    "path_from_world_rows",
    "polyline_curvature",
    "prepare_paths",
    "remove_repeated_points",
    "resample_polyline",
    "rotation",
    "world_from_actor",
    "world_from_path",
    "wrap_angle",
]
