"""Training tracklets from the model's own association (scheduled sampling, ``train.own_assoc``).

Cached tracklets come from the GT association (or a simulation of a tracker on it). Online, the
model's tracklets are what *it* associated: its misses become lost tracks, its wrong matches give a
track a history of another object, its unmatched detections births. In a window row trained this way,
from its second frame on, the tracklets are built from the previous frame's own association: the
mutual-argmax matches of the plan (``hard_association``) continue their track with the matched
detection; unmatched detections scoring ``birth_score`` or more start tracks; unmatched tracklets stay
as lost tracks (last box and real time kept) for ``max_age`` frames. Labels stay the GT's: a track's
label is the GT instance of its newest box (a lost track that a newer track of the same instance
supersedes is labelled dustbin), and its tracklet-branch targets run from that box's time. The
memory is written under these own track ids too. Batch ``[B]``, ``N`` slots (tracklet slots = N).
"""

from __future__ import annotations

import torch
from tensordict import TensorDict, TensorDictBase
from torch import Tensor

from .mot_head import hard_association

TRK_FIELDS = ("mask", "id", "gt_inst", "xyz", "wlh", "yaw", "vel", "cls", "score", "t", "hist_xy", "hist_yaw",
              "hist_t", "hist_mask", "gt_future", "gt_future_mask")
BIRTH_ID_BASE = 10_000_000
"""Own track ids of births start here, clear of GT instance indices and cached tracklet ids."""


def own_ids(td: TensorDictBase, birth_score: float, step: int) -> Tensor:
    """``[B, N]`` track id of each proposal under the model's own association of this frame: its matched
    tracklet's id, a new id for an unmatched proposal scoring ``birth_score`` or more, else -1."""
    a = hard_association(td.get(("out", "log_plan")).detach())  # [B, M, N]
    matched = a.sum(1) > 0
    trk_id = td.get(("trk", "id")).long()
    inherited = torch.gather(trk_id, 1, a.argmax(1))
    det_mask = td.get(("det", "mask")).bool()
    n = det_mask.shape[1]
    born = det_mask & ~matched & (td.get(("det", "score")) >= birth_score)
    new = BIRTH_ID_BASE + step * n + torch.arange(n, device=det_mask.device).expand_as(det_mask)
    return torch.where(matched & det_mask, inherited, torch.where(born, new, torch.full_like(new, -1)))


def _take(x: Tensor, idx: Tensor) -> Tensor:
    """Rows ``idx [B, S]`` of ``x [B, M, ...]`` (idx in range)."""
    return torch.gather(x, 1, idx.view(*idx.shape, *([1] * (x.dim() - 2))).expand(*idx.shape, *x.shape[2:]))


def own_tracklets(prev: TensorDictBase, ids: Tensor, now: Tensor, max_age: int, dt: float) -> TensorDict:
    """``trk/*`` for the frame after ``prev`` (its ``det/*``, ``trk/*``, ``out/log_plan``), given the own
    track ids of its proposals ``ids [B, N]`` (:func:`own_ids`) and the next frame's time ``now [B]``.

    Slot j holds the track of ``prev``'s proposal j when it has one; lost tracklets of ``prev`` fill the
    other slots in their order (those that do not fit are left out)."""
    det, trk = prev.get("det"), prev.get("trk")
    b, n = ids.shape
    a = hard_association(prev.get(("out", "log_plan")).detach())
    src = a.argmax(1)  # [B, N]: the tracklet each proposal continued (valid where matched)
    matched = (a.sum(1) > 0) & (ids >= 0)
    has_track = ids >= 0

    # tracks continued or born at prev: the proposal's box, history = the tracklet's shifted + this box
    new = {
        "mask": has_track, "id": ids, "gt_inst": torch.where(has_track, det.get("gt_inst").long(), -1),
        "t": torch.where(has_track, prev.get("timestamp").to(torch.float64).reshape(b, 1).expand(b, n), 0.0),
        "gt_future": det.get("gt_future"), "gt_future_mask": det.get("gt_future_mask") & has_track.unsqueeze(-1),
    }
    for k in ("xyz", "wlh", "yaw", "vel", "cls", "score"):
        new[k] = det.get(k)
    box_xy, box_yaw, box_t = det.get("xyz")[..., :2].to(torch.float64), det.get("yaw").to(torch.float64), new["t"]
    for k, last in (("hist_xy", box_xy), ("hist_yaw", box_yaw), ("hist_t", box_t), ("hist_mask", has_track)):
        old = _take(trk.get(k), src)
        kept = torch.where(matched.view(b, n, *([1] * (old.dim() - 2))), old, torch.zeros_like(old))
        new[k] = torch.cat([kept[:, :, 1:], last.unsqueeze(2).to(old.dtype)], dim=2)

    # lost tracklets of prev: unmatched, within max_age frames of their box at the next frame
    trk_mask = trk.get("mask").bool()
    gap = torch.round((now.reshape(b, 1) - trk.get("t").to(torch.float64)) / dt)
    lost = trk_mask & (a.sum(2) == 0) & (gap <= max_age + 1)
    label = torch.as_tensor(trk.get("gt_inst", trk.get("id"))).long()
    superseded = ((label.unsqueeze(-1) == new["gt_inst"].unsqueeze(-2)) & has_track.unsqueeze(-2)).any(-1)
    label = torch.where(superseded | ~lost, -1, label)
    free = ~has_track
    m = trk_mask.shape[1]
    lost_rank = torch.cumsum(lost.long(), 1) - 1
    free_rank = torch.cumsum(free.long(), 1) - 1
    by_rank = torch.full((b, m + 1), m, dtype=torch.long, device=ids.device)
    by_rank.scatter_(1, torch.where(lost, lost_rank, torch.full_like(lost_rank, m)), torch.arange(m, device=ids.device).expand(b, m))
    fill = torch.where(free, by_rank[:, :n].gather(1, free_rank.clamp(0, n - 1)), torch.full_like(free_rank, m))
    use = fill < m
    fill = fill.clamp_max(m - 1)
    out = {}
    for k in TRK_FIELDS:
        old = trk.get("gt_inst", trk.get("id")) if k == "gt_inst" else trk.get(k)
        moved = _take(label if k == "gt_inst" else old, fill)
        cond = use.view(b, n, *([1] * (moved.dim() - 2)))
        out[k] = torch.where(cond, moved, new[k].to(moved.dtype))
    return TensorDict(out, batch_size=[b])


def select_rows(rows: Tensor, a: TensorDictBase, b: TensorDictBase) -> TensorDictBase:
    """Per batch row: ``a``'s entries where ``rows [B]``, else ``b``'s (the keys of ``b``)."""
    out = b.clone(recurse=False)
    for k in b.keys():
        x, y = a.get(k), b.get(k)
        out.set(k, torch.where(rows.view(-1, *([1] * (y.dim() - 1))), x.to(y.dtype), y))
    return out
