"""Eq. 4: relative spatio-temporal positional encoding of object j in the frame of object i."""

import torch
from torch import Tensor, nn

from .config import ModelConfig
from .geometry import relative_pose
from .layers import MLP


def relative_features(q_pose: Tensor, q_t: Tensor, k_pose: Tensor, k_t: Tensor, cfg: ModelConfig) -> Tensor:
    """``[..., 5]`` float32: (dx, dy) of j in i's frame (scaled), cos/sin of the heading gap, time gap.

    Poses ``[..., 3]`` and times ``[...]`` are float64 global values (broadcast); the subtraction
    happens in float64 so the result does not depend on where the scene lies.
    """
    rel = relative_pose(q_pose[..., :2], q_pose[..., 2], k_pose[..., :2], k_pose[..., 2])
    dt = ((k_t - q_t) / cfg.time_scale).unsqueeze(-1)
    return torch.cat([rel[..., :2] / cfg.pos_scale, torch.cos(rel[..., 2:]), torch.sin(rel[..., 2:]), dt],
                     dim=-1).float()


class STPE(nn.Module):
    """delta_ij = MLP([p_j - p_i, theta_j - theta_i, t_j - t_i] in i's frame) -> ``[..., D]``."""

    def __init__(self, cfg: ModelConfig):
        super().__init__()
        self.cfg = cfg
        self.mlp = MLP(5, cfg.dim)

    def forward(self, q_pose: Tensor, q_t: Tensor, k_pose: Tensor, k_t: Tensor) -> Tensor:
        return self.mlp(relative_features(q_pose, q_t, k_pose, k_t, self.cfg))
