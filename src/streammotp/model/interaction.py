"""Eq. 5: L layers of neighbour-limited cross- then self-attention, for both branches in parallel.

Proposal i attends to its top-k tracklets (cross) then its top-k proposals (self); tracklet i to its
top-k proposals then top-k tracklets. Keys/values are F_j + delta_ij (STPE, Eq. 4), computed once
per neighbour set and shared by the layers. Memory is ``O((M + N) * k * D)``.
"""

from dataclasses import dataclass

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


def neighbour_set(q: Objects, k: Objects, d2: Tensor, stpe: STPE | None, cfg: ModelConfig) -> NeighbourSet:
    """Neighbours of ``q`` among ``k`` from their squared distances ``d2 [B, Q, S]``."""
    idx, valid = neighbours(d2, k.mask, cfg.neighbours, cfg.radius)
    valid = valid & q.mask.unsqueeze(-1)
    delta = None
    if stpe is not None:
        delta = stpe(q.pose.unsqueeze(2), q.t.unsqueeze(2), gather(k.pose, idx), gather(k.t, idx))
    return NeighbourSet(idx, valid, delta)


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
        """'dt': proposals <- tracklets, 'td', 'dd', 'tt' likewise."""
        c, st = self.cfg, self.stpe
        d2 = square_distances(det.xy, trk.xy)
        return {"dt": neighbour_set(det, trk, d2, st, c), "td": neighbour_set(trk, det, d2.transpose(1, 2), st, c),
                "dd": neighbour_set(det, det, square_distances(det.xy, det.xy), st, c),
                "tt": neighbour_set(trk, trk, square_distances(trk.xy, trk.xy), st, c)}

    def forward(self, f_det: Tensor, f_trk: Tensor, sets: dict[str, NeighbourSet]) -> tuple[Tensor, Tensor]:
        for layer in self.layers:
            f_det, f_trk = layer(f_det, f_trk, sets)
        return f_det, f_trk
