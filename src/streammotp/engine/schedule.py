"""The learning-rate scheduler of the training engine: a ``LambdaLR`` over
:class:`streammotp.engine.config.LRSchedule`, and its state as plain data for checkpoints."""

from __future__ import annotations

import torch

from streammotp.engine.config import LRSchedule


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
