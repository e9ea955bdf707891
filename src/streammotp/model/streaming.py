"""Rollout of the step over a window ``[B, k]`` with gradients through all k steps, and its loss."""

from collections.abc import Iterator
from dataclasses import dataclass

import torch
from tensordict import TensorDictBase

from .losses import frame_losses
from .model import StreamMOTP
from .self_tracking import own_ids, own_tracklets, select_rows


@dataclass(frozen=True)
class OwnAssociation:
    """How rows trained on their own association build tracklets (``train.own_assoc``, see
    :mod:`.self_tracking`): births at ``birth_score``, lost tracks kept ``max_age`` frames."""

    birth_score: float = 0.3
    max_age: int = 3


def rollout(model: StreamMOTP, window: TensorDictBase, mem_keep_prob: float | None = None,
            own_prob: float = 0.0, own: OwnAssociation | None = None) -> TensorDictBase:
    """Run ``model.step`` over ``window [B, k]`` in order, carrying ``("next", "state")`` to the next step
    (what torchrl's ``step_mdp`` does). ``det/id`` defaults to ``det/gt_inst`` (training). The state
    is not detached, so a loss at frame t back-propagates into frames < t. The first step starts from
    the window's ``state`` if it has one, else from an empty state; ``is_init`` clears it inside the
    window too. Returns ``[B, k]`` TensorDict: the frames with their ``out/*`` (``state`` left out).

    ``own_prob``: each row is, with this probability, trained on its own association: from its second
    frame on its tracklets, and in every frame its memory ids, come from the model's association of the
    previous frame instead of the GT's (:mod:`.self_tracking`). In training with
    ``model.vel_dropout_unit=window``, each row loses its velocities (``vel_known`` false) in all its frames
    with probability ``model.vel_dropout``.
    """
    steps = [td.exclude("state", "next") for td in _steps(model, window, mem_keep_prob, own_prob, own)]
    return torch.stack(steps, dim=1)


def final_state(model: StreamMOTP, frames: TensorDictBase, mem_keep_prob: float | None = None) -> TensorDictBase:
    """The ``("next", "state")`` [B] after :func:`rollout` over ``frames [B, w]`` (GT association), e.g. the
    memory a burn-in over the frames before a training window leaves."""
    td = None
    for td in _steps(model, frames, mem_keep_prob):
        pass
    if td is None:
        raise ValueError(f"final_state needs at least one frame; got frames of shape {tuple(frames.batch_size)}")
    return td.get(("next", "state"))


def _steps(model: StreamMOTP, window: TensorDictBase, mem_keep_prob: float | None = None,
           own_prob: float = 0.0, own: OwnAssociation | None = None) -> Iterator[TensorDictBase]:
    """:func:`rollout`'s steps one by one, each frame's TensorDict with its ``out/*`` and ``("next", "state")``."""
    b, k = window.batch_size[:2]
    own_rows = None
    if own_prob > 0 and k > 1:
        own_rows = torch.rand(b) < own_prob
        own = own or OwnAssociation()
    cfg = model.cfg
    vel_rows = None  # [B] bool: rows whose detector has velocities in every frame of the window
    if model.training and cfg.vel_dropout > 0 and cfg.vel_dropout_unit == "window":
        vel_rows = (torch.rand(b) >= cfg.vel_dropout).to(window.device)
    state = prev = prev_ids = None
    for t in range(k):
        td = window[:, t].clone(recurse=False)
        if vel_rows is not None:
            known = td.get("vel_known", None)
            td.set("vel_known", vel_rows if known is None else known.reshape(b).bool() & vel_rows)
        if own_rows is not None and ("trk", "gt_inst") not in td.keys(True):
            td.set(("trk", "gt_inst"), td.get(("trk", "id")))  # frames built before the label: the id is the label
        if own_rows is not None and prev is not None:
            built = own_tracklets(prev, prev_ids, td.get("timestamp").to(torch.float64), own.max_age, model.cfg.dt)
            td.set("trk", select_rows(own_rows.to(td.device), built, td.get("trk")))
        if ("det", "id") not in td.keys(include_nested=True):
            td.set(("det", "id"), td.get(("det", "gt_inst")))
        if mem_keep_prob is not None:
            td.set("mem_keep_prob", torch.full((b,), float(mem_keep_prob), device=td.device))
        if state is not None:
            td.set("state", state)
        if own_rows is None:
            td = model.step(td)
        else:
            td = model.core(td)
            prev_ids = own_ids(td, own.birth_score, t)
            td.set(("det", "id"), torch.where(own_rows.to(td.device).unsqueeze(-1), prev_ids, td.get(("det", "id"))))
            td = model.writer(td)
            prev = td
        state = td.get(("next", "state"))
        yield td


def window_loss(model: StreamMOTP, window: TensorDictBase, mem_keep_prob: float | None = None,
                own_prob: float = 0.0, own: OwnAssociation | None = None
                ) -> tuple[dict[str, torch.Tensor], TensorDictBase]:
    """Losses of a window ``[B, k]`` averaged over its k frames, and the rollout's outputs."""
    out = rollout(model, window, mem_keep_prob, own_prob, own)
    per = [frame_losses(out[:, t], model.cfg) for t in range(out.batch_size[1])]
    return {key: torch.stack([p[key] for p in per]).mean() for key in per[0]}, out
