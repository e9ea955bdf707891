"""Online tracker around the model's step: tracks kept in padded tensors, so state lives in the TensorDict.

One frame (docs/KEYS.md) goes through:

1. ``trk/*`` is built from the track bank (``bank/*``: the tracks alive at t-1, lost ones included, at
   their last or coasted box, with their history);
2. the model's forward (``ModelStep.associate``) writes ``out/*``;
3. association: pairs with transport probability ``exp(out/log_plan) >= match_prob``, one-to-one by
   descending probability (same class when ``same_class``); births: unmatched proposals with score
   ``>= birth_score``; lost tracks keep ``max_age`` frames, moved along the best mode of the tracklet
   branch's prediction (``out/pred_trk``) made at their last observed frame, so they can be
   re-associated after an occlusion; deaths after that;
4. ``det/id`` is set (the track id of each proposal, -1 none) and the model's memory write runs
   (``ModelStep.commit``), producing ``("next", "state", ...)``.

Everything the tracker carries from frame to frame is a tensor under ``bank/*`` (capacity ``M``), so
the same function runs inside ``env.rollout`` (``streammotp.tracking.env``) or in a plain loop.
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import Callable

import numpy as np
import torch
from tensordict import TensorDict

from streammotp.tracking.association import greedy_above
from streammotp.tracking.boxes import TrackedBoxes

BANK = "bank"


@dataclass
class OnlineConfig:
    """The tracker's knobs (conf/eval/default.yaml)."""

    match_prob: float = 0.2
    birth_score: float = 0.3
    max_age: int = 3
    same_class: bool = True
    output_coasted: bool = False
    coast_score_decay: float = 0.5


@dataclass
class ModelStep:
    """The model's step split for online use: the forward (``out/*``) and the memory write.

    ``associate(td) -> td`` writes ``out/*`` from the frame, ``trk/*`` and ``state/*``;
    ``commit(td) -> td`` reads ``det/id`` and writes ``("next", "state", ...)``.
    """

    associate: Callable[[TensorDict], TensorDict]
    commit: Callable[[TensorDict], TensorDict]
    history_len: int
    num_modes: int
    future_len: int
    agent_to_global: Callable | None = None


def empty_bank(capacity: int, history_len: int, coast_len: int) -> TensorDict:
    """A bank with no track: ``bank/*`` tensors, ``[M, ...]``; ``next_id`` counts ids given so far."""
    M, Th, Tc = capacity, history_len, coast_len
    f64, f32 = torch.float64, torch.float32
    return TensorDict({
        "mask": torch.zeros(M, dtype=torch.bool), "id": torch.full((M,), -1, dtype=torch.int64),
        "cls": torch.zeros(M, dtype=torch.int64), "xyz": torch.zeros(M, 3, dtype=f64),
        "wlh": torch.zeros(M, 3, dtype=f32), "yaw": torch.zeros(M, dtype=f64),
        "vel": torch.zeros(M, 2, dtype=f32), "score": torch.zeros(M, dtype=f32),
        "t": torch.zeros(M, dtype=f64),
        "hist_xy": torch.zeros(M, Th, 2, dtype=f64), "hist_yaw": torch.zeros(M, Th, dtype=f64),
        "hist_t": torch.zeros(M, Th, dtype=f64), "hist_mask": torch.zeros(M, Th, dtype=torch.bool),
        "age": torch.zeros(M, dtype=torch.int64),
        "coast_xy": torch.zeros(M, Tc, 2, dtype=f64), "coast_yaw": torch.zeros(M, Tc, dtype=f64),
        "next_id": torch.zeros((), dtype=torch.int64),
    }, batch_size=[])


TRK_KEYS = ("mask", "id", "cls", "xyz", "wlh", "yaw", "vel", "score", "t", "hist_xy", "hist_yaw", "hist_t",
            "hist_mask")


def bank_to_trk(bank: TensorDict, num_slots: int) -> TensorDict:
    """``trk/*`` (KEYS.md) of ``num_slots`` slots from the bank (capacity must equal num_slots)."""
    if bank["mask"].shape[0] != num_slots:
        raise ValueError(f"track bank capacity {bank['mask'].shape[0]} != tracklet slots {num_slots}")
    return TensorDict({k: bank[k].clone() for k in TRK_KEYS}, batch_size=[])


def _np(x: torch.Tensor) -> np.ndarray:
    return x.detach().cpu().numpy()


class OnlineTracker:
    """Runs the model over one scene at a time; ``step(frame_td, bank, state)`` per keyframe."""

    def __init__(self, model: ModelStep, cfg: OnlineConfig, capacity: int):
        self.model = model
        self.cfg = cfg
        self.capacity = capacity
        self.coast_len = model.future_len + 1
        self.dt = 0.5
        self.dropped_births = 0
        self.evicted = 0

    def new_bank(self) -> TensorDict:
        return empty_bank(self.capacity, self.model.history_len, self.coast_len)

    def step(self, frame: TensorDict, bank: TensorDict, state: TensorDict | None) -> tuple[TensorDict, TensorDict, TrackedBoxes]:
        """One keyframe. ``frame``: a frame record, batch ``[]``; returns (new bank, the model's
        td after the memory write (``("next", "state")`` inside), the boxes to report)."""
        td = frame.clone(False)
        td.set("trk", bank_to_trk(bank, self.capacity))
        if state is not None:
            td.set("state", state)
        td = self.model.associate(td.unsqueeze(0))  # the model's batch [1] is kept until the memory write
        new_bank, det_id, boxes = self.update_bank(td[0], bank)
        td.set(("det", "id"), det_id.unsqueeze(0))
        td = self.model.commit(td).squeeze(0)
        return new_bank, td, boxes

    def update_bank(self, td: TensorDict, bank: TensorDict) -> tuple[TensorDict, torch.Tensor, TrackedBoxes]:
        """Association, births, coasting and deaths from ``out/*``; returns (bank, det/id [N], boxes)."""
        cfg = self.cfg
        M = self.capacity
        det_mask = _np(td["det", "mask"]).astype(bool)
        N = det_mask.shape[0]
        t_now = float(td["timestamp"])
        b = {k: _np(v).copy() for k, v in bank.items()}
        trk_mask = b["mask"].astype(bool)
        plan = np.exp(_np(td["out", "log_plan"]).astype(np.float64))[:M, :N]
        score = np.where(trk_mask[:, None] & det_mask[None, :], plan, -1.0)
        if cfg.same_class:
            det_cls = _np(td["det", "cls"])
            score = np.where(b["cls"][:, None] == det_cls[None, :], score, -1.0)
        ti, dj = greedy_above(score, cfg.match_prob)

        det_id = np.full(N, -1, np.int64)
        det = {k: _np(td["det", k]) for k in ("xyz", "wlh", "yaw", "vel", "cls", "score")}

        coast = self._coast_paths(td, bank, t_now)

        matched = np.zeros(M, bool)
        matched[ti] = True
        det_id[dj] = b["id"][ti]
        self._observe(b, ti, dj, det, t_now)

        # lost this frame: coast along the prediction made now (first miss) or the stored one
        lost = trk_mask & ~matched
        first_miss = lost & (b["age"] == 0)
        b["coast_xy"][first_miss] = coast[first_miss]
        d = np.diff(coast[first_miss], axis=1)
        if d.size:
            yaw_c = np.arctan2(d[..., 1], d[..., 0])
            b["coast_yaw"][first_miss] = np.concatenate([yaw_c[:, :1], yaw_c], axis=1)
        b["age"][lost] += 1
        dead = lost & (b["age"] > cfg.max_age)
        b["mask"][dead] = False
        b["id"][dead] = -1
        alive_lost = np.nonzero(lost & ~dead)[0]
        if alive_lost.size:
            a = np.minimum(b["age"][alive_lost] - 1, self.coast_len - 1)
            xy = b["coast_xy"][alive_lost, a]
            yaw = b["coast_yaw"][alive_lost, a]
            self._push(b, alive_lost, xy, yaw, t_now)
            b["xyz"][alive_lost, :2] = xy
            b["yaw"][alive_lost] = yaw
            b["t"][alive_lost] = t_now

        # births
        free_det = det_mask.copy()
        free_det[dj] = False
        born = np.nonzero(free_det & (det["score"] >= cfg.birth_score))[0]
        born = born[np.argsort(-det["score"][born], kind="stable")]
        free_slots = np.nonzero(~b["mask"])[0]
        if born.size > free_slots.size and alive_lost.size:
            # a full bank makes room for new detections by dropping the longest-lost tracks first
            need = min(born.size - free_slots.size, alive_lost.size)
            order = np.lexsort((b["score"][alive_lost], -b["age"][alive_lost]))
            evict = alive_lost[order[:need]]
            b["mask"][evict] = False
            b["id"][evict] = -1
            self.evicted += int(evict.size)
            alive_lost = np.setdiff1d(alive_lost, evict)
            free_slots = np.nonzero(~b["mask"])[0]
        if born.size > free_slots.size:
            self.dropped_births += int(born.size - free_slots.size)
            born = born[: free_slots.size]
        slots = free_slots[: born.size]
        if born.size:
            nid = int(b["next_id"])
            b["id"][slots] = np.arange(nid, nid + born.size)
            b["next_id"] = np.asarray(nid + born.size)
            b["mask"][slots] = True
            b["cls"][slots] = det["cls"][born]
            b["hist_mask"][slots] = False
            det_id[born] = b["id"][slots]
            self._observe(b, slots, born, det, t_now)

        boxes = self._report(td, b, det_id, det, alive_lost)
        new_bank = TensorDict({k: torch.as_tensor(v) for k, v in b.items()}, batch_size=[])
        return new_bank, torch.as_tensor(det_id), boxes

    def _coast_paths(self, td: TensorDict, bank: TensorDict, t_now: float) -> np.ndarray:
        """Where each tracklet goes from t on, global xy ``[M, Tf+1, 2]``: the best mode of the
        tracklet branch (``out/pred_trk``, agent frame of the tracklet at t-1); constant velocity when
        the model has no tracklet branch (``model.dual_stream=false``)."""
        M = self.capacity
        if ("out", "pred_trk") in td.keys(True):
            best = td["out", "prob_trk"].argmax(-1)
            mu = td["out", "pred_trk"][torch.arange(M), best, :, :2]
            return _np(self._to_global(mu[:, None], bank["xyz"][:, :2], bank["yaw"])[:, 0])
        steps = t_now - _np(bank["t"])[:, None] + self.dt * np.arange(self.coast_len)[None]
        return _np(bank["xyz"])[:, None, :2] + _np(bank["vel"]).astype(np.float64)[:, None] * steps[..., None]

    def _to_global(self, xy_agent: torch.Tensor, origin_xy: torch.Tensor, origin_yaw: torch.Tensor) -> torch.Tensor:
        """Agent-frame ``[n, K, T, 2]`` -> global float64 via the model's one geometry utility."""
        fn = self.model.agent_to_global
        if fn is None:
            from streammotp.model.geometry import agent_to_global as fn
        return fn(xy_agent, origin_xy.to(torch.float64)[:, None, :], origin_yaw.to(torch.float64)[:, None])

    @staticmethod
    def _push(b: dict, rows: np.ndarray, xy: np.ndarray, yaw: np.ndarray, t: float) -> None:
        for k in ("hist_xy", "hist_yaw", "hist_t", "hist_mask"):
            b[k][rows] = np.roll(b[k][rows], -1, axis=1)
        b["hist_xy"][rows, -1] = xy
        b["hist_yaw"][rows, -1] = yaw
        b["hist_t"][rows, -1] = t
        b["hist_mask"][rows, -1] = True

    def _observe(self, b: dict, rows: np.ndarray, cols: np.ndarray, det: dict, t: float) -> None:
        if rows.size == 0:
            return
        b["xyz"][rows] = det["xyz"][cols]
        b["wlh"][rows] = det["wlh"][cols]
        b["yaw"][rows] = det["yaw"][cols]
        b["vel"][rows] = np.nan_to_num(det["vel"][cols])
        b["score"][rows] = det["score"][cols]
        b["cls"][rows] = det["cls"][cols]
        b["t"][rows] = t
        b["age"][rows] = 0
        self._push(b, rows, det["xyz"][cols, :2], det["yaw"][cols], t)

    def _report(self, td: TensorDict, b: dict, det_id: np.ndarray, det: dict, lost_rows: np.ndarray) -> TrackedBoxes:
        """Boxes of this frame: every proposal with an id, its proposal-branch futures in global xy."""
        j = np.nonzero(det_id >= 0)[0]
        pred = td["out", "pred_det"][torch.as_tensor(j)]  # [n, K, Tf, 5]
        probs = _np(td["out", "prob_det"][torch.as_tensor(j)])
        jt = torch.as_tensor(j)
        modes = _np(self._to_global(pred[..., :2], td["det", "xyz"][jt, :2], td["det", "yaw"][jt]))
        boxes = TrackedBoxes(xyz=det["xyz"][j].astype(np.float64), wlh=det["wlh"][j], yaw=det["yaw"][j],
                             vel=np.nan_to_num(det["vel"][j]), cls=det["cls"][j], score=det["score"][j],
                             track_id=det_id[j], slot=j.astype(np.int64), modes=modes, probs=probs)
        if not self.cfg.output_coasted or lost_rows.size == 0:
            return boxes
        r = lost_rows
        a = b["age"][r]
        tf = modes.shape[2] if modes.size else self.model.future_len
        k = probs.shape[1] if probs.size else self.model.num_modes
        cm = np.zeros((r.size, k, tf, 2))
        for i, (row, age) in enumerate(zip(r, a)):
            rest = b["coast_xy"][row, age:age + tf]
            pad = np.repeat(rest[-1:], tf - rest.shape[0], axis=0) if rest.shape[0] < tf else rest[:0]
            cm[i, :] = np.concatenate([rest, pad])[None]
        coasted = TrackedBoxes(
            xyz=b["xyz"][r], wlh=b["wlh"][r], yaw=b["yaw"][r], vel=b["vel"][r], cls=b["cls"][r],
            score=(b["score"][r] * self.cfg.coast_score_decay ** a).astype(np.float32), track_id=b["id"][r],
            slot=np.full(r.size, -1, np.int64), modes=cm, probs=np.full((r.size, k), 1.0 / k))
        return _concat(boxes, coasted)


def _concat(a: TrackedBoxes, b: TrackedBoxes) -> TrackedBoxes:
    names = ("xyz", "wlh", "yaw", "vel", "cls", "score", "track_id", "slot", "modes", "probs")
    return TrackedBoxes(**{n: np.concatenate([getattr(a, n), getattr(b, n)]) for n in names})
