"""MOT head (paper III-C): scaled dot-product affinity (Eq. 6), log-domain Sinkhorn with a learned
dustbin row and column (SuperGlue), and the uncertainty matrix U of the tracking loss."""

import math

import torch
from torch import Tensor, nn

from .config import ModelConfig
from .layers import EXP_FLOOR, NEG


def log_sinkhorn(scores: Tensor, row_mask: Tensor, col_mask: Tensor, iters: int) -> Tensor:
    """SuperGlue's optimal transport in log space with dustbins.

    ``scores [B, M+1, N+1]`` (dustbin row/column last), ``row_mask [B, M]``, ``col_mask [B, N]``.
    Marginals: each valid tracklet row 1, the dustbin row N_b (valid proposals), each valid proposal
    column 1, the dustbin column M_b; normalised by M_b + N_b. Returns the log plan scaled so that a
    valid real row / column sums to 1 (``exp`` of it is the match probability); entries of padded
    rows / columns are -inf. Empty frames (M_b = 0 or N_b = 0) are handled: all mass goes to the bins.
    """
    b, m1, n1 = scores.shape
    m_b = row_mask.sum(-1).to(scores.dtype)
    n_b = col_mask.sum(-1).to(scores.dtype)
    norm = -torch.log((m_b + n_b).clamp_min(1.0))
    ones = torch.zeros_like
    log_mu = torch.cat([torch.where(row_mask, ones(row_mask, dtype=scores.dtype), NEG),
                        torch.where(n_b > 0, torch.log(n_b.clamp_min(1.0)), NEG).unsqueeze(-1)], -1) + norm[:, None]
    log_nu = torch.cat([torch.where(col_mask, ones(col_mask, dtype=scores.dtype), NEG),
                        torch.where(m_b > 0, torch.log(m_b.clamp_min(1.0)), NEG).unsqueeze(-1)], -1) + norm[:, None]
    valid = _full_mask(row_mask, col_mask)
    z = scores.masked_fill(~valid, NEG)
    u = torch.zeros_like(log_mu)
    v = torch.zeros_like(log_nu)
    for _ in range(iters):
        u = log_mu - _logsumexp(z + v.unsqueeze(1), dim=2)
        v = log_nu - _logsumexp(z + u.unsqueeze(2), dim=1)
    plan = z + u.unsqueeze(2) + v.unsqueeze(1) - norm[:, None, None]
    return plan.masked_fill(~valid, -math.inf)


def _logsumexp(x: Tensor, dim: int) -> Tensor:
    """logsumexp of finite ``x`` (masked entries are -1e9, never -inf): torch.logsumexp's handling of
    infinite maxima costs four extra passes, and Sinkhorn calls this 2 * iters times per frame; the
    shifted values are floored at ``EXP_FLOOR`` (see there)."""
    m = x.amax(dim, keepdim=True)
    return torch.log(torch.exp((x - m).clamp_min(EXP_FLOOR)).sum(dim)) + m.squeeze(dim)


def _full_mask(row_mask: Tensor, col_mask: Tensor) -> Tensor:
    """``[B, M+1, N+1]``: valid rows x valid columns, dustbin row and column always valid."""
    t = torch.ones_like(row_mask[:, :1])
    r = torch.cat([row_mask, t], -1)
    c = torch.cat([col_mask, t], -1)
    return r.unsqueeze(-1) & c.unsqueeze(-2)


class MOTHead(nn.Module):
    """``F^t' [B, M, D]``, ``F^p' [B, N, D]`` -> affinity ``[B, M, N]``, log plan and U ``[B, M+1, N+1]``.

    A final linear projection of each side precedes the dot product (as in SuperGlue). U is a
    low-rank bilinear form plus unary terms of the two sides' features, with learned dustbin
    embeddings for the bin row/column, so it costs ``O(M * N)`` scalars, not ``O(M * N * D)``.
    """

    def __init__(self, cfg: ModelConfig):
        super().__init__()
        d = cfg.dim
        self.proj_trk = nn.Linear(d, d)
        self.proj_det = nn.Linear(d, d)
        self.bin_score = nn.Parameter(torch.tensor(1.0))
        self.u_trk = nn.Linear(d, d // 4 + 1)
        self.u_det = nn.Linear(d, d // 4 + 1)
        self.u_bin_trk = nn.Parameter(torch.zeros(d))
        self.u_bin_det = nn.Parameter(torch.zeros(d))
        self.cfg = cfg

    def forward(self, f_trk: Tensor, f_det: Tensor, trk_mask: Tensor, det_mask: Tensor,
                extra: Tensor | None = None) -> tuple[Tensor, Tensor, Tensor]:
        """``extra [B, M, N]`` (optional): a pairwise term added to the dot product before Sinkhorn
        (the geometric affinity); the returned affinity is their sum."""
        b, m, d = f_trk.shape
        n = f_det.shape[1]
        aff = torch.einsum("bmd,bnd->bmn", self.proj_trk(f_trk), self.proj_det(f_det)) / math.sqrt(d)
        if extra is not None:
            aff = aff + extra
        aff = aff * (trk_mask.unsqueeze(-1) & det_mask.unsqueeze(-2))
        scores = torch.cat([
            torch.cat([aff, self.bin_score.expand(b, m, 1)], -1),
            self.bin_score.expand(b, 1, n + 1),
        ], 1)
        log_plan = log_sinkhorn(scores, trk_mask, det_mask, self.cfg.sinkhorn_iters)
        ft = torch.cat([f_trk, self.u_bin_trk.expand(b, 1, d)], 1)
        fd = torch.cat([f_det, self.u_bin_det.expand(b, 1, d)], 1)
        pt, pd = self.u_trk(ft), self.u_det(fd)
        r = pt.shape[-1] - 1
        u = (torch.einsum("bmr,bnr->bmn", pt[..., 1:], pd[..., 1:]) / math.sqrt(r)
             + pt[..., :1] + pd[..., :1].transpose(1, 2))
        u = bound_uncertainty(u, self.cfg.uncertainty_floor, self.cfg.uncertainty_bound)
        valid = _full_mask(trk_mask, det_mask)
        return aff, log_plan, u * valid


def bound_uncertainty(raw: Tensor, floor: float | None, bound: float | None) -> Tensor:
    """Map the raw U into ``(floor, bound)``.

    ``floor=None``: symmetric ``bound * tanh(raw / bound)`` (or unbounded). With a floor (default 0),
    ``floor + softplus`` then a soft tanh cap at ``bound``: U >= 0 keeps the weight e^-U <= 1, so U can
    only discount an entry, never amplify it. Without the floor, U -> -bound on the many easy dustbin
    entries (FP proposals: log A_opt ~ 0) earns -bound per entry and weighs them e^bound (~400x at 6)
    against the matches, and training collapses onto the dustbin (docs/tracking.md, "Model switches").
    """
    if floor is None:
        return raw if bound is None else bound * torch.tanh(raw / bound)
    u = nn.functional.softplus(raw)
    if bound is not None:
        span = bound - floor
        u = span * torch.tanh(u / span)
    return floor + u


def hard_association(log_plan: Tensor) -> Tensor:
    """Mutual-argmax matches of a log plan ``[B, M+1, N+1]`` -> 0/1 ``[B, M, N]`` (bins excluded)."""
    m, n = log_plan.shape[1] - 1, log_plan.shape[2] - 1
    row_best = log_plan.argmax(2)[:, :m]
    col_best = log_plan.argmax(1)[:, :n]
    a = torch.zeros(log_plan.shape[0], m, n, dtype=log_plan.dtype, device=log_plan.device)
    if m == 0 or n == 0:
        return a
    rows = torch.arange(m, device=log_plan.device).expand_as(row_best)
    real = row_best < n
    mutual = real & (col_best.gather(1, row_best.clamp_max(n - 1)) == rows)
    a.scatter_(2, row_best.clamp_max(n - 1).unsqueeze(-1), mutual.unsqueeze(-1).to(a.dtype))
    return a
