"""The StreamMOTP step as TensorDict modules: ``StreamMOTPCore`` (frame t + state -> ``out/*``) then
``MemoryWriter`` (``out/feat_det`` + ``det/id`` -> ``("next", "state")``), chained in ``StreamMOTP.step``.

The split lets the online tracker run the core, decide ids from ``out/log_plan``, set ``det/id``
and then run the writer; training runs both with ``det/id = det/gt_inst``. Batch shape ``[B]``.
"""


import math

import torch
from tensordict import TensorDictBase
from tensordict.nn import TensorDictModuleBase, TensorDictSequential
from torch import Tensor, nn

from streammotp.config_types import build

from .anchors import default_anchors
from .config import ModelConfig
from .encoder import Encoder
from .geo_affinity import GeoAffinity, predicted_position
from .geometry import rotate
from .interaction import Interaction
from .memory import MemoryFusion, STATE_KEYS, read_memory, reset_state, write_memory
from .motion_prior import cv_path, proposal_velocity, tracklet_velocity
from .mot_head import MOTHead, hard_association
from .objects import Objects, read_objects, scatter_slots, take_slots, valid_slots
from .predictor import AuxiliaryTokens, GMMPredictor

FRAME_KEYS = [
    "is_init", "timestamp", "ego",
    *[("det", k) for k in ("mask", "xyz", "wlh", "yaw", "vel", "cls", "score")],
    *[("trk", k) for k in ("mask", "id", "xyz", "wlh", "yaw", "vel", "cls", "score", "t",
                           "hist_xy", "hist_yaw", "hist_t", "hist_mask")],
]
OUT_KEYS = [("out", k) for k in ("affinity", "log_plan", "uncertainty", "pred_det", "prob_det", "pred_trk",
                                 "prob_trk", "feat_det")]


def map_tracklet_predictions(mu_trk: Tensor, trk: Objects, det: Objects, assoc: Tensor,
                             centre: Tensor) -> tuple[Tensor, Tensor]:
    """A^T Y_t re-expressed in each proposal's frame (Eq. 8's input).

    ``mu_trk [B, M, K, T, 2]`` (tracklet agent frames), ``assoc [B, M, N]`` (soft plan or 0/1),
    ``centre [B, 2]`` float64 (ego xy, to keep sums well-conditioned). Computed as
    R_j^T (sum_i A_ij (R_i y_i + p_i) - (sum_i A_ij) p_j) in float64, which equals the association-
    weighted sum of each tracklet prediction transformed into proposal j's frame. Returns
    ``[B, N, K, T, 2]`` float32 and the association mass on real tracklets ``[B, N]``.
    """
    b, m, k, t, _ = mu_trk.shape
    a = assoc.to(torch.float64)
    g = rotate(mu_trk.to(torch.float64), trk.yaw[:, :, None, None]) + (trk.xy - centre[:, None])[:, :, None, None]
    s = torch.einsum("bmn,bmktc->bnktc", a, g)
    mass = a.sum(1)
    rel = s - mass[:, :, None, None, None] * (det.xy - centre[:, None])[:, :, None, None]
    return rotate(rel, -det.yaw[:, :, None, None]).float(), mass.float()


def overlapping_steps(mu_trk: Tensor, trk_t: Tensor, now: Tensor, dt: float, future_len: int) -> Tensor:
    """The tracklet branch's steps that overlap the proposals' future (t+1 ... t+Tf).

    ``mu_trk [B, M, K, Tf+1, 2]``: step s is ``s+1`` frames after the tracklet's box at ``trk_t [B, M]``.
    A tracklet seen at t-1 overlaps from step 1; one last seen g frames ago (a lost track, whose box
    keeps its real time) from step g; steps beyond the branch's horizon repeat its last step.
    Returns ``[B, M, K, Tf, 2]``.
    """
    gap = torch.clamp(torch.round((now[:, None] - trk_t) / dt), min=1).long()  # [B, M]
    idx = torch.clamp(gap[..., None] + torch.arange(future_len, device=gap.device), max=mu_trk.shape[-2] - 1)
    b, m, k = mu_trk.shape[:3]
    idx = idx[:, :, None, :, None].expand(b, m, k, future_len, mu_trk.shape[-1])
    return torch.gather(mu_trk, 3, idx)


class StreamMOTPCore(TensorDictModuleBase):
    """Encoder, memory fusion, interaction, MOT head and predictors: frame t + ``state`` -> ``out/*``.

    Also writes back ``state`` as used (cleared where ``is_init``), for the writer.
    """

    def __init__(self, cfg: ModelConfig):
        super().__init__()
        self.cfg = cfg
        self.in_keys = [*FRAME_KEYS, *[("state", k) for k in STATE_KEYS]]
        self.out_keys = [*OUT_KEYS, *[("state", k) for k in STATE_KEYS]]
        self.encoder = Encoder(cfg)
        self.memory = MemoryFusion(cfg) if cfg.memory_len > 0 else None
        self.interaction = Interaction(cfg)
        self.mot = MOTHead(cfg)
        self.geo = GeoAffinity(cfg) if cfg.geo_affinity else None
        self.register_buffer("anchors", default_anchors(cfg.num_modes, cfg.future_len * cfg.dt))
        self.det_pred = GMMPredictor(cfg, cfg.future_len, aux=cfg.dual_stream)
        if cfg.dual_stream:
            self.trk_pred = GMMPredictor(cfg, cfg.future_len + 1, aux=False)
            self.aux_tokens = AuxiliaryTokens(cfg, cfg.future_len)

    def forward(self, td: TensorDictBase) -> TensorDictBase:
        cfg = self.cfg
        det, trk = read_objects(td, "det"), read_objects(td, "trk")
        b, n = det.mask.shape
        if trk.mask.shape[1] == 0 or n == 0:
            raise ValueError("frames need at least one det and one trk slot (pad with masked slots)")
        ego = td.get("ego").to(torch.float64)
        now = td.get("timestamp").to(torch.float64).reshape(b)
        is_init = td.get("is_init", None)
        if is_init is None:
            is_init = torch.zeros(b, 1, dtype=torch.bool, device=ego.device)
        state = reset_state(td.get("state", None), is_init, b, n, cfg)
        td.set("state", state)

        # Compact the slots: the model runs on valid objects only; outputs are scattered back.
        det_idx, trk_idx = valid_slots(det.mask), valid_slots(trk.mask)
        det_slots, trk_slots = n, trk.mask.shape[1]
        hist = [td.get(("trk", k)) for k in ("hist_xy", "hist_yaw", "hist_t", "hist_mask")]
        trk_id = td.get(("trk", "id")).long()
        if det_idx is not None:
            det = det.take(det_idx)
        if trk_idx is not None:
            trk = trk.take(trk_idx)
            hist = [take_slots(h, trk_idx) for h in hist]
            trk_id = take_slots(trk_id, trk_idx)

        vel_known = self._velocity_known(td, b, ego.device)
        f_det = self.encoder.encode_proposals(det, vel_known)
        f_trk = self.encoder.encode_tracklets(trk, hist[0].to(torch.float64), hist[1].to(torch.float64),
                                              hist[2].to(torch.float64), hist[3].bool(), vel_known)
        if self.memory is not None:
            mem, mem_mask, mem_ego, mem_t = read_memory(state, trk_id, trk.mask)
            keep = td.get("mem_keep_prob", None)
            if self.training and keep is not None:
                p = keep.float().reshape(-1)[0] if keep.numel() == 1 else keep.float().reshape(b, 1, 1)
                mem_mask = mem_mask & (torch.rand(mem_mask.shape, device=mem_mask.device) < p)
            f_trk = self.memory(f_trk, mem, mem_mask, mem_ego, mem_t, ego, now)

        sets = self.interaction.neighbour_sets(det, trk)
        c_det, c_trk = self.interaction(f_det, f_trk, sets)
        c_det = c_det * det.mask.unsqueeze(-1)
        c_trk = c_trk * trk.mask.unsqueeze(-1)
        trk_vel = None
        if self.geo is not None or cfg.n_prior_modes:
            trk_vel = tracklet_velocity(trk, vel_known, hist[0].to(torch.float64), hist[2].to(torch.float64),
                                        hist[3].bool())
        pred_trk = logit_trk = None
        if cfg.dual_stream:
            tt = sets["tt"]
            prior_trk = (cv_path(trk_vel, trk.yaw, cfg.future_len + 1, cfg.dt, cfg.prior_shrink_mps)
                         if cfg.n_prior_modes else None)
            pred_trk, logit_trk = self.trk_pred(c_trk, tt.idx, tt.valid, tt.delta, self.anchors, trk.mask,
                                                prior=prior_trk)
        geo = None
        if self.geo is not None:
            geo = self.geo(trk, det, predicted_position(trk, now, pred_trk, logit_trk, trk_vel, cfg.dt,
                                                        cfg.n_prior_modes))
        aff, log_plan, unc = self.mot(c_trk, c_det, trk.mask, det.mask, geo)

        aux = aux_valid = assoc = None
        if cfg.dual_stream or cfg.n_prior_modes:
            if self.training or cfg.infer_assoc == "soft":
                assoc = torch.exp(log_plan[:, :-1, :-1])
            else:
                assoc = hard_association(log_plan)
        if cfg.dual_stream:
            overlap = overlapping_steps(pred_trk[..., :2], trk.t, now, cfg.dt, cfg.future_len)
            mapped, mass = map_tracklet_predictions(overlap, trk, det, assoc, ego[:, :2])
            aux = self.aux_tokens(mapped, mass)
            aux_valid = (mass > 1e-6).unsqueeze(-1).expand(*aux.shape[:-1])
            td.set(("out", "pred_trk"), scatter_slots(pred_trk, trk_idx, trk_slots))
            td.set(("out", "prob_trk"), scatter_slots(_probs(logit_trk, trk.mask), trk_idx, trk_slots))
        dd = sets["dd"]
        prior_det = None
        if cfg.n_prior_modes:
            prior_det = cv_path(proposal_velocity(det, trk, assoc, vel_known, trk_vel, cfg.dt), det.yaw,
                                cfg.future_len, cfg.dt, cfg.prior_shrink_mps)
        pred_det, logit_det = self.det_pred(c_det, dd.idx, dd.valid, dd.delta, self.anchors, det.mask,
                                            aux, aux_valid, prior=prior_det)
        td.set(("out", "affinity"), _scatter_pairs(aff, trk_idx, det_idx, trk_slots, det_slots, 0.0))
        td.set(("out", "log_plan"), _scatter_pairs(log_plan, trk_idx, det_idx, trk_slots, det_slots, -math.inf, bins=True))
        td.set(("out", "uncertainty"), _scatter_pairs(unc, trk_idx, det_idx, trk_slots, det_slots, 0.0, bins=True))
        td.set(("out", "pred_det"), scatter_slots(pred_det, det_idx, det_slots))
        td.set(("out", "prob_det"), scatter_slots(_probs(logit_det, det.mask), det_idx, det_slots))
        td.set(("out", "feat_det"), scatter_slots(c_det, det_idx, det_slots))
        return td

    def _velocity_known(self, td: TensorDictBase, b: int, device: torch.device) -> Tensor:
        """``[B]`` bool: the frame's detector reports velocities (``vel_known``, absent = yes), dropped
        at random in training with ``model.vel_dropout`` so one model serves detectors with and without
        (per frame here; ``vel_dropout_unit=window`` draws per window in :func:`.streaming.rollout`)."""
        known = td.get("vel_known", None)
        known = torch.ones(b, dtype=torch.bool, device=device) if known is None else known.reshape(b).bool()
        if self.training and self.cfg.vel_dropout > 0 and self.cfg.vel_dropout_unit == "frame":
            known = known & (torch.rand(b, device=device) >= self.cfg.vel_dropout)
        return known


def _scatter_pairs(x: Tensor, rows: Tensor | None, cols: Tensor | None, m: int, n: int, fill: float,
                   bins: bool = False) -> Tensor:
    """A compacted pair matrix ``[B, M'(+1), N'(+1)]`` back to ``[B, M(+1), N(+1)]`` (``bins``: the last
    row and column are the dustbins and stay last)."""
    extra = 1 if bins else 0
    if rows is not None:
        if bins:
            rows = torch.cat([rows, torch.full_like(rows[:, :1], m)], 1)
        x = scatter_slots(x, rows, m + extra, fill)
    if cols is not None:
        if bins:
            cols = torch.cat([cols, torch.full_like(cols[:, :1], n)], 1)
        x = scatter_slots(x.transpose(1, 2), cols, n + extra, fill).transpose(1, 2)
    return x


def _probs(logit: Tensor, mask: Tensor) -> Tensor:
    return torch.softmax(logit, -1) * mask.unsqueeze(-1)


class MemoryWriter(TensorDictModuleBase):
    """FIFO write of ``out/feat_det`` under ``det/id`` -> ``("next", "state", *)`` (see memory.write_memory)."""

    def __init__(self, cfg: ModelConfig):
        super().__init__()
        self.cfg = cfg
        self.in_keys = [("out", "feat_det"), ("det", "id"), ("det", "mask"), "ego", "timestamp",
                        *[("state", k) for k in STATE_KEYS]]
        self.out_keys = [("next", "state", k) for k in STATE_KEYS]

    def forward(self, td: TensorDictBase) -> TensorDictBase:
        ids = td.get(("det", "id"), None)
        if ids is None:
            raise KeyError("model memory write needs det/id (GT instance in training, tracker id online)")
        b = td.batch_size[0]
        new = write_memory(td.get("state"), td.get(("out", "feat_det")), ids.long(), td.get(("det", "mask")).bool(),
                           td.get("ego").to(torch.float64), td.get("timestamp").to(torch.float64).reshape(b), self.cfg)
        td.set(("next", "state"), new)
        return td


class StreamMOTP(nn.Module):
    """The model: ``core`` and ``writer``; ``step`` is their TensorDictSequential (one streaming step)."""

    def __init__(self, cfg: ModelConfig):
        super().__init__()
        self.cfg = cfg
        self.core = StreamMOTPCore(cfg)
        self.writer = MemoryWriter(cfg)
        # Not registered as a submodule: it holds the same two modules, and a second name for every
        # parameter would double the state dict.
        self.__dict__["_sequence"] = TensorDictSequential(self.core, self.writer)

    @property
    def step(self) -> TensorDictSequential:
        """TensorDictSequential(core, writer): frame t + state -> out/* and ("next", "state")."""
        return self.__dict__["_sequence"]

    def forward(self, td: TensorDictBase) -> TensorDictBase:
        return self.step(td)

    def set_anchors(self, anchors: Tensor) -> None:
        """Install k-means anchors ``[K, 2]`` (agent frame, metres at the Tf horizon)."""
        if tuple(anchors.shape) != (self.cfg.num_modes, 2):
            raise ValueError(f"anchors must be [{self.cfg.num_modes}, 2], got {tuple(anchors.shape)}")
        self.core.anchors.copy_(anchors.to(self.core.anchors))

    @property
    def num_parameters(self) -> int:
        return sum(p.numel() for p in self.parameters())


def build_model(cfg: ModelConfig | dict) -> StreamMOTP:
    """A StreamMOTP from a ModelConfig or a plain mapping (e.g. the resolved ``cfg.model``)."""
    if not isinstance(cfg, ModelConfig):
        cfg = build(ModelConfig, cfg, "model")
    return StreamMOTP(cfg)


__all__ = ["StreamMOTP", "StreamMOTPCore", "MemoryWriter", "build_model", "map_tracklet_predictions"]
