"""Typed configuration of the training engine: the ``train`` and ``logger`` config groups' schemas
(conf/train/, conf/logger/). Plain dataclasses without torch, so that composing a config stays light
(:func:`streammotp.config_types.register`).

Scheduled sampling of the memory (paper, 'Training': "features in the memory bank are selected
through sampling, and the sampling rate starts to increase at epoch 30, following a sigmoid curve";
Bengio et al. 2015). Our reading: each memory-bank entry is *kept* (visible to the tracklets'
memory cross-attention) with probability ``p`` and masked otherwise. Early in training the latent
features are poor, so ``p`` stays at ``p_min`` (default 0: the model learns without memory) until
``start_epoch``, then rises along a logistic curve to 1 over ``ramp_epochs``:

    s(x) = 1 / (1 + exp(-steepness * (x - 1/2))),  x = (epoch - start_epoch) / ramp_epochs
    p    = p_min + (1 - p_min) * (s(x) - s(0)) / (s(1) - s(0))      for 0 <= x <= 1

rescaled so ``p`` is exactly ``p_min`` at ``start_epoch`` and exactly 1 at the end of the ramp
(``epoch`` is fractional: it advances every optimizer step). The model applies ``p`` in training
mode only (``mem_keep_prob``, docs/KEYS.md); evaluation always uses the whole memory.
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field


@dataclass(frozen=True)
class MemorySampling:
    """``train.memory_sampling``: enabled=false means p = 1 throughout."""

    enabled: bool = True
    start_epoch: float | int = 2  # keep-probability p_min until here, then a sigmoid rise ...
    ramp_epochs: float | int = 6  # ... reaching 1 after this many epochs (epochs: an int stays one in the config)
    steepness: float = 10.0
    p_min: float = 0.0

    def keep_prob(self, epoch: float) -> float:
        if not self.enabled:
            return 1.0
        return self.p_min + (1.0 - self.p_min) * sigmoid_ramp(epoch, self.start_epoch, self.ramp_epochs, self.steepness)


@dataclass(frozen=True)
class OwnAssociationSampling:
    """``train.own_assoc``: the probability that a window row trains on the model's own association
    (tracklets and memory ids from its previous frame's plan, model.self_tracking) rises on the same
    sigmoid as the memory sampling, from 0 at ``start_epoch`` to ``p_max``; births and lost tracks
    there follow ``birth_score`` and ``max_age``. enabled=false: always the GT association."""

    enabled: bool = False
    start_epoch: float = 1.0  # the probability rises on a sigmoid from 0 here ...
    ramp_epochs: float = 2.0
    steepness: float = 10.0
    p_max: float = 0.5  # ... to this
    birth_score: float = 0.3  # its births and lost tracks
    max_age: int = 3

    def __post_init__(self) -> None:
        if not 0.0 <= self.p_max <= 1.0:
            raise ValueError(f"train.own_assoc.p_max must be in [0, 1], got {self.p_max}")
        if self.max_age < 0:
            raise ValueError(f"train.own_assoc.max_age must be >= 0, got {self.max_age}")

    def prob(self, epoch: float) -> float:
        if not self.enabled:
            return 0.0
        return self.p_max * sigmoid_ramp(epoch, self.start_epoch, self.ramp_epochs, self.steepness)


def sigmoid_ramp(epoch: float, start: float, ramp: float, steepness: float) -> float:
    """0 until ``start``, 1 from ``start + ramp``, a normalised sigmoid in between."""
    if epoch <= start:
        return 0.0
    if ramp <= 0 or epoch >= start + ramp:
        return 1.0
    x = (epoch - start) / ramp

    def s(v: float) -> float:
        return 1.0 / (1.0 + math.exp(-steepness * (v - 0.5)))

    return min(max((s(x) - s(0.0)) / (s(1.0) - s(0.0)), 0.0), 1.0)


@dataclass(frozen=True)
class LRSchedule:
    """``train.lr_schedule``: linear warm-up then cosine (or constant) decay to ``min_ratio * lr``."""

    name: str = "cosine"  # cosine | constant
    warmup_steps: int = 20
    min_ratio: float = 0.05

    def factor(self, step: int, total_steps: int) -> float:
        if self.warmup_steps > 0 and step < self.warmup_steps:
            return (step + 1) / self.warmup_steps
        if self.name == "constant":
            return 1.0
        if self.name != "cosine":
            raise ValueError(f"train.lr_schedule.name must be cosine or constant, got {self.name!r}")
        span = max(total_steps - self.warmup_steps, 1)
        progress = min(max(step - self.warmup_steps, 0) / span, 1.0)
        return self.min_ratio + (1.0 - self.min_ratio) * 0.5 * (1.0 + math.cos(math.pi * progress))


@dataclass(frozen=True)
class TrainConfig:
    """``train.*``: the ``train`` config group's schema and defaults (conf/train/ holds only what an option
    changes). Small by default so ``make demo`` trains on 2 CPU cores in minutes; ``train=paper`` holds the
    paper's schedule (180 epochs, sampling from 30)."""

    name: str = "default"  # the conf/train/ option
    epochs: int = 12
    batch_size: int = 4  # B windows of data.slice_len frames per optimizer step (per rank under DDP)
    lr: float = 5.0e-4
    weight_decay: float = 0.01
    betas: tuple[float, float] = (0.9, 0.999)
    grad_clip: float | None = 5.0  # max global grad norm; None = off
    lr_schedule: LRSchedule = field(default_factory=LRSchedule)
    # scheduled sampling of the memory bank (paper 'Training'; engine/schedule.py)
    memory_sampling: MemorySampling = field(default_factory=MemorySampling)
    # extension (extensions=full turns it on): rows trained on the model's own association (tracklets + memory
    # ids from its previous frame's plan; model/self_tracking.py)
    own_assoc: OwnAssociationSampling = field(default_factory=OwnAssociationSampling)
    # Memory before a window's first frame: none (paper: each training slice starts empty, which keeps the
    # slice x memory comparison meaningful) | burn_in (extension: run the model without gradients over the
    # burn_in_frames preceding frames of the scene first).
    memory_warmup: str = "none"
    burn_in_frames: int = 4
    device: str = "auto"  # auto | cpu | cuda
    amp: str | bool = "auto"  # auto = on with CUDA (bf16 when supported, else fp16 + GradScaler) | true | false
    # CPU threads per process (0 = torch default). 1: these small tensors gain little from intra-op threads,
    # and on busy cores OpenMP threads spin-wait
    threads: int = 1
    deterministic: bool = True  # torch.use_deterministic_algorithms (CPU runs are bit-reproducible)
    # wall-clock budget; when spent: checkpoint, final validation, run ends FINISHED (an int stays one)
    max_minutes: float | int | None = None
    val_every: int = 1  # validate every N epochs (and after the last one)
    val_max_windows: int | None = None  # cap on validation windows (None = all)
    online_eval: str | bool = "auto"  # auto: also run streammotp.tracking's whole-scene evaluation when it exists | false
    best_metric: str = "val_loss"  # metric that selects best.pt ...
    best_mode: str = "min"  # ... lower (min) or higher (max) is better
    steps_per_epoch: int | None = None  # cap on optimizer steps per epoch (smoke tests); None = every window once
    progress: bool = True  # progress on rank 0: tqdm bars (epochs, steps) on a terminal, else step lines:
    progress_every: int = 10  # off a terminal (logs, pipes, sweeps) one log line every N steps of an epoch (0 = none)
    log_every: int = 10  # step-level MLflow metrics every N optimizer steps (0 = off)
    anchor_endpoints: int = 20000  # at most this many training future endpoints for the k-means anchors
    # fine-tuning: a checkpoint (file | run folder | MLflow run id) whose model weights start a NEW run
    # (optimizer, step, sampler, MLflow run are this run's; engine/finetune.py); the model config must match
    init_from: str | None = None

    def __post_init__(self) -> None:
        if self.memory_warmup not in ("none", "burn_in"):
            raise ValueError(f"train.memory_warmup={self.memory_warmup!r}; expected none or burn_in")
        if self.best_mode not in ("min", "max"):
            raise ValueError(f"train.best_mode={self.best_mode!r}; expected min or max")
        if self.epochs < 1 or self.batch_size < 1 or self.val_every < 1:
            raise ValueError("train.epochs, train.batch_size and train.val_every must be >= 1")
        if self.progress_every < 0:
            raise ValueError(f"train.progress_every={self.progress_every}: expected >= 0 "
                             f"(0 = no step lines off a terminal)")


@dataclass(frozen=True)
class LoggerConfig:
    """``logger.*``: the ``logger`` group's schema and defaults, MLflow tracking (engine/mlflow_store.py;
    MLFLOW_TRACKING_URI, when set, wins over tracking_uri). ``logger=none`` turns it off."""

    enabled: bool = True
    # None = embedded store: sqlite at <paths.root>/mlflow.db + artifacts in <paths.root>/mlartifacts
    tracking_uri: str | None = None
    experiment: str = "streammotp"
    # None = built from what differs (engine/run_identity.py): kind, method, dataset/split, detector, setting,
    # the overrides
    run_name: str | None = None
    run_label: str | None = None  # put in front of the built name (sweep cells: cell-<hash>)
    sweep: str | None = None  # recorded as tag streammotp.sweep (set by sweep commands)
    heartbeat_s: float | int = 30  # tag streammotp.heartbeat refresh period, <= 60
    connect_timeout_s: float | int = 5  # reachability check at start
    log_checkpoints: bool = True  # copy best/last checkpoints into the run's artifacts at the end
