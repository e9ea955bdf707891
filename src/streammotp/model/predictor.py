"""Dual-stream GMM predictor (paper III-D, Eq. 7-9).

Each agent decodes K modes from queries Q^l = I + phi(A_T) + phi(x_T^{l-1}) (learnable intention
embedding, sinusoidal-encoded anchor endpoint and previous-layer endpoint, Eq. 7). Reading of the
paper: the content I + phi(A_T) is carried and updated from layer to layer (as in MTR), and
phi(x_T^{l-1}) is re-added at every layer with x_T^0 = A_T. Each decoder layer: cross-attention to
the agent's context (its own context feature and its neighbours', with STPE: the temporal and
social dimensions), then (dual stream, Eq. 9) cross-attention to the auxiliary tokens F_Yt, then
self-attention among the K modes and one feed-forward, then a GMM head per step. Everything is in the agent's frame. Each layer's means are offsets from the straight path to the
previous endpoint; endpoints are not detached, so every layer's head gets gradient.
"""

import torch
from torch import Tensor, nn

from .config import ModelConfig
from .layers import MLP, AttentionBlock, sinusoidal
from .stpe import stpe_hidden_dim

GMM_DIMS = 5  # mu x, mu y, log sigma x, log sigma y, rho


class PointEncoding(nn.Module):
    """phi: sinusoidal encoding of agent-frame points ``[..., 2]`` (metres) followed by an MLP."""

    def __init__(self, cfg: ModelConfig, extra: int = 0):
        super().__init__()
        self.cfg = cfg
        self.mlp = MLP(4 * cfg.num_freqs + extra, cfg.dim)

    def forward(self, xy: Tensor, extra: Tensor | None = None) -> Tensor:
        e = sinusoidal(xy / self.cfg.pos_scale, self.cfg.num_freqs)
        if extra is not None:
            e = torch.cat([e, extra], -1)
        return self.mlp(e)


class DecoderLayer(nn.Module):
    def __init__(self, cfg: ModelConfig, horizon: int, aux: bool):
        super().__init__()
        d = cfg.dim
        self.pos = PointEncoding(cfg)
        rel = stpe_hidden_dim(cfg) if cfg.stpe else None
        self.ctx_attn = AttentionBlock(d, cfg.heads, cfg.ffn_mult, ffn=False, rel_dim=rel)
        self.aux_attn = AttentionBlock(d, cfg.heads, cfg.ffn_mult, ffn=False) if aux else None
        self.self_attn = AttentionBlock(d, cfg.heads, cfg.ffn_mult)
        self.head = MLP(d, horizon * GMM_DIMS + 1, hidden=2 * d)
        self.horizon = horizon
        self.cfg = cfg
        self.register_buffer("path", torch.arange(1, horizon + 1, dtype=torch.float32) / cfg.future_len,
                             persistent=False)

    def forward(self, h: Tensor, prev_end: Tensor, ctx: Tensor, ctx_idx: Tensor, ctx_valid: Tensor,
                ctx_rel: Tensor | None, aux: Tensor | None, aux_valid: Tensor | None,
                prior: Tensor | None = None) -> tuple[Tensor, Tensor, Tensor]:
        """``h [B, A, K, D]``, ``prev_end [B, A, K, 2]`` (first layer: ``[K, D]``, ``[K, 2]``), context rows ``ctx_idx [B, A, c]`` of
        ``ctx [B, S, D]`` -> h, gmm ``[B, A, K, T, 5]``, logit ``[B, A, K]``. ``prior [B, A, K, T, 2]``
        (motion prior, zero for modes without one): the means are offsets from it, and ``prev_end`` is an
        endpoint relative to it."""
        q = h + self.pos(prev_end)
        # STPE of the context tokens is per (agent, token): shared by the K queries.
        q = self.ctx_attn.forward_neighbours(q, ctx, ctx_idx, ctx_valid, ctx_rel)
        if self.aux_attn is not None and aux is not None:
            q = self.aux_attn(q, aux, aux_valid)
        q = self.self_attn(q, q, None)
        out = self.head(q)
        gmm = out[..., :-1].unflatten(-1, (self.horizon, GMM_DIMS))
        c = self.cfg
        # Means are offsets from the straight path to the previous endpoint (the anchor at layer 1).
        mu = self.path.to(gmm.dtype).unsqueeze(-1) * prev_end.unsqueeze(-2) + gmm[..., :2] * c.pos_scale
        if prior is not None:
            mu = mu + prior
        log_sigma = gmm[..., 2:4].clamp(c.log_sigma_min, c.log_sigma_max)
        rho = 0.95 * torch.tanh(gmm[..., 4:5])
        return q, torch.cat([mu, log_sigma, rho], -1), out[..., -1]


class GMMPredictor(nn.Module):
    """K-mode GMM decoder for one branch with ``horizon`` steps (Tf proposals, Tf+1 tracklets)."""

    def __init__(self, cfg: ModelConfig, horizon: int, aux: bool):
        super().__init__()
        self.intention = nn.Parameter(torch.randn(cfg.num_modes, cfg.dim) * 0.1)
        self.anchor_enc = PointEncoding(cfg)
        self.layers = nn.ModuleList(DecoderLayer(cfg, horizon, aux) for _ in range(cfg.pred_layers))
        self.cfg = cfg
        self.register_buffer("mode_prior", torch.arange(cfg.num_modes) < cfg.n_prior_modes, persistent=False)

    def forward(self, ctx: Tensor, ctx_idx: Tensor, ctx_valid: Tensor, ctx_rel: Tensor | None, anchors: Tensor,
                agent_mask: Tensor, aux: Tensor | None = None, aux_valid: Tensor | None = None,
                prior: Tensor | None = None) -> tuple[Tensor, Tensor]:
        """Context features ``ctx [B, A, D]``, each agent's context tokens = its neighbours ``ctx_idx
        [B, A, c]`` (itself included) with STPE hidden ``ctx_rel``; ``anchors [K, 2]`` -> gmm
        ``[B, A, K, T, 5]``, logits ``[B, A, K]``. With a motion ``prior [B, A, T, 2]`` (agent frame)
        all modes but the last ``model.free_modes`` are residuals over it (their anchors are endpoints relative
        to the prior's, their means offsets from the prior: a head that outputs zeros and zero anchors give
        exactly the prior); the other modes stay absolute, so the K modes can still cover a stop or a
        turn that a residual around a fast CV path cannot reach."""
        anchors = anchors.to(ctx.dtype)
        # The first layer's queries are the same K for every agent ([K, D]): they are normalised and
        # projected once; its context attention makes them per agent ([B, A, K, D]).
        h = self.intention + self.anchor_enc(anchors)
        end = anchors
        if prior is not None:
            prior = prior.unsqueeze(-3) * self.mode_prior.to(prior.dtype)[:, None, None]  # [B, A, K, T, 2]
        if aux_valid is not None:
            aux_valid = aux_valid & agent_mask.unsqueeze(-1)
        ctx_valid = ctx_valid & agent_mask.unsqueeze(-1)
        gmm = logit = None
        for layer in self.layers:
            h, gmm, logit = layer(h, end, ctx, ctx_idx, ctx_valid, ctx_rel, aux, aux_valid, prior)
            end = gmm[..., -1, :2] if prior is None else gmm[..., -1, :2] - prior[..., -1, :]
        m = agent_mask.to(gmm.dtype)
        return gmm * m[..., None, None, None], logit * m[..., None]


class AuxiliaryTokens(nn.Module):
    """Eq. 8: F_Yt = MLP(PE(A^T Y_t)): the tracklet branch's overlapping Tf steps, mapped to proposals.

    ``mapped [B, N, K, Tf, 2]`` (tracklet modes re-expressed in each proposal's frame, weighted by the
    association), ``mass [B, N]`` (the association's total weight on real tracklets). Returns tokens
    ``[B, N, K*Tf, D]`` (``dual_tokens=step``: one token per mode and step, as printed) or
    ``[B, N, K, D]`` (``mode``: the steps of a mode pooled into one token).
    """

    def __init__(self, cfg: ModelConfig, horizon: int):
        super().__init__()
        self.cfg = cfg
        if cfg.dual_tokens == "step":
            self.enc = PointEncoding(cfg, extra=1)
            self.step_emb = nn.Parameter(torch.zeros(horizon, cfg.dim))
        else:
            self.enc = MLP(horizon * 4 * cfg.num_freqs + 1, cfg.dim)

    def forward(self, mapped: Tensor, mass: Tensor) -> Tensor:
        b, n, k, t, _ = mapped.shape
        m = mass[:, :, None, None, None].expand(b, n, k, t, 1)
        if self.cfg.dual_tokens == "step":
            tok = self.enc(mapped, m) + self.step_emb
            return tok.reshape(b, n, k * t, -1)
        e = sinusoidal(mapped / self.cfg.pos_scale, self.cfg.num_freqs).flatten(-2)
        return self.enc(torch.cat([e, mass[:, :, None, None].expand(b, n, k, 1)], -1))
