"""Building blocks: MLP, sinusoidal encoding, neighbour search, masked multi-head attention."""

import math

import torch
from torch import Tensor, nn

NEG = -1e9
"""Logit of a masked entry (finite, so a fully masked row stays NaN-free)."""
EXP_FLOOR = -80.0
"""Floor of ``x - max`` before ``exp``: torch's CPU ``exp`` leaves its vectorised path for inputs that
underflow (below about -87 in float32, masked -1e9 included) and runs far slower there; the floor
keeps it on the fast path, and ``exp(-80)`` (2e-35) vanishes next to the maximum's 1 in any sum."""


class MLP(nn.Sequential):
    """Linear -> ReLU -> Linear (optionally more hidden layers)."""

    def __init__(self, d_in: int, d_out: int, hidden: int | None = None, layers: int = 2):
        hidden = hidden or d_out
        mods: list[nn.Module] = []
        d = d_in
        for _ in range(layers - 1):
            mods += [nn.Linear(d, hidden), nn.ReLU(inplace=True)]
            d = hidden
        mods.append(nn.Linear(d, d_out))
        super().__init__(*mods)


def sinusoidal(x: Tensor, num_freqs: int) -> Tensor:
    """Sinusoidal encoding of ``x [..., c]`` (unit-scaled values) -> ``[..., c * 2 * num_freqs]``."""
    freqs = (2.0 ** torch.arange(num_freqs, dtype=x.dtype, device=x.device)) * (math.pi / 8.0)
    a = x.unsqueeze(-1) * freqs
    return torch.cat([torch.sin(a), torch.cos(a)], dim=-1).flatten(-2)


def gather(x: Tensor, idx: Tensor) -> Tensor:
    """Rows of ``x [B, S, ...]`` at ``idx [B, Q, k]`` -> ``[B, Q, k, ...]`` (idx must be in range)."""
    b, q, k = idx.shape
    s = x.shape[1]
    flat = (idx + torch.arange(b, device=idx.device).view(b, 1, 1) * s).reshape(-1)
    return x.reshape(b * s, *x.shape[2:]).index_select(0, flat).view(b, q, k, *x.shape[2:])


def square_distances(q_xy: Tensor, k_xy: Tensor) -> Tensor:
    """``[B, Q, S]`` squared distances between ``q_xy [B, Q, 2]`` and ``k_xy [B, S, 2]``, in their dtype
    (float64 global coordinates). The two axes are kept apart: a reduction over a last axis of 2 is
    several times slower on CPU than the two products it sums."""
    dx = q_xy[..., 0].unsqueeze(-1) - k_xy[..., 0].unsqueeze(-2)
    dy = q_xy[..., 1].unsqueeze(-1) - k_xy[..., 1].unsqueeze(-2)
    return dx * dx + dy * dy


@torch.no_grad()
def neighbours(d2: Tensor, k_mask: Tensor, k: int, radius: float | None) -> tuple[Tensor, Tensor]:
    """Indices ``[B, Q, kk]`` of the ``kk = min(k, S)`` nearest valid keys of each query, and their validity.

    ``d2 [B, Q, S]`` (:func:`square_distances`), ``k_mask [B, S]``. Only the distance matrix is
    quadratic (scalars); everything downstream is ``Q * kk``. Keys beyond ``radius`` are invalid.
    """
    d2 = d2.masked_fill(~k_mask.unsqueeze(1), math.inf)
    kk = min(k, d2.shape[-1])
    if kk == 0:
        shape = (*d2.shape[:2], 0)
        return torch.zeros(shape, dtype=torch.long, device=d2.device), torch.zeros(shape, dtype=torch.bool)
    dist, idx = torch.topk(d2, kk, dim=-1, largest=False)
    valid = torch.isfinite(dist)
    if radius is not None:
        valid &= dist <= radius * radius
    return idx, valid


class MaskedAttention(nn.Module):
    """Multi-head attention of ``G`` queries over ``S`` per-item keys/values, with a key mask.

    ``q [..., G, D]``, ``kv [..., S, D]`` (already carrying any relative encoding), ``valid [..., S]``
    (None: all valid) -> ``[..., G, D]``. A query with no valid key gets a zero output (no NaN).
    ``attend_projected`` takes keys/values already projected (``[..., S, 2D]``, gathered neighbours of
    several queries per item); ``attend_gathered`` takes them unprojected (one query per item).
    """

    def __init__(self, dim: int, heads: int):
        super().__init__()
        self.heads = heads
        self.q = nn.Linear(dim, dim)
        self.kv = nn.Linear(dim, 2 * dim)
        self.out = nn.Linear(dim, dim)

    def forward(self, q: Tensor, kv: Tensor, valid: Tensor | None) -> Tensor:
        return self.attend_projected(q, self.kv(kv), valid)

    def attend_projected(self, q: Tensor, kv: Tensor, valid: Tensor | None, rel: Tensor | None = None,
                         rel_weight: Tensor | None = None) -> Tensor:
        """``q [..., G, D]`` may lack leading dims of ``kv`` (queries shared by every item, projected once).
        ``rel [..., S, H]`` with ``rel_weight [2D, H]``: keys/values are ``kv + rel @ rel_weight.T``,
        applied without building that ``[..., S, 2D]`` sum: the key part is folded into the queries
        (q . W_k r = (W_k^T q) . r) and the value part applied after pooling (sum w W_v r = W_v sum w r),
        which costs ``heads * H`` per (query, key) instead of ``H * 2D``. ``valid=None``: every key valid.

        Scores are laid out ``[..., G, h, S]``; one query takes an elementwise product (no batched
        matmul of 1-row matrices, no head-major copy of the keys), and the STPE terms fold queries and
        heads into one matrix dimension (no copy of ``rel`` per head or per query).
        """
        h = self.heads
        qp = self.q(q)
        if qp.dim() < kv.dim():  # queries shared by every item (e.g. the K anchor queries): project once
            qp = qp.expand(*kv.shape[:-2], *qp.shape[-2:])
        *lead, g, d = qp.shape
        s = kv.shape[-2]
        c = d // h
        qh = qp.view(*lead, g, h, c) * (1.0 / math.sqrt(c))
        k, v = kv.view(*lead, s, 2, h, c).unbind(-3)
        if g == 1:
            scores = (qh * k).sum(-1).transpose(-1, -2).unsqueeze(-3)
        else:
            scores = torch.matmul(qh.transpose(-2, -3), k.permute(*range(len(lead)), -2, -1, -3)).transpose(-2, -3)
        if rel is not None:
            w_k, w_v = rel_weight.view(2, h, c, -1).unbind(0)
            q_rel = torch.einsum("...ghc,hcr->...ghr", qh, w_k).reshape(*lead, g * h, -1)
            scores = scores + torch.matmul(q_rel, rel.transpose(-1, -2)).view(*lead, g, h, s)
        w = masked_softmax(scores, None if valid is None else valid.unsqueeze(-2).unsqueeze(-2))  # [..., G, h, S]
        if g == 1:
            out = (w.squeeze(-3).transpose(-1, -2).unsqueeze(-1) * v).sum(-3).unsqueeze(-3)
        else:
            out = torch.matmul(w.transpose(-2, -3), v.transpose(-2, -3)).transpose(-2, -3)  # [..., G, h, c]
        if rel is not None:
            pooled = torch.matmul(w.reshape(*lead, g * h, s), rel).view(*lead, g, h, -1)
            out = out + torch.einsum("...ghr,hcr->...ghc", pooled, w_v)
        out = self.out(out.reshape(*lead, g, d))
        if valid is None:
            return out
        return out * valid.any(-1, keepdim=True).unsqueeze(-1).to(out.dtype)

    def attend_gathered(self, q: Tensor, x: Tensor, valid: Tensor, rel: Tensor | None = None,
                        rel_weight: Tensor | None = None) -> Tensor:
        """``attend_projected(q, self.kv(x), ...)`` with the key/value projection moved off the keys:
        q . (W_k x_j + b_k) = (W_k^T q) . x_j + const (softmax drops the constant) and
        sum_j w_j (W_v x_j + b_v) = W_v (sum_j w_j x_j) + b_v. For ``x [..., S, D]`` gathered per query
        (neighbours: ``S`` rows per query) it reads ``D`` floats per key instead of projected ``2D``, and
        every product is a batched matmul over queries x heads; ``valid`` must mark a key per query
        that has any (others are zeroed, as in ``attend_projected``)."""
        h = self.heads
        *lead, g, d = q.shape
        s = x.shape[-2]
        c = d // h
        w_k, w_v = self.kv.weight.view(2, h, c, d).unbind(0)
        b_v = self.kv.bias.view(2, h, c)[1]
        qh = self.q(q).view(*lead, g, h, c) * (1.0 / math.sqrt(c))
        qk = torch.einsum("...ghc,hcd->...ghd", qh, w_k).reshape(*lead, g * h, d)
        scores = torch.matmul(qk, x.transpose(-1, -2))  # [..., G*h, S]
        if rel is not None:
            rw_k, rw_v = rel_weight.view(2, h, c, -1).unbind(0)
            q_rel = torch.einsum("...ghc,hcr->...ghr", qh, rw_k).reshape(*lead, g * h, -1)
            scores = scores + torch.matmul(q_rel, rel.transpose(-1, -2))
        w = masked_softmax(scores, valid.unsqueeze(-2))
        out = torch.einsum("...ghd,hcd->...ghc", torch.matmul(w, x).view(*lead, g, h, d), w_v) + b_v
        if rel is not None:
            out = out + torch.einsum("...ghr,hcr->...ghc", torch.matmul(w, rel).view(*lead, g, h, -1), rw_v)
        out = self.out(out.reshape(*lead, g, d))
        return out * valid.any(-1, keepdim=True).unsqueeze(-1).to(out.dtype)


def masked_softmax(scores: Tensor, valid: Tensor | None) -> Tensor:
    """Softmax over the last dimension with invalid entries (``valid`` broadcasts, False) at zero weight; a slice with
    no valid entry is all zeros. Written out because torch's CPU softmax is slow on the short (6-16 keys)
    dimensions of neighbour and mode attention (docs/design.md)."""
    if valid is not None:
        scores = scores.masked_fill(~valid, NEG)
    e = torch.exp((scores - scores.amax(-1, keepdim=True)).clamp_min(EXP_FLOOR))
    if valid is not None:
        e = e * valid
    return e / e.sum(-1, keepdim=True).clamp_min(1e-30)


class AttentionBlock(nn.Module):
    """Pre-norm residual attention (+ feed-forward unless ``ffn=False``): ``x [..., G, D]`` attends to
    ``kv [..., S, D]``."""

    def __init__(self, dim: int, heads: int, ffn_mult: int, ffn: bool = True, rel_dim: int | None = None):
        super().__init__()
        self.norm_q = nn.LayerNorm(dim)
        self.norm_kv = nn.LayerNorm(dim)
        self.attn = MaskedAttention(dim, heads)
        self.norm_ff = nn.LayerNorm(dim) if ffn else None
        self.ff = MLP(dim, dim, hidden=ffn_mult * dim) if ffn else None
        # last layer of the STPE MLP, folded into this block's key/value projection (see STPE)
        self.rel = nn.Linear(rel_dim, 2 * dim, bias=False) if rel_dim else None

    def _finish(self, x: Tensor, a: Tensor) -> Tensor:
        x = x + a
        return x + self.ff(self.norm_ff(x)) if self.ff is not None else x

    def forward(self, x: Tensor, kv: Tensor, valid: Tensor | None) -> Tensor:
        return self._finish(x, self.attn(self.norm_q(x), self.norm_kv(kv), valid))

    def forward_neighbours(self, x: Tensor, src: Tensor, idx: Tensor, valid: Tensor, rel: Tensor | None) -> Tensor:
        """``x [B, Q, G, D]`` attends to rows ``idx [B, Q, k]`` of ``src [B, S, D]`` with keys/values
        W(LN(F_j) + delta_ij), ``delta`` the STPE hidden ``rel [B, Q, k, H]`` (folded, see
        ``attend_projected``). One query per object (``G = 1``): the normalised rows are gathered and
        projected through the query (``attend_gathered``); several: ``src`` is projected once (``S``
        rows), then gathered. Both equal projecting the ``Q * k`` gathered rows."""
        w_rel = self.rel.weight if rel is not None and self.rel is not None else None
        rel = rel if w_rel is not None else None
        if x.shape[-2] == 1:
            out = self.attn.attend_gathered(self.norm_q(x), gather(self.norm_kv(src), idx), valid, rel, w_rel)
        else:
            out = self.attn.attend_projected(self.norm_q(x), gather(self.attn.kv(self.norm_kv(src)), idx), valid, rel, w_rel)
        return self._finish(x, out)
