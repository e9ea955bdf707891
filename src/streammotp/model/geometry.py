"""Planar pose algebra for the model, in float64 (global nuScenes coordinates are thousands of metres).

The one place that converts agent-frame predictions to global coordinates (and back). Agent frame =
origin at the object's xy, x axis along its yaw.
"""

import math

import torch
from torch import Tensor


def wrap_angle(a: Tensor) -> Tensor:
    """Angle wrapped to [-pi, pi)."""
    return torch.remainder(a + math.pi, 2.0 * math.pi) - math.pi


def rotate(xy: Tensor, yaw: Tensor) -> Tensor:
    """Rotate vectors ``xy [..., 2]`` by ``yaw [...]`` (counter-clockwise)."""
    c, s = torch.cos(yaw), torch.sin(yaw)
    x, y = xy[..., 0], xy[..., 1]
    return torch.stack([c * x - s * y, s * x + c * y], dim=-1)


def relative_pose(ref_xy: Tensor, ref_yaw: Tensor, xy: Tensor, yaw: Tensor) -> Tensor:
    """Pose (x, y, yaw) of ``xy [..., 2], yaw [...]`` expressed in the frame of ``ref``; ``[..., 3]``.

    Inputs broadcast. Computed in the inputs' dtype: pass float64 global poses so that the result is
    exact to well under 1e-6 m wherever the scene lies.
    """
    d = rotate(xy - ref_xy, -ref_yaw)
    return torch.cat([d, wrap_angle(yaw - ref_yaw).unsqueeze(-1)], dim=-1)


def global_to_agent(xy: Tensor, origin_xy: Tensor, origin_yaw: Tensor) -> Tensor:
    """Global points ``xy [..., T, 2]`` in the agent frame of ``origin_xy [..., 2], origin_yaw [...]``."""
    return rotate(xy - origin_xy.unsqueeze(-2), -origin_yaw.unsqueeze(-1))


def agent_to_global(xy: Tensor, origin_xy: Tensor, origin_yaw: Tensor) -> Tensor:
    """Agent-frame points ``xy [..., T, 2]`` (e.g. predicted modes ``[N, K, T, 2]`` with origins
    ``[N, 1, 2]``, yaws ``[N, 1]``) to global float64 coordinates ``[..., T, 2]``."""
    xy = xy.to(torch.float64)
    return rotate(xy, origin_yaw.to(torch.float64).unsqueeze(-1)) + origin_xy.to(torch.float64).unsqueeze(-2)


def own_frame_velocity(vel: Tensor, yaw: Tensor) -> Tensor:
    """Global velocity ``[..., 2]`` expressed in the object's own frame of heading ``yaw [...]``."""
    return rotate(vel.to(yaw.dtype), -yaw)
