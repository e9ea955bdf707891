"""Schedules of the training engine: learning rate and the memory bank's scheduled sampling.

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
from dataclasses import dataclass

import torch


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


class _Factor:
    """Picklable-free callable for LambdaLR whose state (total steps) is plain data."""

    def __init__(self, schedule: LRSchedule, total_steps: int):
        self.schedule = schedule
        self.total_steps = total_steps

    def __call__(self, step: int) -> float:
        return self.schedule.factor(step, self.total_steps)


def make_scheduler(optimizer: torch.optim.Optimizer, schedule: LRSchedule, total_steps: int):
    """A ``LambdaLR`` stepped once per optimizer step; its state_dict holds only ints/floats."""
    sched = torch.optim.lr_scheduler.LambdaLR(optimizer, _Factor(schedule, total_steps))
    return sched


def scheduler_state(sched) -> dict:
    """``LambdaLR.state_dict`` minus the lambda objects (rebuilt from config on resume)."""
    state = sched.state_dict()
    state.pop("lr_lambdas", None)
    return state


def load_scheduler_state(sched, state: dict) -> None:
    state = dict(state)
    state["lr_lambdas"] = [None] * len(sched.lr_lambdas)
    sched.load_state_dict(state)
