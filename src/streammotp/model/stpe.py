"""Eq. 4: relative spatio-temporal positional encoding of object j in the frame of object i."""

import torch
from torch import Tensor, nn

from .config import ModelConfig
from .geometry import relative_pose
from .layers import sinusoidal


def relative_features(q_pose: Tensor, q_t: Tensor, k_pose: Tensor, k_t: Tensor, cfg: ModelConfig) -> Tensor:
    """``[..., 5]`` float32: (dx, dy) of j in i's frame (scaled), cos/sin of the heading gap, time gap.

    Poses ``[..., 3]`` and times ``[...]`` are float64 global values (broadcast); the subtraction
    happens in float64 so the result does not depend on where the scene lies.
    """
    rel = relative_pose(q_pose[..., :2], q_pose[..., 2], k_pose[..., :2], k_pose[..., 2])
    dt = ((k_t - q_t) / cfg.time_scale).unsqueeze(-1)
    return torch.cat([rel[..., :2] / cfg.pos_scale, torch.cos(rel[..., 2:]), torch.sin(rel[..., 2:]), dt],
                     dim=-1).float()


def stpe_input_dim(cfg: ModelConfig) -> int:
    return 5 + (4 * cfg.stpe_freqs if cfg.stpe_freqs else 0)


def stpe_hidden_dim(cfg: ModelConfig) -> int:
    return max(cfg.dim // 4, 8)


class STPE(nn.Module):
    """delta_ij = MLP([p_j - p_i, theta_j - theta_i, t_j - t_i] in i's frame) (Eq. 4).

    ``model.stpe_freqs > 0`` appends a sinusoidal encoding of (dx, dy) (periods 1.25 m ... 160 m at 8
    frequencies and pos_scale 10): a one-hidden-layer ReLU MLP of raw offsets is piecewise linear in
    them and resolves a ~1 m displacement too coarsely for attention to single out the matching object.

    Returns the MLP's hidden layer ``[..., H]`` (``H = D / 4``); its output layer is folded into each
    attention's key/value projection (``AttentionBlock.rel``): W_kv (LN(F_j) + W_2 h_ij) =
    W_kv LN(F_j) + (W_kv W_2) h_ij; ``MaskedAttention.attend_projected`` applies that term through the
    queries and the pooled values, so each of the ``Q * k`` pairs costs ``heads * H``, not ``D * 2D``.
    """

    def __init__(self, cfg: ModelConfig):
        super().__init__()
        self.cfg = cfg
        self.mlp = nn.Sequential(nn.Linear(stpe_input_dim(cfg), stpe_hidden_dim(cfg)), nn.ReLU())

    def forward(self, q_pose: Tensor, q_t: Tensor, k_pose: Tensor, k_t: Tensor) -> Tensor:
        x = relative_features(q_pose, q_t, k_pose, k_t, self.cfg)
        if self.cfg.stpe_freqs:
            x = torch.cat([x, sinusoidal(x[..., :2], self.cfg.stpe_freqs)], dim=-1)
        return self.mlp(x)
