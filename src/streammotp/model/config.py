"""Typed configuration of the StreamMOTP model (the fields of ``conf/model/streammotp.yaml``)."""

from dataclasses import dataclass, fields
from typing import Any, Mapping

from streammotp.config_types import check_types


@dataclass(frozen=True)
class ModelConfig:
    """Hyper-parameters of the model. Lengths in metres, times in seconds."""

    dim: int = 96
    heads: int = 4
    num_layers: int = 2
    ffn_mult: int = 2
    neighbours: int = 8
    radius: float | None = 50.0
    num_modes: int = 6
    pred_layers: int = 1
    history_len: int = 4
    future_len: int = 12
    dt: float = 0.5
    num_classes: int = 7
    memory_len: int = 2
    memory_max_age_s: float = 3.0
    stpe: bool = True
    stpe_freqs: int = 8
    dual_stream: bool = True
    dual_tokens: str = "mode"
    infer_assoc: str = "hard"
    vel_flag: bool = False
    vel_dropout: float = 0.0
    motion_prior: str = "none"
    free_modes: int = 0
    geo_affinity: bool = False
    geo_hidden: int = 32
    sinkhorn_iters: int = 20
    uncertainty_bound: float | None = 6.0
    uncertainty_floor: float | None = 0.0
    track_loss: str = "nll"
    pred_loss: str = "wta"
    mode_target_temp: float | None = None
    track_loss_weight: float = 30.0
    track_loss_norm: str = "matches"
    pos_scale: float = 10.0
    abs_pos_scale: float = 100.0
    vel_scale: float = 10.0
    time_scale: float = 1.0
    num_freqs: int = 8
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
        if self.mode_target_temp is not None and self.mode_target_temp <= 0:
            raise ValueError(f"model.mode_target_temp must be > 0 or null, got {self.mode_target_temp}")
        if self.free_modes < 0:
            raise ValueError(f"model.free_modes must be >= 0, got {self.free_modes}")
        if not 0.0 <= self.vel_dropout < 1.0:
            raise ValueError(f"model.vel_dropout must be in [0, 1), got {self.vel_dropout}")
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

    @classmethod
    def from_mapping(cls, cfg: Mapping[str, Any]) -> "ModelConfig":
        """Build from a (Hydra) mapping; unknown keys are an error naming them. ``name`` is ignored."""
        known = {f.name for f in fields(cls)}
        extra = sorted(set(cfg) - known - {"name", "_target_"})
        if extra:
            raise ValueError(f"unknown model config key(s) {extra}; known: {sorted(known)}")
        check_types(cls, cfg, "model")
        return cls(**{k: v for k, v in cfg.items() if k in known})
