"""Online tracker around the model's step: tracks kept in padded tensors, so state lives in the TensorDict.

One frame (docs/KEYS.md) goes through:

1. ``trk/*`` is built from the track bank (``bank/*``: the tracks alive at t-1, lost ones included, at
   their last or coasted box, with their history);
2. the model's forward (``ModelStep.associate``) writes ``out/*``;
3. association (``tracking.management``): inside the per-class gates around each track's predicted
   position now (``gate_m``), pairs with transport probability ``exp(out/log_plan) >= match_prob``,
   one-to-one either greedily by descending probability or by the dustbin-aware Hungarian
   (``assignment``); then a geometric second stage for leftover proposals (``second_stage_score``);
   births: unmatched proposals with score ``>= birth_score`` where no track already stands
   (``birth_suppress_scale``), tentative (not reported) until ``min_hits`` matches, as the Kalman's;
   lost tracks keep ``max_age`` frames, coasting along the tracklet branch's best mode
   (``out/pred_trk``), so they can be re-associated after an occlusion. ``coast_history=false`` keeps a lost track's last observed box,
   time and history (the model then sees the real time gap); ``true`` writes the coasted boxes into
   the history as if observed;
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
from streammotp.tracking.management import centre_gate, dustbin_assignment, gated_nearest, occupied
from streammotp.tracking.boxes import TrackedBoxes, concat_boxes
from streammotp.tracking.config import OnlineConfig

BANK = "bank"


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
    prior_modes: int = 0  # the first modes are on the model's motion prior: a track's path is the best of them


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
        "age": torch.zeros(M, dtype=torch.int64), "hits": torch.zeros(M, dtype=torch.int64),
        "coast_xy": torch.zeros(M, Tc, 2, dtype=f64), "coast_yaw": torch.zeros(M, Tc, dtype=f64),
        "next_id": torch.zeros((), dtype=torch.int64), "frames": torch.zeros((), dtype=torch.int64),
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
    """Runs the model over one scene at a time; ``step(frame_td, bank, state)`` per keyframe.

    ``gt_birth_ids``: a proposal with a GT instance starts its track under that instance index
    (Setting 1, where tracklets are the GT's, so a track keeps one id across frames).
    """

    def __init__(self, model: ModelStep, cfg: OnlineConfig, capacity: int, gt_birth_ids: bool = False):
        self.model = model
        self.cfg = cfg
        self.capacity = capacity
        self.coast_len = model.future_len + 1
        self.gt_birth_ids = gt_birth_ids
        self.gates = cfg.gates()
        self.unknown_speed = cfg.unknown_speeds()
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
        det = {k: _np(td["det", k]) for k in ("xyz", "wlh", "yaw", "vel", "cls", "score")}
        gap = np.maximum(np.rint((t_now - b["t"]) / cfg.dt), 1).astype(np.int64)  # frames since the last box
        path = self._paths(td, bank)  # [M, Tf+1, 2]: step s = where the track is s+1 frames after its box
        now_xy = path[np.arange(M), np.minimum(gap - 1, self.coast_len - 1)]
        ti, dj = self._associate(td, b, det, trk_mask, det_mask, now_xy, gap)

        det_id = np.full(N, -1, np.int64)
        det_row = np.full(N, -1, np.int64)  # the bank row of each proposal's track
        matched = np.zeros(M, bool)
        matched[ti] = True
        det_id[dj] = b["id"][ti]
        det_row[dj] = ti
        b["hits"][ti] += 1
        self._observe(b, ti, dj, det, t_now)

        lost = trk_mask & ~matched
        alive_lost = self._coast(b, lost, path, t_now)

        free_det = det_mask.copy()
        free_det[dj] = False
        born = np.nonzero(free_det & (det["score"] >= cfg.birth_score))[0]
        if cfg.birth_suppress_scale is not None and born.size:
            stand_rows = np.concatenate([ti, alive_lost])
            stand_xy = np.concatenate([det["xyz"][dj, :2], now_xy[alive_lost]])
            busy = occupied(det["xyz"][born, :2], det["cls"][born], stand_xy, b["cls"][stand_rows],
                            self.gates[det["cls"][born]] * cfg.birth_suppress_scale)
            born = born[~busy]
        alive_lost = self._births(td, b, det, det_id, det_row, born, alive_lost, t_now)

        confirmed = (b["hits"] >= cfg.min_hits) | (int(b["frames"]) < cfg.min_hits)
        b["frames"] = np.asarray(int(b["frames"]) + 1)
        boxes = self._report(td, b, det_id, det_row, det, alive_lost, confirmed)
        new_bank = TensorDict({k: torch.as_tensor(v) for k, v in b.items()}, batch_size=[])
        return new_bank, torch.as_tensor(det_id), boxes

    def _associate(self, td: TensorDict, b: dict, det: dict, trk_mask: np.ndarray, det_mask: np.ndarray,
                   now_xy: np.ndarray, gap: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        """Tracklet-proposal matches ``(rows, cols)``: the plan (greedy, or the dustbin-aware Hungarian),
        inside the per-class gates, then the geometric second stage for what is left."""
        cfg = self.cfg
        M, N = trk_mask.shape[0], det_mask.shape[0]
        plan = np.exp(_np(td["out", "log_plan"]).astype(np.float64))  # [M+1, N+1], dustbins last
        allowed = trk_mask[:, None] & det_mask[None, :] & (b["cls"][:, None] == det["cls"][None, :])
        gate = None
        if self.gates is not None:
            gate = self.gates[b["cls"]] * (1.0 + cfg.gate_growth * (gap - 1))
            if self.unknown_speed is not None and not bool(td.get("vel_known", True)):
                # a track seen once by a detector without velocities: its path stands still, the object may not
                gate = gate + (b["hits"] <= 1) * self.unknown_speed[b["cls"]] * cfg.dt * gap
            allowed &= centre_gate(now_xy, det["xyz"][:, :2], gate)
        if cfg.assignment == "greedy":
            ti, dj = greedy_above(np.where(allowed, plan[:M, :N], -1.0), cfg.match_prob)
        else:
            ti, dj = dustbin_assignment(plan, allowed, cfg.match_prob)
        if cfg.second_stage_score is not None:
            rest_t = np.flatnonzero(trk_mask & ~np.isin(np.arange(M), ti))
            rest_d = np.flatnonzero(det_mask & ~np.isin(np.arange(N), dj) & (det["score"] >= cfg.second_stage_score))
            r2, c2 = gated_nearest(now_xy[rest_t], det["xyz"][rest_d, :2], b["cls"][rest_t], det["cls"][rest_d],
                                   gate[rest_t] * cfg.second_stage_gate_scale)
            ti, dj = np.concatenate([ti, rest_t[r2]]), np.concatenate([dj, rest_d[c2]])
        return ti, dj

    def _coast(self, b: dict, lost: np.ndarray, path: np.ndarray, t_now: float) -> np.ndarray:
        """Age the tracks missed this frame, drop the dead (past ``max_age``); returns the
        rows still alive. ``coast_history``: the coasted box becomes the track's box and history entry
        (the paper-era tracker); otherwise the track keeps its last observed box and time, and only
        ``coast_xy`` (this frame's prediction from that box) moves."""
        cfg = self.cfg
        if cfg.coast_history:
            refresh = lost & (b["age"] == 0)  # the prediction made at the first miss is followed
        else:
            refresh = lost
        b["coast_xy"][refresh] = path[refresh]
        b["coast_yaw"][refresh] = self._path_yaw(path[refresh], b["yaw"][refresh])
        b["age"][lost] += 1
        dead = lost & (b["age"] > cfg.max_age)
        b["mask"][dead] = False
        b["id"][dead] = -1
        alive_lost = np.nonzero(lost & ~dead)[0]
        if cfg.coast_history and alive_lost.size:
            a = np.minimum(b["age"][alive_lost] - 1, self.coast_len - 1)
            xy = b["coast_xy"][alive_lost, a]
            yaw = b["coast_yaw"][alive_lost, a]
            self._push(b, alive_lost, xy, yaw, t_now)
            b["xyz"][alive_lost, :2] = xy
            b["yaw"][alive_lost] = yaw
            b["t"][alive_lost] = t_now
        return alive_lost

    def _path_yaw(self, path: np.ndarray, last_yaw: np.ndarray) -> np.ndarray:
        """Heading along each coasted path ``[n, T, 2]`` (its first step taken from the track's box);
        the last yaw where a step is shorter than ``coast_min_step_m`` (a parked car stays as it was)."""
        if path.shape[0] == 0:
            return np.zeros(path.shape[:2])
        d = np.diff(path, axis=1)
        d = np.concatenate([d[:, :1], d], axis=1)
        yaw = np.arctan2(d[..., 1], d[..., 0])
        short = np.linalg.norm(d, axis=-1) < self.cfg.coast_min_step_m
        yaw = np.where(short, np.nan, yaw)
        out = np.empty_like(yaw)
        prev = last_yaw.astype(np.float64)
        for s in range(yaw.shape[1]):
            prev = np.where(np.isnan(yaw[:, s]), prev, yaw[:, s])
            out[:, s] = prev
        return out

    def _births(self, td: TensorDict, b: dict, det: dict, det_id: np.ndarray, det_row: np.ndarray,
                born: np.ndarray, alive_lost: np.ndarray, t_now: float) -> np.ndarray:
        """Start a track for each proposal of ``born`` (highest score first) in a free slot, making room
        by dropping the longest-lost tracks when the bank is full; returns the lost rows still alive.
        With ``gt_birth_ids`` a birth on a GT instance whose track the plan left unmatched replaces it
        (one object, one id)."""
        born = born[np.argsort(-det["score"][born], kind="stable")]
        if self.gt_birth_ids and born.size and alive_lost.size:
            gt = _np(td["det", "gt_inst"])[born]
            stale = alive_lost[np.isin(b["id"][alive_lost], gt[gt >= 0])]
            b["mask"][stale] = False
            b["id"][stale] = -1
            alive_lost = np.setdiff1d(alive_lost, stale)
        free_slots = np.nonzero(~b["mask"])[0]
        if born.size > free_slots.size and alive_lost.size:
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
            ids = np.arange(nid, nid + born.size)
            b["next_id"] = np.asarray(nid + born.size)
            if self.gt_birth_ids:  # the GT instance's index, unless a track holds it already (a wrong match)
                gt = _np(td["det", "gt_inst"])[born]
                taken = np.isin(gt, b["id"][b["mask"]])
                ids = np.where((gt >= 0) & ~taken, gt, ids)
            b["id"][slots] = ids
            b["mask"][slots] = True
            b["cls"][slots] = det["cls"][born]
            b["hist_mask"][slots] = False
            b["hits"][slots] = 1
            det_id[born] = b["id"][slots]
            det_row[born] = slots
            self._observe(b, slots, born, det, t_now)
        return alive_lost

    def _paths(self, td: TensorDict, bank: TensorDict) -> np.ndarray:
        """Where each track goes after its box, global xy ``[M, Tf+1, 2]`` (step s = s+1 frames after
        ``bank/t``): the best mode of the tracklet branch (``out/pred_trk``, agent frame of the
        tracklet's box; the best of the motion prior's modes when it has some); constant velocity when
        the model has no tracklet branch."""
        M = self.capacity
        if ("out", "pred_trk") in td.keys(True):
            from streammotp.model.geo_affinity import best_mode

            best = best_mode(td["out", "prob_trk"], self.model.prior_modes)
            mu = td["out", "pred_trk"][torch.arange(M), best, :, :2]
            return _np(self._to_global(mu[:, None], bank["xyz"][:, :2], bank["yaw"])[:, 0])
        steps = self.cfg.dt * (1 + np.arange(self.coast_len))[None]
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

    def _score(self, score: np.ndarray, hits: np.ndarray) -> np.ndarray:
        """``tracking_score``: the detection score, times ``1 - exp(-hits / track_score_hits)`` when that
        is > 0 (a track's mean score, which the devkit ranks by, then favours tracks seen often)."""
        h = self.cfg.track_score_hits
        if h <= 0:
            return score
        return (score * (1.0 - np.exp(-hits / h))).astype(np.float32)

    def _report(self, td: TensorDict, b: dict, det_id: np.ndarray, det_row: np.ndarray, det: dict,
                lost_rows: np.ndarray, confirmed: np.ndarray) -> TrackedBoxes:
        """Boxes of this frame: every proposal of a confirmed track, its proposal-branch futures in
        global xy; with ``output_coasted`` also the lost tracks at their coasted box."""
        rows = det_row
        j = np.nonzero((rows >= 0) & confirmed[np.maximum(rows, 0)])[0]
        jt = torch.as_tensor(j)
        pred = td["out", "pred_det"][jt]  # [n, K, Tf, 5]
        probs = _np(td["out", "prob_det"][jt])
        modes = _np(self._to_global(pred[..., :2], td["det", "xyz"][jt, :2], td["det", "yaw"][jt]))
        boxes = TrackedBoxes(xyz=det["xyz"][j].astype(np.float64), wlh=det["wlh"][j], yaw=det["yaw"][j],
                             vel=np.nan_to_num(det["vel"][j]), cls=det["cls"][j],
                             score=self._score(det["score"][j], b["hits"][rows[j]]),
                             track_id=det_id[j], slot=j.astype(np.int64), modes=modes, probs=probs)
        r = lost_rows[confirmed[lost_rows]] if lost_rows.size else lost_rows
        if not self.cfg.output_coasted or r.size == 0:
            return boxes
        now = np.minimum(b["age"][r] - 1, self.coast_len - 1)  # coast_xy index of where each one is now
        tf = modes.shape[2] if modes.size else self.model.future_len
        k = probs.shape[1] if probs.size else self.model.num_modes
        idx = np.minimum(now[:, None] + 1 + np.arange(tf)[None], self.coast_len - 1)
        cm = np.repeat(b["coast_xy"][r[:, None], idx][:, None], k, axis=1)
        xyz = b["xyz"][r].copy()
        xyz[:, :2] = b["coast_xy"][r, now]
        yaw = b["coast_yaw"][r, now]
        coasted = TrackedBoxes(
            xyz=xyz, wlh=b["wlh"][r], yaw=yaw, vel=b["vel"][r], cls=b["cls"][r],
            score=(self._score(b["score"][r], b["hits"][r]) * self.cfg.coast_score_decay ** b["age"][r]).astype(np.float32),
            track_id=b["id"][r], slot=np.full(r.size, -1, np.int64), modes=cm, probs=np.full((r.size, k), 1.0 / k))
        return concat_boxes(boxes, coasted)
