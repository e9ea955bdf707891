"""Building blocks: MLP, sinusoidal encoding, neighbour search, masked multi-head attention."""

import math

import torch
from torch import Tensor, nn

_NEG = -1e9


class MLP(nn.Sequential):
    """Linear -> ReLU -> Linear (optionally more hidden layers)."""

    def __init__(self, d_in: int, d_out: int, hidden: int | None = None, layers: int = 2):
        hidden = hidden or d_out
        mods: list[nn.Module] = []
        d = d_in
        for _ in range(layers - 1):
            mods += [nn.Linear(d, hidden), nn.ReLU()]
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


def neighbours(
    q_xy: Tensor, k_xy: Tensor, k_mask: Tensor, k: int, radius: float | None
) -> tuple[Tensor, Tensor]:
    """Indices ``[B, Q, kk]`` of the ``kk = min(k, S)`` nearest valid keys of each query, and their validity.

    ``q_xy [B, Q, 2]``, ``k_xy [B, S, 2]`` (float64), ``k_mask [B, S]``. Only the distance matrix is
    quadratic (scalars); everything downstream is ``Q * kk``. Keys beyond ``radius`` are invalid.
    """
    d2 = (q_xy.unsqueeze(2) - k_xy.unsqueeze(1)).square().sum(-1)
    d2 = d2.masked_fill(~k_mask.unsqueeze(1), math.inf)
    kk = min(k, k_xy.shape[1])
    if kk == 0:
        shape = (*q_xy.shape[:2], 0)
        return torch.zeros(shape, dtype=torch.long, device=q_xy.device), torch.zeros(shape, dtype=torch.bool)
    dist, idx = torch.topk(d2, kk, dim=-1, largest=False)
    valid = torch.isfinite(dist)
    if radius is not None:
        valid &= dist <= radius * radius
    return idx, valid


class MaskedAttention(nn.Module):
    """Multi-head attention of ``G`` queries over ``S`` per-item keys/values, with a key mask.

    ``q [..., G, D]``, ``kv [..., S, D]`` (already carrying any relative encoding), ``valid [..., S]``
    -> ``[..., G, D]``. A query with no valid key gets a zero output (no NaN). ``attend_projected``
    takes keys/values already projected (``[..., S, 2D]``), for neighbour attention.
    """

    def __init__(self, dim: int, heads: int):
        super().__init__()
        self.heads = heads
        self.q = nn.Linear(dim, dim)
        self.kv = nn.Linear(dim, 2 * dim)
        self.out = nn.Linear(dim, dim)

    def forward(self, q: Tensor, kv: Tensor, valid: Tensor) -> Tensor:
        return self.attend_projected(q, self.kv(kv), valid)

    def attend_projected(self, q: Tensor, kv: Tensor, valid: Tensor, rel: Tensor | None = None,
                         rel_weight: Tensor | None = None) -> Tensor:
        """``rel [..., S, H]`` with ``rel_weight [2D, H]``: keys/values are ``kv + rel @ rel_weight.T``,
        applied without building that ``[..., S, 2D]`` sum: the key part is folded into the queries
        (q . W_k r = (W_k^T q) . r) and the value part applied after pooling (sum w W_v r = W_v sum w r),
        which costs ``heads * H`` per (query, key) instead of ``H * 2D``."""
        h = self.heads
        *lead, g, d = q.shape
        s = kv.shape[-2]
        c = d // h
        qh = self.q(q).view(*lead, g, h, c)
        k, v = kv.view(*lead, s, 2, h, c).unbind(-3)
        scores = torch.einsum("...ghc,...shc->...hgs", qh, k)
        if rel is not None:
            w_k, w_v = rel_weight.view(2, h, c, -1).unbind(0)
            scores = scores + torch.einsum("...hgr,...sr->...hgs", torch.einsum("...ghc,hcr->...hgr", qh, w_k), rel)
        scores = scores / math.sqrt(c)
        m = valid.unsqueeze(-2).unsqueeze(-2)
        w = torch.softmax(scores.masked_fill(~m, _NEG), dim=-1) * m
        out = torch.einsum("...hgs,...shc->...ghc", w, v)
        if rel is not None:
            out = out + torch.einsum("...hgr,hcr->...ghc", torch.einsum("...hgs,...sr->...hgr", w, rel), w_v)
        out = out.reshape(*lead, g, d)
        return self.out(out) * valid.any(-1, keepdim=True).unsqueeze(-1).to(out.dtype)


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

    def forward(self, x: Tensor, kv: Tensor, valid: Tensor) -> Tensor:
        return self._finish(x, self.attn(self.norm_q(x), self.norm_kv(kv), valid))

    def forward_neighbours(self, x: Tensor, src: Tensor, idx: Tensor, valid: Tensor, rel: Tensor | None) -> Tensor:
        """``x [B, Q, G, D]`` attends to rows ``idx [B, Q, k]`` of ``src [B, S, D]`` with keys/values
        W(LN(F_j) + delta_ij): ``src`` is projected once (``S`` rows), then gathered, plus the
        projected STPE hidden ``rel [B, Q, k, H]``; equal to projecting the ``Q * k`` gathered rows."""
        kv = gather(self.attn.kv(self.norm_kv(src)), idx)
        w_rel = self.rel.weight if rel is not None and self.rel is not None else None
        return self._finish(x, self.attn.attend_projected(self.norm_q(x), kv, valid, rel if w_rel is not None else None,
                                                          w_rel))
