"""The scene loop shared by the model and the baseline: whole scenes of a split, frames in order."""

from __future__ import annotations

import time
from dataclasses import dataclass, field
from typing import Protocol

import numpy as np
import torch
from tensordict import TensorDict

from streammotp.tracking.boxes import TrackedBoxes, frame_detections
from streammotp.tracking.kalman import KalmanTracker
from streammotp.tracking.online import OnlineTracker
from streammotp.tracking.writers import ResultsCollector


class SceneTracker(Protocol):
    """Anything that tracks one scene at a time: what :func:`run_split` and ``tracking.evaluate`` need of a
    tracker, so a new one is a class with these members (the two below are the model's and the Kalman's)."""

    num_modes: int
    """K, the futures each box carries (``TrackedBoxes.modes [n, K, T, 2]``)."""
    future_len: int
    """T, the most future steps a box can carry; the written futures are cut to ``eval.horizon`` within it."""

    def reset(self) -> None:
        """Forget everything: the next ``step`` is the first frame of a scene."""

    def step(self, frame: TensorDict) -> TrackedBoxes:
        """The boxes reported for ``frame`` (one frame record, the next in time)."""

    def counters(self) -> dict[str, float]:
        """Counts to report beside the metrics (e.g. ``dropped_births``), summed over the scenes so far."""


def prefilter(frame: TensorDict, score_min: float) -> TensorDict:
    """The frame with detections below ``score_min`` masked out (the eval score pre-filter)."""
    if score_min <= 0:
        return frame
    frame = frame.clone(False)
    frame.set(("det", "mask"), frame["det", "mask"] & (frame["det", "score"] >= score_min))
    return frame


class KalmanSceneTracker:
    """The baseline behind the SceneTracker interface (reads the frame's detections only)."""

    def __init__(self, tracker: KalmanTracker):
        self.tracker = tracker
        self.num_modes = len(tracker.cfg.modes)
        self.future_len = tracker.horizon_steps

    def reset(self) -> None:
        self.tracker.reset()

    def step(self, frame: TensorDict) -> TrackedBoxes:
        return self.tracker.step(frame_detections(frame), float(frame["timestamp"]))

    def counters(self) -> dict[str, float]:
        return {}


class ModelSceneTracker:
    """The model's online tracker behind the SceneTracker interface (bank + model state kept here)."""

    def __init__(self, tracker: OnlineTracker, gt_tracklets: bool = False):
        self.tracker = tracker
        self.gt_tracklets = gt_tracklets
        self.num_modes = tracker.model.num_modes
        self.future_len = tracker.model.future_len
        self.reset()

    def reset(self) -> None:
        self.bank = self.tracker.new_bank()
        self.state = None
        self.first = True

    @torch.no_grad()
    def step(self, frame: TensorDict) -> TrackedBoxes:
        frame = frame.clone(False)
        frame.set("is_init", torch.tensor([self.first]))
        self.first = False
        if self.gt_tracklets:
            bank = self._bank_from_frame(frame)
        else:
            bank = self.bank
        self.bank, td, boxes = self.tracker.step(frame, bank, self.state)
        self.state = td["next", "state"] if ("next", "state") in td.keys(True) else None
        return boxes

    def counters(self) -> dict[str, float]:
        return {"dropped_births": float(self.tracker.dropped_births)}

    def _bank_from_frame(self, frame: TensorDict) -> TensorDict:
        """Setting 1: the tracklets are the frame record's own (GT association up to t-1), confirmed,
        under their GT instance index; births take their GT instance too, so ids hold across frames."""
        bank = self.tracker.new_bank()
        trk = frame["trk"]
        for k in ("mask", "id", "cls", "xyz", "wlh", "yaw", "vel", "score", "t", "hist_xy", "hist_yaw", "hist_t",
                  "hist_mask"):
            bank.set(k, trk[k].to(bank[k].dtype).clone())
        bank.set("id", torch.where(trk["mask"], trk["id"], torch.full_like(trk["id"], -1)))
        bank.set("hits", torch.where(trk["mask"], self.tracker.cfg.min_hits, 0).to(torch.int64))
        bank.set("frames", frame["frame_idx"].clone().to(torch.int64))
        # ids of births without a GT instance stay clear of the GT instance indices
        bank.set("next_id", torch.tensor(1_000_000 + int(frame["frame_idx"]) * 10_000))
        return bank


@dataclass
class RunStats:
    scenes: int = 0
    frames: int = 0
    seconds: float = 0.0
    per_scene_ms: list[float] = field(default_factory=list)

    @property
    def ms_per_frame(self) -> float:
        return 1000.0 * self.seconds / max(self.frames, 1)


def run_split(store, split: str, tracker: SceneTracker, collector: ResultsCollector, score_min: float = 0.0,
              sample_tokens=None, scenes=None, keep_prediction=None) -> RunStats:
    """Track every scene of ``split`` in temporal order into ``collector``; every sample gets an entry.

    ``keep_prediction(scene, frame, sample_token, boxes) -> bool [n]`` (optional) selects the boxes
    whose futures go into the prediction file (Setting 1's agent list); all boxes are tracked.
    """
    from streammotp.tracking.store_access import sample_token_of, scene_key, split_scenes, split_sample_tokens

    stats = RunStats()
    for scene in (split_scenes(store, split) if scenes is None else scenes):
        frames = store.scene_frames(scene)
        tracker.reset()
        t0 = time.perf_counter()
        key = scene_key(scene)
        order = np.argsort(frames["frame_idx"].numpy(), kind="stable")
        for t in order:
            frame = prefilter(frames[int(t)], score_min)
            boxes = tracker.step(frame)
            token = sample_token_of(store, frame)
            pred_mask = None if keep_prediction is None else keep_prediction(scene, frame, token, boxes)
            collector.add(token, key, boxes, pred_mask)
        dt = time.perf_counter() - t0
        stats.scenes += 1
        stats.frames += len(order)
        stats.seconds += dt
        stats.per_scene_ms.append(1000.0 * dt)
    collector.ensure_samples(split_sample_tokens(store, split) if sample_tokens is None else sample_tokens)
    return stats
