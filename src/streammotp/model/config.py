"""Typed configuration of the StreamMOTP model: the ``model`` config group's schema (conf/model/)."""

from dataclasses import dataclass


@dataclass(frozen=True)
class ModelConfig:
    """Hyper-parameters of the model: the ``model`` config group's schema and defaults (conf/model/ holds
    only what an option changes). Lengths in metres, times in seconds. The paper gives no widths: sized
    so one online step at 200 objects fits a 50 ms budget on one CPU core (python -m bench bench_model);
    ``model=streammotp_deep`` is the wider, deeper one (README, "Model sizes")."""

    name: str = "streammotp"  # the conf/model/ option
    dim: int = 96  # D, latent width
    heads: int = 4
    num_layers: int = 2  # L interaction layers (Eq. 5), each cross- then self-attention, both branches
    ffn_mult: int = 2
    neighbours: int = 8  # top-k neighbours per attention (memory N*k, not N^2)
    radius: float | None = 50.0  # neighbours farther than this are ignored (None: top-k only)
    num_modes: int = 6  # K
    pred_layers: int = 1  # decoder layers of each GMM predictor (Eq. 7-9); >1 refines from the previous layer's endpoints
    history_len: int = 4  # Th (conf/model/streammotp.yaml ties it to data.history_len)
    future_len: int = 12  # Tf; the tracklet branch predicts Tf+1 (tied to data.future_len)
    dt: float = 0.5  # keyframe spacing (s): prediction steps and the time gap of a lost tracklet, in frames
    num_classes: int = 7
    memory_len: int = 2  # F; 0 = no memory bank (ablation)
    memory_max_age_s: float = 3.0  # a track's memory is dropped once its newest entry is older than this
    stpe: bool = True  # False = absolute coordinates encoded as ordinary attributes (ablation)
    stpe_freqs: int = 8  # sinusoidal frequencies of the STPE offset (dx, dy) before its MLP; 0 = raw offsets only
    dual_stream: bool = True  # False = single-frame predictor, no tracklet branch (ablation)
    # mode: K tokens per agent, each encoding its mode's Tf steps (12x cheaper); step: K*Tf tokens, as Eq. 8 prints
    dual_tokens: str = "mode"
    infer_assoc: str = "hard"  # association used by the dual stream in eval mode: hard (mutual argmax) | soft
    # extension: a "velocity known" input, False for detectors without velocities (velocity zeroed) ...
    vel_flag: bool = False
    vel_dropout: float = 0.0  # ... training frames lose their velocities with this probability (one model serves both)
    # ... per frame (each frame drawn alone) | window (a training window's frames all together, as a detector
    # without velocities gives them: the memory and tracklets the model reads are then velocity-less too)
    vel_dropout_unit: str = "frame"
    motion_prior: str = "none"  # extension: cv = modes as residuals over the constant-velocity path (detector or track velocity)
    free_modes: int = 0  # ... how many of the K modes (the last ones) stay absolute, off the prior
    # ... its velocity shrunk towards zero, v |v|^2 / (|v|^2 + s^2) (m/s; None = as given): a parked car's
    # velocity noise then no longer drifts its prior away (docs/prediction.md)
    prior_shrink_mps: float | None = None
    # extension: a learned pairwise term from the proposal's pose in the tracklet's predicted frame ...
    geo_affinity: bool = False
    geo_hidden: int = 32  # ... its MLP width
    sinkhorn_iters: int = 20
    uncertainty_bound: float | None = 6.0  # U <= bound (soft tanh bound); None = unbounded
    # U >= floor (softplus), so e^-U <= 1: U can only discount an entry. None = symmetric (-bound, bound) as
    # printed; that collapses onto the dustbins (losses.tracking_loss)
    uncertainty_floor: float | None = 0.0
    # nll: -A_opt . A_g / N_m (SuperGlue; U unused) | heteroscedastic: (-A_opt e^-U + U) . A_g / N_m, the paper's
    # form; its optimum U = log(-A_opt) weighs each entry by 1/NLL, so the hard matches starve and the plan
    # drifts onto the dustbins even with the floor (docs/tracking.md)
    track_loss: str = "nll"
    pred_loss: str = "wta"  # wta: best-mode NLL + mode classification | mixture: full GMM NLL (Eq. 10)
    # wta's classification target: None = the closest mode (hard) | metres: softmax(-ADE_k / temp)
    mode_target_temp: float | None = None
    # lambda of Eq. 12 (the paper gives no value; the summed per-step NLL is ~100x L_track, and under grad
    # clipping a smaller lambda starves the association)
    track_loss_weight: float = 30.0
    track_loss_norm: str = "matches"  # N_m = real matched pairs (the paper) | all: every 1 of A_g (matches + dustbin entries)
    pos_scale: float = 10.0  # metres per unit of relative positions fed to MLPs
    abs_pos_scale: float = 100.0  # metres per unit of absolute positions (stpe=False only)
    vel_scale: float = 10.0
    time_scale: float = 1.0
    num_freqs: int = 8  # sinusoidal encoding frequencies
    log_sigma_min: float = -4.0
    log_sigma_max: float = 5.0

    def __post_init__(self) -> None:
        choices = {
            "pred_loss": ("wta", "mixture"),
            "dual_tokens": ("step", "mode"),
            "infer_assoc": ("hard", "soft"),
            "track_loss_norm": ("all", "matches"),
            "track_loss": ("heteroscedastic", "nll"),
            "motion_prior": ("none", "cv"),
        }
        for name, allowed in choices.items():
            if getattr(self, name) not in allowed:
                raise ValueError(f"model.{name}={getattr(self, name)!r}; expected one of {allowed}")
        if self.uncertainty_floor is not None and self.uncertainty_bound is not None \
                and self.uncertainty_floor >= self.uncertainty_bound:
            raise ValueError(f"model.uncertainty_floor={self.uncertainty_floor} must be below "
                             f"model.uncertainty_bound={self.uncertainty_bound}")
        if self.prior_shrink_mps is not None and self.prior_shrink_mps <= 0:
            raise ValueError(f"model.prior_shrink_mps must be > 0 or null, got {self.prior_shrink_mps}")
        if self.mode_target_temp is not None and self.mode_target_temp <= 0:
            raise ValueError(f"model.mode_target_temp must be > 0 or null, got {self.mode_target_temp}")
        if self.free_modes < 0:
            raise ValueError(f"model.free_modes must be >= 0, got {self.free_modes}")
        if not 0.0 <= self.vel_dropout < 1.0:
            raise ValueError(f"model.vel_dropout must be in [0, 1), got {self.vel_dropout}")
        if self.vel_dropout_unit not in ("frame", "window"):
            raise ValueError(f"model.vel_dropout_unit={self.vel_dropout_unit!r}; expected frame or window")
        if self.vel_dropout > 0 and not self.vel_flag:
            raise ValueError("model.vel_dropout needs model.vel_flag=true (the model must see when velocity is unknown)")
        if self.dim % self.heads:
            raise ValueError(f"model.dim={self.dim} is not divisible by model.heads={self.heads}")
        for name in ("memory_len", "sinkhorn_iters", "stpe_freqs"):
            if getattr(self, name) < 0:
                raise ValueError(f"model.{name} must be >= 0, got {getattr(self, name)}")
        for name in ("num_modes", "neighbours", "pred_layers", "history_len", "future_len"):
            if getattr(self, name) < 1:
                raise ValueError(f"model.{name} must be >= 1, got {getattr(self, name)}")

    @property
    def n_prior_modes(self) -> int:
        """How many of the K modes are residuals over the motion prior (the first ones: all but
        ``free_modes``, which stay absolute); 0 without a prior."""
        if self.motion_prior == "none":
            return 0
        return self.num_modes - min(self.free_modes, self.num_modes)
