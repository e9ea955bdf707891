"""Rollout of the step over a window ``[B, k]`` with gradients through all k steps, and its loss."""

import torch
from tensordict import TensorDictBase

from .losses import frame_losses
from .model import StreamMOTP


def rollout(model: StreamMOTP, window: TensorDictBase, mem_keep_prob: float | None = None) -> TensorDictBase:
    """Run ``model.step`` over ``window [B, k]`` in order, carrying ``("next", "state")`` to the next step
    (what torchrl's ``step_mdp`` does). ``det/id`` defaults to ``det/gt_inst`` (training). The state
    is not detached, so a loss at frame t back-propagates into frames < t. The first step starts from
    an empty state; ``is_init`` clears it inside the window too. Returns ``[B, k]`` TensorDict: the
    frames with their ``out/*`` (``state`` left out).
    """
    b, k = window.batch_size[:2]
    state = None
    steps = []
    for t in range(k):
        td = window[:, t].clone(recurse=False)
        if ("det", "id") not in td.keys(include_nested=True):
            td.set(("det", "id"), td.get(("det", "gt_inst")))
        if mem_keep_prob is not None:
            td.set("mem_keep_prob", torch.full((b,), float(mem_keep_prob)))
        if state is not None:
            td.set("state", state)
        td = model.step(td)
        state = td.get(("next", "state"))
        steps.append(td.exclude("state", "next"))
    return torch.stack(steps, dim=1)


def window_loss(model: StreamMOTP, window: TensorDictBase, mem_keep_prob: float | None = None
                ) -> tuple[dict[str, torch.Tensor], TensorDictBase]:
    """Losses of a window ``[B, k]`` averaged over its k frames, and the rollout's outputs."""
    out = rollout(model, window, mem_keep_prob)
    per = [frame_losses(out[:, t], model.cfg) for t in range(out.batch_size[1])]
    return {key: torch.stack([p[key] for p in per]).mean() for key in per[0]}, out
