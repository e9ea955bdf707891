"""Eq. 1: MLP embeddings of coordinate-free box attributes, tracklet history fused by cross-attention."""

import torch
import torch.nn.functional as F
from torch import Tensor, nn

from .config import ModelConfig
from .geometry import own_frame_velocity, relative_pose
from .layers import MLP, AttentionBlock
from .objects import Objects


def attribute_features(obj: Objects, cfg: ModelConfig, vel_known: Tensor | None = None) -> Tensor:
    """``[B, S, C]`` float32: log size, class one-hot, score, velocity in the object's own frame.

    ``vel_known [B]`` bool (None: known): where false the velocity is zeroed, and with
    ``model.vel_flag`` a last feature says whether it is known (a detector without velocities).
    With ``stpe=False`` the absolute pose (global x, y / abs_pos_scale, cos/sin yaw) is appended:
    the ablation that encodes coordinates like ordinary attributes.
    """
    vel = own_frame_velocity(obj.vel, obj.yaw).float() / cfg.vel_scale
    known = None if vel_known is None else vel_known.to(vel.dtype)[:, None, None].expand(*vel.shape[:-1], 1)
    if known is not None:
        vel = vel * known
    parts = [
        torch.log(obj.wlh.clamp_min(1e-2)),
        F.one_hot(obj.cls.clamp(0, cfg.num_classes - 1), cfg.num_classes).float(),
        obj.score.unsqueeze(-1),
        vel,
    ]
    if cfg.vel_flag:
        parts.append(torch.ones_like(vel[..., :1]) if known is None else known)
    if not cfg.stpe:
        parts.append(absolute_pose_features(obj.xy, obj.yaw, cfg))
    return torch.cat(parts, dim=-1) * obj.mask.unsqueeze(-1)


def absolute_pose_features(xy: Tensor, yaw: Tensor, cfg: ModelConfig) -> Tensor:
    """``[..., 4]`` float32 global x, y (scaled) and cos/sin yaw; only used with ``stpe=False``."""
    return torch.cat([(xy / cfg.abs_pos_scale).float(), torch.cos(yaw).float().unsqueeze(-1),
                      torch.sin(yaw).float().unsqueeze(-1)], dim=-1)


def attribute_dim(cfg: ModelConfig) -> int:
    return 3 + cfg.num_classes + 1 + 2 + (1 if cfg.vel_flag else 0) + (0 if cfg.stpe else 4)


class HistoryFeatures(nn.Module):
    """Per-step features of a tracklet's last ``Th`` boxes, in the tracklet's own frame (at t-1).

    ``hist_xy [B, M, Th, 2]``, ``hist_yaw/hist_t [B, M, Th]`` float64 -> ``[B, M, Th, 5]`` float32
    (dx, dy scaled; cos, sin of relative heading; time offset). ``stpe=False``: absolute pose instead.
    """

    def __init__(self, cfg: ModelConfig):
        super().__init__()
        self.cfg = cfg

    def forward(self, trk: Objects, hist_xy: Tensor, hist_yaw: Tensor, hist_t: Tensor) -> Tensor:
        cfg = self.cfg
        dt = ((hist_t - trk.t.unsqueeze(-1)) / cfg.time_scale).float().unsqueeze(-1)
        if cfg.stpe:
            rel = relative_pose(trk.xy.unsqueeze(-2), trk.yaw.unsqueeze(-1), hist_xy, hist_yaw)
            pos = torch.cat([(rel[..., :2] / cfg.pos_scale).float(), torch.cos(rel[..., 2:]).float(),
                             torch.sin(rel[..., 2:]).float()], dim=-1)
        else:
            pos = absolute_pose_features(hist_xy, hist_yaw, cfg)
        return torch.cat([pos, dt], dim=-1)


class Encoder(nn.Module):
    """F_d = MLP(d);  F~_t = MLP(tau) + MHCA(MLP(tau), MLP(H))  (Eq. 1). Outputs ``[B, S, D]``."""

    def __init__(self, cfg: ModelConfig):
        super().__init__()
        d = cfg.dim
        self.det_mlp = MLP(attribute_dim(cfg), d)
        self.trk_mlp = MLP(attribute_dim(cfg), d)
        self.hist_feat = HistoryFeatures(cfg)
        self.hist_mlp = MLP(5, d)
        self.hist_attn = AttentionBlock(d, cfg.heads, cfg.ffn_mult)
        self.cfg = cfg

    def encode_proposals(self, det: Objects, vel_known: Tensor | None = None) -> Tensor:
        return self.det_mlp(attribute_features(det, self.cfg, vel_known))

    def encode_tracklets(self, trk: Objects, hist_xy: Tensor, hist_yaw: Tensor, hist_t: Tensor,
                         hist_mask: Tensor, vel_known: Tensor | None = None) -> Tensor:
        """The residual block adds MHCA(history) to MLP(tau), as Eq. 1 does."""
        f = self.trk_mlp(attribute_features(trk, self.cfg, vel_known))
        h = self.hist_mlp(self.hist_feat(trk, hist_xy, hist_yaw, hist_t))
        valid = hist_mask & trk.mask.unsqueeze(-1)
        return self.hist_attn(f.unsqueeze(-2), h, valid).squeeze(-2)
