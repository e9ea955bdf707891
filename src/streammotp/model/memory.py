"""Memory bank: per-track FIFO of the last F latent features (paper III-A), its ego alignment (Eq. 2),
fusion into tracklet features (Eq. 3), and the FIFO write.

State (batch ``[B]``, ``S`` track slots, ``F`` entries, newest last), see docs/KEYS.md:
``mem [B, S, F, D]``, ``mem_mask [B, S, F]``, ``mem_ego [B, S, F, 3]`` (ego pose at write time),
``mem_t [B, S, F]`` (time of the entry), ``mem_id [B, S]`` (owning track id, -1 = free).
"""

import torch
from tensordict import TensorDict, TensorDictBase
from torch import Tensor, nn

from .config import ModelConfig
from .layers import MLP, AttentionBlock
from .stpe import relative_features

STATE_KEYS = ("mem", "mem_mask", "mem_ego", "mem_t", "mem_id")


def empty_state(batch: int, slots: int, cfg: ModelConfig, device: torch.device | None = None) -> TensorDict:
    """A cleared memory bank, ``[B]`` TensorDict with the keys above."""
    f, d = cfg.memory_len, cfg.dim
    return TensorDict(
        {
            "mem": torch.zeros(batch, slots, f, d, device=device),
            "mem_mask": torch.zeros(batch, slots, f, dtype=torch.bool, device=device),
            "mem_ego": torch.zeros(batch, slots, f, 3, dtype=torch.float64, device=device),
            "mem_t": torch.zeros(batch, slots, f, dtype=torch.float64, device=device),
            "mem_id": torch.full((batch, slots), -1, dtype=torch.long, device=device),
        },
        batch_size=[batch],
    )


def reset_state(state: TensorDictBase | None, is_init: Tensor, batch: int, slots: int,
                cfg: ModelConfig) -> TensorDict:
    """The state to use at this frame: cleared where ``is_init [B, 1]`` (or when absent)."""
    if state is None:
        return empty_state(batch, slots, cfg, device=is_init.device)
    missing = [k for k in STATE_KEYS if k not in state.keys()]
    if missing:
        raise KeyError(f"model state is missing state/{missing[0]} (see docs/KEYS.md)")
    if state.get("mem").shape[-2:] != (cfg.memory_len, cfg.dim) or state.get("mem_id").shape[-1] != slots:
        raise ValueError(f"state/mem has shape {tuple(state.get('mem').shape)}; expected "
                         f"[B, {slots}, {cfg.memory_len}, {cfg.dim}] (memory_len, dim or max_objects changed?)")
    init = is_init.reshape(batch).bool()
    if not init.any():
        return TensorDict({k: state.get(k) for k in STATE_KEYS}, batch_size=[batch])
    fresh = empty_state(batch, slots, cfg, device=is_init.device)
    out = {}
    for k in STATE_KEYS:
        v, z = state.get(k), fresh.get(k)
        m = init.view(batch, *([1] * (v.dim() - 1)))
        out[k] = torch.where(m, z, v)
    return TensorDict(out, batch_size=[batch])


def match_slots(ids: Tensor, valid: Tensor, mem_id: Tensor) -> tuple[Tensor, Tensor]:
    """For each id ``[B, Q]`` the memory slot ``[B, Q]`` holding it and whether one does."""
    eq = (ids.unsqueeze(-1) == mem_id.unsqueeze(-2)) & (mem_id >= 0).unsqueeze(-2) & valid.unsqueeze(-1)
    return eq.float().argmax(-1), eq.any(-1)


def read_memory(state: TensorDictBase, ids: Tensor, valid: Tensor) -> tuple[Tensor, Tensor, Tensor, Tensor]:
    """Memory of the tracks ``ids [B, M]``: features ``[B, M, F, D]``, mask, ego ``[B, M, F, 3]``, t."""
    slot, has = match_slots(ids, valid, state.get("mem_id"))

    def take(x: Tensor) -> Tensor:
        return torch.gather(x, 1, slot.view(*slot.shape, *([1] * (x.dim() - 2))).expand(*slot.shape, *x.shape[2:]))

    mask = take(state.get("mem_mask")) & has.unsqueeze(-1)
    return (take(state.get("mem")) * mask.unsqueeze(-1), mask, take(state.get("mem_ego")) * mask.unsqueeze(-1),
            take(state.get("mem_t")) * mask)


class MemoryFusion(nn.Module):
    """Eq. 2-3: M = alpha * LN(M~) + beta with (alpha, beta) = MLP(E_t - E_s); F_t = F~_t + MHCA(F~_t, M).

    The ego difference is the pose of the entry's ego ``E_s`` in the current ego frame ``E_t`` plus the
    time gap (the same relative features as STPE), so the alignment is invariant to the scene's pose.
    """

    def __init__(self, cfg: ModelConfig):
        super().__init__()
        self.norm = nn.LayerNorm(cfg.dim, elementwise_affine=False)
        self.affine = MLP(5, 2 * cfg.dim)
        self.attn = AttentionBlock(cfg.dim, cfg.heads, cfg.ffn_mult)
        self.cfg = cfg

    def forward(self, f_trk: Tensor, mem: Tensor, mem_mask: Tensor, mem_ego: Tensor, mem_t: Tensor,
                ego: Tensor, now: Tensor) -> Tensor:
        """``f_trk [B, M, D]``, memory ``[B, M, F, ...]``, ``ego [B, 3]``, ``now [B]`` -> ``[B, M, D]``."""
        rel = relative_features(ego[:, None, None], now[:, None, None], mem_ego, mem_t, self.cfg)
        alpha, beta = self.affine(rel).chunk(2, dim=-1)
        aligned = (1.0 + alpha) * self.norm(mem) + beta
        out = self.attn(f_trk.unsqueeze(-2), aligned, mem_mask).squeeze(-2)
        return torch.where(mem_mask.any(-1, keepdim=True), out, f_trk)


def write_memory(state: TensorDictBase, feat: Tensor, ids: Tensor, valid: Tensor, ego: Tensor, now: Tensor,
                 cfg: ModelConfig) -> TensorDict:
    """FIFO write: append ``feat [B, N, D]`` to the memory of track ``ids [B, N]`` -> new state.

    Slot ``j`` of the new state belongs to proposal ``j``'s track (its FIFO shifted by one, the new
    feature last). Tracks not seen this frame keep their memory, moved into the free slots in slot
    order, until their newest entry is older than ``memory_max_age_s`` or slots run out.
    Gradients flow from later frames into ``feat`` (the write is not detached).
    """
    b, s = state.get("mem_id").shape
    f = cfg.memory_len
    n = feat.shape[1]
    if n != s:
        raise ValueError(f"memory has {s} slots but the frame has {n} detection slots")
    if f == 0:
        return empty_state(b, s, cfg, device=feat.device)
    has_id = valid & (ids >= 0)
    old_mem, old_mask, old_ego, old_t = read_memory(state, ids, has_id)
    new = {
        "mem": torch.cat([old_mem[:, :, 1:], feat.unsqueeze(2)], dim=2),
        "mem_mask": torch.cat([old_mask[:, :, 1:], has_id.unsqueeze(2)], dim=2),
        "mem_ego": torch.cat([old_ego[:, :, 1:], ego[:, None, None].expand(b, n, 1, 3)], dim=2),
        "mem_t": torch.cat([old_t[:, :, 1:], now[:, None, None].expand(b, n, 1)], dim=2),
        "mem_id": torch.where(has_id, ids, torch.full_like(ids, -1)),
    }
    new["mem"] = new["mem"] * has_id[:, :, None, None]
    new["mem_mask"] &= has_id.unsqueeze(-1)

    mem_id = state.get("mem_id")
    newest_t = state.get("mem_t")[..., -1]
    seen = (mem_id.unsqueeze(-1) == ids.masked_fill(~has_id, -2).unsqueeze(-2)).any(-1)
    fresh = (now.unsqueeze(-1) - newest_t) <= cfg.memory_max_age_s
    carry = (mem_id >= 0) & ~seen & fresh & state.get("mem_mask").any(-1)
    free = ~has_id
    carry_rank = torch.cumsum(carry.long(), -1) - 1
    free_rank = torch.cumsum(free.long(), -1) - 1
    # source[b, r] = old slot of the r-th carried track (s = none)
    source = torch.full((b, s + 1), s, dtype=torch.long, device=feat.device)
    source.scatter_(1, torch.where(carry, carry_rank, torch.full_like(carry_rank, s)), torch.arange(s, device=feat.device).expand(b, s))
    src = torch.where(free, source[:, :s].gather(1, free_rank.clamp_min(0)), torch.full_like(free_rank, s))
    take = src < s
    src_c = src.clamp_max(s - 1)
    for k in STATE_KEYS:
        old = state.get(k)
        moved = torch.gather(old, 1, src_c.view(b, s, *([1] * (old.dim() - 2))).expand_as(old))
        m = take.view(b, s, *([1] * (old.dim() - 2)))
        new[k] = torch.where(m, moved, new[k])
    return TensorDict(new, batch_size=[b])
