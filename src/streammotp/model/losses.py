"""Losses (paper III-C, III-D): heteroscedastic tracking loss on the Sinkhorn plan, GMM NLL of both
predictor branches (``wta`` or ``mixture``), total = lambda * L_track + L_pred (Eq. 12)."""

import math

import torch
from tensordict import TensorDictBase
from torch import Tensor

from .config import ModelConfig
from .geometry import global_to_agent

_LOG_2PI = math.log(2.0 * math.pi)


def tracklet_labels(td: TensorDictBase) -> Tensor:
    """The GT instance each tracklet should match (``trk/gt_inst``; -1: its proposal is the dustbin),
    falling back to ``trk/id`` for frames built before the label existed."""
    label = td.get(("trk", "gt_inst"), None)
    return (td.get(("trk", "id")) if label is None else label).long()


def gt_association(trk_id: Tensor, trk_mask: Tensor, det_gt: Tensor, det_mask: Tensor) -> Tensor:
    """A_g ``[B, M+1, N+1]`` float: 1 where tracklet i and proposal j are the same GT instance; an
    unmatched tracklet goes to the dustbin column, an unmatched proposal (FP or birth) to the dustbin row."""
    match = ((trk_id.unsqueeze(-1) == det_gt.unsqueeze(-2)) & (det_gt >= 0).unsqueeze(-2) & (trk_id >= 0).unsqueeze(-1)
             & trk_mask.unsqueeze(-1) & det_mask.unsqueeze(-2))
    b, m, n = match.shape
    a = torch.zeros(b, m + 1, n + 1, device=match.device)
    a[:, :m, :n] = match.float()
    a[:, :m, n] = (trk_mask & ~match.any(2)).float()
    a[:, m, :n] = (det_mask & ~match.any(1)).float()
    return a


def tracking_loss(log_plan: Tensor, unc: Tensor, a_g: Tensor, norm: str = "all",
                  form: str = "heteroscedastic") -> Tensor:
    """``sum((-A_opt e^-U + U) * A_g) / N_m`` per frame ``[B]`` (``form='nll'``: ``sum(-A_opt * A_g) / N_m``).

    The paper prints -(A_opt e^-U + U) . A_g / N_m, which is unbounded below in U (A_opt <= 0 is a
    log-probability); this is the heteroscedastic form that sign is evidently meant to be. Its
    optimum in U is U = log(-A_opt): with U free to go negative it rewards making easy entries
    easier (see ``mot_head.bound_uncertainty``), so the model bounds U below (``uncertainty_floor``).
    ``form='nll'`` is the plain SuperGlue loss (U unused).
    ``norm='all'``: N_m counts every 1 of A_g (pairs and dustbin entries); ``'matches'``: real pairs
    only (the paper's "number of matched pairs"). N_m = 0 gives a zero loss, not NaN.
    """
    sel = a_g > 0
    # A_opt is a log-probability: after finitely many Sinkhorn iterations a row can sum to more than
    # one, and an entry above 0 would make -A e^-U unbounded below; clamp it to 0.
    lp = torch.where(sel, log_plan.clamp(max=0.0), torch.zeros_like(log_plan))
    if form == "nll":
        term = -lp * a_g
    else:
        u = torch.where(sel, unc, torch.zeros_like(unc))
        term = (-lp * torch.exp(-u) + u) * a_g
    n_m = a_g.sum((1, 2)) if norm == "all" else a_g[:, :-1, :-1].sum((1, 2))
    return term.sum((1, 2)) / n_m.clamp_min(1.0)


def gmm_nll(gmm: Tensor, target: Tensor) -> Tensor:
    """Per-step bivariate Gaussian NLL: ``gmm [..., K, T, 5]``, ``target [..., T, 2]`` -> ``[..., K, T]``."""
    mu, ls, rho = gmm[..., :2], gmm[..., 2:4], gmm[..., 4]
    z = (target.unsqueeze(-3) - mu) * torch.exp(-ls)
    one_m = (1.0 - rho.square()).clamp_min(1e-6)
    q = (z[..., 0].square() + z[..., 1].square() - 2.0 * rho * z[..., 0] * z[..., 1]) / one_m
    return _LOG_2PI + ls.sum(-1) + 0.5 * torch.log(one_m) + 0.5 * q


def prediction_loss(gmm: Tensor, prob: Tensor, target: Tensor, target_mask: Tensor, agent_mask: Tensor,
                    mode: str, target_temp: float | None = None) -> tuple[Tensor, Tensor]:
    """Sum over valid agents of the NLL of one branch, and the number of such agents.

    ``gmm [B, A, K, T, 5]``, ``prob [B, A, K]``, ``target [B, A, T, 2]`` (agent frame), masks
    ``[B, A, T]`` / ``[B, A]``. ``wta``: NLL of the mode closest to the target (ADE over valid steps)
    plus a cross-entropy on the mode probabilities (Multipath++ / MTR), whose target is that closest
    mode, or with ``target_temp`` (metres) the soft target ``softmax(-ADE_k / target_temp)`` (HiVT):
    a hard target rewards the mode that is most often closest, a soft one also a mode that is never far,
    which is what the most probable mode is used for. ``mixture``: -log of the full mixture (Eq. 10).
    Steps without ground truth are left out of the product over steps.
    """
    tm = target_mask.float()
    nll = (gmm_nll(gmm, target) * tm.unsqueeze(-2)).sum(-1)
    log_p = torch.log(prob.clamp_min(1e-9))
    if mode == "wta":
        err = ((gmm[..., :2] - target.unsqueeze(-3)).norm(dim=-1) * tm.unsqueeze(-2)).sum(-1)  # [B, A, K]
        best = err.argmin(-1, keepdim=True)
        if target_temp is None:
            cls = -log_p.gather(-1, best).squeeze(-1)
        else:
            ade = err.detach() / tm.sum(-1, keepdim=True).clamp_min(1.0)
            cls = -(torch.softmax(-ade / target_temp, -1) * log_p).sum(-1)
        per_agent = nll.gather(-1, best).squeeze(-1) + cls
    else:
        per_agent = -torch.logsumexp(log_p - nll, dim=-1)
    valid = agent_mask & target_mask.any(-1)
    return torch.where(valid, per_agent, torch.zeros_like(per_agent)).sum(), valid.sum()


def frame_losses(td: TensorDictBase, cfg: ModelConfig) -> dict[str, Tensor]:
    """Losses of one frame batch ``[B]`` holding the frame keys and the step's ``out/*``.

    Returns ``loss_track`` (mean over frames), ``loss_pred`` (sum of both branches' NLL per agent,
    averaged over the branch's valid agents), ``loss`` = lambda * loss_track + loss_pred.
    """
    det_mask = td.get(("det", "mask")).bool()
    trk_mask = td.get(("trk", "mask")).bool()
    a_g = gt_association(tracklet_labels(td), trk_mask, td.get(("det", "gt_inst")).long(), det_mask)
    l_track = tracking_loss(td.get(("out", "log_plan")), td.get(("out", "uncertainty")), a_g,
                            cfg.track_loss_norm, cfg.track_loss).mean()
    tf = cfg.future_len
    f64 = torch.float64
    det_xy, det_yaw = td.get(("det", "xyz"))[..., :2].to(f64), td.get(("det", "yaw")).to(f64)
    tgt = global_to_agent(td.get(("det", "gt_future"))[..., :tf, :].to(f64), det_xy, det_yaw).float()
    s, c = prediction_loss(td.get(("out", "pred_det")), td.get(("out", "prob_det")), tgt,
                           td.get(("det", "gt_future_mask"))[..., :tf].bool(), det_mask, cfg.pred_loss,
                           cfg.mode_target_temp)
    l_pred = s / c.clamp_min(1)
    if cfg.dual_stream:
        trk_xy, trk_yaw = td.get(("trk", "xyz"))[..., :2].to(f64), td.get(("trk", "yaw")).to(f64)
        tgt_t = global_to_agent(td.get(("trk", "gt_future"))[..., : tf + 1, :].to(f64), trk_xy, trk_yaw).float()
        s_t, c_t = prediction_loss(td.get(("out", "pred_trk")), td.get(("out", "prob_trk")), tgt_t,
                                   td.get(("trk", "gt_future_mask"))[..., : tf + 1].bool(), trk_mask, cfg.pred_loss,
                                   cfg.mode_target_temp)
        l_pred = l_pred + s_t / c_t.clamp_min(1)
    return {"loss_track": l_track, "loss_pred": l_pred, "loss": cfg.track_loss_weight * l_track + l_pred}
