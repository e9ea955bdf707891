"""Eq. 5: L layers of neighbour-limited cross- then self-attention, for both branches in parallel.

Proposal i attends to its top-k tracklets (cross) then its top-k proposals (self); tracklet i to its
top-k proposals then top-k tracklets. Keys/values are F_j + delta_ij (STPE, Eq. 4), computed once
per neighbour set and shared by the layers. Memory is ``O((M + N) * k * D)``.
"""

from dataclasses import dataclass

import torch
from torch import Tensor, nn

from .config import ModelConfig
from .layers import AttentionBlock, gather, neighbours, square_distances
from .objects import Objects
from .stpe import STPE, stpe_hidden_dim


@dataclass
class NeighbourSet:
    """Neighbours of each query: ``idx/valid [B, Q, k]`` and STPE hidden ``delta [B, Q, k, H]`` (None: stpe off)."""

    idx: Tensor
    valid: Tensor
    delta: Tensor | None


class InteractionLayer(nn.Module):
    def __init__(self, cfg: ModelConfig):
        super().__init__()
        rel = stpe_hidden_dim(cfg) if cfg.stpe else None
        a = lambda: AttentionBlock(cfg.dim, cfg.heads, cfg.ffn_mult, rel_dim=rel)  # noqa: E731
        self.det_cross, self.det_self, self.trk_cross, self.trk_self = a(), a(), a(), a()

    @staticmethod
    def _attend(block: AttentionBlock, x: Tensor, src: Tensor, ns: NeighbourSet) -> Tensor:
        return block.forward_neighbours(x.unsqueeze(-2), src, ns.idx, ns.valid, ns.delta).squeeze(-2)

    def forward(self, f_det: Tensor, f_trk: Tensor, sets: dict[str, NeighbourSet]) -> tuple[Tensor, Tensor]:
        d = self._attend(self.det_cross, f_det, f_trk, sets["dt"])
        t = self._attend(self.trk_cross, f_trk, f_det, sets["td"])
        d = self._attend(self.det_self, d, d, sets["dd"])
        t = self._attend(self.trk_self, t, t, sets["tt"])
        return d, t


class Interaction(nn.Module):
    """``f_det [B, N, D]``, ``f_trk [B, M, D]`` -> context features ``F^p'``, ``F^t'`` (same shapes)."""

    def __init__(self, cfg: ModelConfig):
        super().__init__()
        self.layers = nn.ModuleList(InteractionLayer(cfg) for _ in range(cfg.num_layers))
        self.stpe = STPE(cfg) if cfg.stpe else None
        self.cfg = cfg

    def neighbour_sets(self, det: Objects, trk: Objects) -> dict[str, NeighbourSet]:
        """'dt': proposals <- tracklets, 'td', 'dd', 'tt' likewise. The STPE of all four sets is one
        call over their pairs concatenated (the pairs are few; per-call overhead is what costs)."""
        c = self.cfg
        d2 = square_distances(det.xy, trk.xy)
        pairs = {"dt": (det, trk, d2), "td": (trk, det, d2.transpose(1, 2)),
                 "dd": (det, det, square_distances(det.xy, det.xy)), "tt": (trk, trk, square_distances(trk.xy, trk.xy))}
        found = {}
        for name, (q, k, d) in pairs.items():
            idx, valid = neighbours(d, k.mask, c.neighbours, c.radius)
            found[name] = (idx, valid & q.mask.unsqueeze(-1))
        deltas: dict[str, Tensor] = {}
        if self.stpe is not None:
            pose = {"d": det.pose, "t": trk.pose}  # by the letters of a set's name: query's, then key's
            by_k: dict[int, list[str]] = {}
            for name, (idx, _) in found.items():
                by_k.setdefault(idx.shape[-1], []).append(name)
            for names in by_k.values():
                q_pose = torch.cat([pose[n[0]] for n in names], 1).unsqueeze(2)
                q_t = torch.cat([pairs[n][0].t for n in names], 1).unsqueeze(2)
                k_pose = torch.cat([gather(pose[n[1]], found[n][0]) for n in names], 1)
                k_t = torch.cat([gather(pairs[n][1].t, found[n][0]) for n in names], 1)
                sizes = [found[n][0].shape[1] for n in names]
                for n, delta in zip(names, self.stpe(q_pose, q_t, k_pose, k_t).split(sizes, dim=1)):
                    deltas[n] = delta
        return {n: NeighbourSet(idx, valid, deltas.get(n)) for n, (idx, valid) in found.items()}

    def forward(self, f_det: Tensor, f_trk: Tensor, sets: dict[str, NeighbourSet]) -> tuple[Tensor, Tensor]:
        for layer in self.layers:
            f_det, f_trk = layer(f_det, f_trk, sets)
        return f_det, f_trk
