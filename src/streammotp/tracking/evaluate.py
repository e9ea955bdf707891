"""The evaluation path: track + predict whole scenes of a split, write the two files, score them.

``evaluate_model(model, store, split, eval_cfg)`` is what the trainer calls for validation and what
``motp-eval`` runs; ``evaluate_baseline`` runs the Kalman baseline through the same loop, writers
and metrics.
"""

from __future__ import annotations

import json
import logging
import tempfile
from dataclasses import replace
from pathlib import Path
from typing import Any, Mapping

import numpy as np
import torch

from streammotp.config_types import build
from streammotp.nusc.jsonfile import load_json
from streammotp.tracking.boxes import TrackedBoxes
from streammotp.tracking.config import EvalConfig, KalmanConfig
from streammotp.tracking.kalman import KalmanTracker
from streammotp.tracking.online import ModelStep, OnlineTracker
from streammotp.tracking.runner import KalmanSceneTracker, ModelSceneTracker, RunStats, SceneTracker, run_split
from streammotp.tracking.writers import ResultsCollector

log = logging.getLogger(__name__)

DEVKIT_PREDICTION_FILE = "predictions_devkit.json"


def model_step(model) -> ModelStep:
    """The model's core/writer split as the tracker uses it."""
    from streammotp.model import agent_to_global

    c = model.cfg
    return ModelStep(associate=model.core, commit=model.writer, history_len=c.history_len,
                     num_modes=c.num_modes, future_len=c.future_len, agent_to_global=agent_to_global,
                     prior_modes=c.n_prior_modes)


def make_model_tracker(model, store, cfg: EvalConfig) -> ModelSceneTracker:
    one_step = cfg.setting == "one_step"
    knobs = cfg.online()
    if one_step:  # tracklets are rebuilt from the GT every frame (Setting 1): nothing is ever lost or coasted
        knobs = replace(knobs, max_age=0, output_coasted=False)
    online = OnlineTracker(model_step(model), knobs, capacity=store.max_objects, gt_birth_ids=one_step)
    return ModelSceneTracker(online, gt_tracklets=one_step)


def make_kalman_tracker(cfg: EvalConfig) -> KalmanSceneTracker:
    kalman = build(KalmanConfig, cfg.kalman, "eval.kalman")
    return KalmanSceneTracker(KalmanTracker(kalman, cfg.horizon_steps, cfg.dt))


def prediction_agents(dataroot: str | Path) -> set[tuple[str, str]]:
    """(instance, sample) pairs of ``maps/prediction/prediction_scenes.json`` (Setting 1's agents)."""
    path = Path(dataroot) / "maps" / "prediction" / "prediction_scenes.json"
    if not path.is_file():
        raise FileNotFoundError(f"{path}: eval.setting=one_step needs the prediction challenge's agent list")
    data = load_json(path, ValueError, "no such file")
    out = set()
    for scene, entries in data.items():
        for e in entries:
            inst, _, sample = str(e).partition("_")
            if not sample:
                raise ValueError(f"{path}: scene {scene}: entry {e!r} is not '<instance>_<sample>'")
            out.add((inst, sample))
    return out


class _AgentFilter:
    """Setting 1: keep the futures of the detections whose GT instance is a challenge agent."""

    def __init__(self, store, agents: set[tuple[str, str]]):
        self.store = store
        self.agents = agents
        self.kept = 0

    def __call__(self, scene: int, frame, token: str, boxes: TrackedBoxes) -> np.ndarray:
        inst = frame["det", "gt_inst"].numpy()[np.maximum(boxes.slot, 0)]
        names = self.store.instance_tokens(scene)
        keep = np.array([s >= 0 and i >= 0 and (names[i], token) in self.agents for s, i in zip(boxes.slot, inst)],
                        dtype=bool)
        self.kept += int(keep.sum())
        return keep


def track_split(tracker: SceneTracker, store, split: str, cfg: EvalConfig,
                method: str) -> tuple[ResultsCollector, RunStats, dict]:
    """Run ``tracker`` over every scene of ``split``; returns the filled collector, timings, counters."""
    steps = min(cfg.horizon_steps, tracker.future_len)  # e.g. a model trained for a shorter future
    collector = ResultsCollector(steps, tracker.num_modes, cfg.dt, cfg.max_boxes, method=method,
                                 top_mode=cfg.top_mode)
    keep = None
    extra: dict[str, float] = {}
    if not cfg.predictions:
        keep = _no_futures
    elif cfg.setting == "one_step":
        keep = _AgentFilter(store, prediction_agents(store.index["dataroot"]))
    stats = run_split(store, split, tracker, collector, cfg.score_min, keep_prediction=keep)
    if isinstance(keep, _AgentFilter):
        extra["pred_agents"] = float(keep.kept)
    extra["capped_boxes"] = float(collector.capped_boxes)
    extra.update(tracker.counters())
    return collector, stats, extra


def _no_futures(scene: int, frame, token: str, boxes: TrackedBoxes) -> np.ndarray:
    return np.zeros(len(boxes), dtype=bool)


_GT_CACHE: dict[tuple[str, str, str, str | None], Any] = {}


def ground_truth(store, split: str):
    """The split's GT for scoring (the store's splits file resolves a custom split, as the reader did),
    loaded once per process (validation runs every few epochs)."""
    from streammotp.evaluation import load_ground_truth

    key = (store.index["dataroot"], store.index["version"], split, store.index.get("splits_file"))
    if key not in _GT_CACHE:
        _GT_CACHE[key] = load_ground_truth(*key[:3], splits_file=key[3])
    return _GT_CACHE[key]


def prediction_classes(cfg: EvalConfig) -> tuple[str, ...]:
    """Setting 2 scores prediction on the vehicle classes (paper), Setting 1 on all 7."""
    from streammotp.nusc.classes import TRACKING_CLASSES, VEHICLE_CLASSES

    return tuple(VEHICLE_CLASSES) if cfg.setting == "multi_step" else tuple(TRACKING_CLASSES)


def score_files(store, split: str, cfg: EvalConfig, tracking_path: Path, prediction_path: Path | None) -> dict[str, float]:
    """Metrics of the written files with ``streammotp.evaluation.score`` (what ``motp-score`` runs)."""
    from streammotp import evaluation

    return dict(evaluation.score(store.index["dataroot"], store.index["version"], split, str(tracking_path),
                                 str(prediction_path) if prediction_path else None, tp_recall=cfg.tp_recall,
                                 classes=prediction_classes(cfg), gt=ground_truth(store, split),
                                 splits_file=store.index.get("splits_file")))


def export_devkit(store, split: str, cfg: EvalConfig, prediction_path: Path, out_path: Path) -> Path:
    """The prediction file in the devkit's prediction-challenge format (the pairs our metrics score)."""
    from streammotp.evaluation.prediction import load_predictions
    from streammotp.evaluation.prediction_format import to_devkit

    gt = ground_truth(store, split)
    pf = load_predictions(prediction_path, gt)
    entries = to_devkit(pf, gt, int(round(cfg.horizon)), prediction_classes(cfg), cfg.tp_recall)
    with open(out_path, "w") as f:
        json.dump(entries, f)
    return out_path


def evaluate_tracker(tracker: SceneTracker, store, split: str, cfg: EvalConfig, out_dir: str | Path | None = None,
                     method: str = "streammotp") -> tuple[dict[str, float], dict[str, Path]]:
    """Track, write ``tracking_results.json`` + ``predictions.json`` into ``out_dir``, score."""
    collector, stats, extra = track_split(tracker, store, split, cfg, method)
    tmp = None
    if out_dir is None:
        tmp = tempfile.TemporaryDirectory(prefix="motp-eval-")
        out_dir = tmp.name
    out = Path(out_dir)
    trk_path, pred_path = collector.write(out)
    files = {"tracking": trk_path, "predictions": pred_path} if cfg.predictions else {"tracking": trk_path}
    metrics: dict[str, float] = {"ms_per_frame": stats.ms_per_frame, **extra}
    try:
        if cfg.export_devkit and cfg.predictions:
            files["predictions_devkit"] = export_devkit(store, split, cfg, pred_path, out / DEVKIT_PREDICTION_FILE)
        if cfg.score:
            if collector.num_boxes == 0:
                raise RuntimeError(f"the tracker reported no box on split {split!r}: nothing to score "
                                   f"(eval.score_min={cfg.score_min}, eval.birth_score={cfg.birth_score}?)")
            metrics.update(score_files(store, split, cfg, trk_path, pred_path if cfg.predictions else None))
    finally:
        if tmp is not None:
            tmp.cleanup()
            files = {}
    return metrics, files


@torch.no_grad()
def evaluate_model(model, store, split: str, eval_cfg: EvalConfig | Mapping[str, Any],
                   out_dir: str | Path | None = None) -> dict[str, float]:
    """Validation entry for the trainer: metric keys (docs/design.md) (+ ``ms_per_frame``) of ``model`` on ``split``."""
    cfg = eval_cfg if isinstance(eval_cfg, EvalConfig) else build(EvalConfig, eval_cfg, "eval")
    model = getattr(model, "module", model)  # DDP / compiled wrappers hold the StreamMOTP as .module
    was_training = model.training
    model.eval()
    try:
        metrics, _ = evaluate_tracker(make_model_tracker(model, store, cfg), store, split, cfg, out_dir)
    finally:
        model.train(was_training)
    return metrics


def evaluate_baseline(store, split: str, eval_cfg: EvalConfig | Mapping[str, Any],
                      out_dir: str | Path | None = None) -> dict[str, float]:
    cfg = eval_cfg if isinstance(eval_cfg, EvalConfig) else build(EvalConfig, eval_cfg, "eval")
    metrics, _ = evaluate_tracker(make_kalman_tracker(cfg), store, split, cfg, out_dir, method="kalman")
    return metrics
