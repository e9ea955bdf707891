"""A learned pairwise geometric term of the MOT affinity (extension, ``model.geo_affinity``).

Attention sees geometry only through STPE inside the neighbour sets; the association then rests on a
dot product of context features. This term scores each tracklet-proposal pair directly from the
proposal's pose in the tracklet's *predicted* frame now (origin where the tracklet branch puts the
track at the proposal's time, axes along the tracklet's heading), its offset from the tracklet's last
box, the heading difference, the size ratio, class agreement and the time gap, and is added to the
scaled dot product before Sinkhorn.
"""

import torch
from torch import Tensor, nn

from .config import ModelConfig
from .geometry import relative_pose, rotate
from .layers import MLP
from .objects import Objects

PAIR_FEATURES = 13


def predicted_position(trk: Objects, now: Tensor, pred_trk: Tensor | None, prob_logit: Tensor | None,
                       velocity: Tensor, dt: float, prior_modes: int = 0) -> Tensor:
    """Where each tracklet is at ``now [B]``, global xy float64 ``[B, M, 2]``.

    From the tracklet branch (``pred_trk [B, M, K, Tf+1, 5]``, agent frame of the tracklet's box; its
    most probable mode at the step ``gap`` frames after the box; with ``prior_modes`` > 0 the most
    probable of the modes that ride on the motion prior, so a free mode that wins the ranking cannot
    throw the track off its physics), else constant velocity (``velocity [B, M, 2]`` global, zero where
    unknown). Detached: the geometric term must not bend the predictions it reads.
    """
    elapsed = (now[:, None] - trk.t).clamp_min(0.0)
    if pred_trk is None:
        return trk.xy + velocity.to(torch.float64).detach() * elapsed.unsqueeze(-1)
    gap = torch.clamp(torch.round(elapsed / dt), min=1).long()
    step = torch.clamp(gap - 1, max=pred_trk.shape[-2] - 1)
    best = best_mode(prob_logit, prior_modes)  # [B, M]
    b, m = best.shape
    mu = pred_trk[..., :2].detach()
    pick = mu[torch.arange(b)[:, None], torch.arange(m)[None, :], best, step]  # [B, M, 2]
    return trk.xy + rotate(pick.to(torch.float64), trk.yaw)


def best_mode(scores: Tensor, prior_modes: int = 0) -> Tensor:
    """``[...]`` index of the most probable mode of ``scores [..., K]`` (logits or probabilities), among
    the first ``prior_modes`` (the modes on the motion prior) when that is > 0."""
    return (scores[..., :prior_modes] if prior_modes else scores).argmax(-1)


def pair_features(trk: Objects, det: Objects, at_now: Tensor, cfg: ModelConfig) -> Tensor:
    """``[B, M, N, PAIR_FEATURES]`` float32 features of every tracklet-proposal pair."""
    yaw = trk.yaw.unsqueeze(-1)
    pred = relative_pose(at_now.unsqueeze(-2), yaw, det.xy.unsqueeze(-3), det.yaw.unsqueeze(-2))  # [B, M, N, 3]
    last = relative_pose(trk.xy.unsqueeze(-2), yaw, det.xy.unsqueeze(-3), det.yaw.unsqueeze(-2))
    dist = pred[..., :2].norm(dim=-1, keepdim=True)
    size = (torch.log(det.wlh.clamp_min(1e-2)).unsqueeze(-3) - torch.log(trk.wlh.clamp_min(1e-2)).unsqueeze(-2)).abs()
    same = (trk.cls.unsqueeze(-1) == det.cls.unsqueeze(-2)).unsqueeze(-1)
    gap = (det.t.unsqueeze(-2) - trk.t.unsqueeze(-1)).unsqueeze(-1)
    s = cfg.pos_scale
    parts = [pred[..., :2] / s, dist / s, torch.log1p(dist), last[..., :2] / s, torch.cos(pred[..., 2:]),
             torch.sin(pred[..., 2:]), size, same, gap / cfg.time_scale]
    return torch.cat([p.to(torch.float32) for p in parts], -1)


class GeoAffinity(nn.Module):
    """``MLP(pair features) -> [B, M, N]`` logits added to the affinity (zero at padded pairs)."""

    def __init__(self, cfg: ModelConfig):
        super().__init__()
        self.cfg = cfg
        self.mlp = MLP(PAIR_FEATURES, 1, hidden=cfg.geo_hidden, layers=3)

    def forward(self, trk: Objects, det: Objects, at_now: Tensor) -> Tensor:
        x = pair_features(trk, det, at_now, self.cfg)
        out = self.mlp(x).squeeze(-1)
        return out * (trk.mask.unsqueeze(-1) & det.mask.unsqueeze(-2))


def history_velocity(trk: Objects, hist_xy: Tensor, hist_t: Tensor, hist_mask: Tensor) -> Tensor:
    """Global velocity ``[B, M, 2]`` float64 of each tracklet from its own history: the displacement from
    its oldest to its newest observed box over their time gap (zero with fewer than two boxes)."""
    t = torch.where(hist_mask, hist_t, torch.full_like(hist_t, float("inf")))
    first = t.argmin(-1)
    t_last = torch.where(hist_mask, hist_t, torch.full_like(hist_t, -float("inf")))
    last = t_last.argmax(-1)
    b, m = first.shape
    ib, im = torch.arange(b)[:, None], torch.arange(m)[None, :]
    dt = (hist_t[ib, im, last] - hist_t[ib, im, first]).unsqueeze(-1)
    dxy = hist_xy[ib, im, last] - hist_xy[ib, im, first]
    ok = (hist_mask.sum(-1) >= 2).unsqueeze(-1) & (dt > 1e-3)
    return torch.where(ok, dxy / dt.clamp_min(1e-3), torch.zeros_like(dxy))


__all__ = ["GeoAffinity", "best_mode", "predicted_position", "pair_features", "history_velocity"]
