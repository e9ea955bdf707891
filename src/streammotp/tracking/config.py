"""Typed configuration of tracking and evaluation: the ``eval`` config group's schema (conf/eval/): the
learned tracker's knobs (:class:`OnlineConfig`) and what ``motp-eval`` and the trainer's validation run and
write (:class:`EvalConfig`). Plain dataclasses without torch, so that composing a config stays light
(:func:`streammotp.config_types.register`)."""

from __future__ import annotations

from dataclasses import dataclass, field, fields
from typing import Any

import numpy as np

from streammotp.evaluation.prediction import check_tp_recall

TOP_MODES = ("probability", "consensus")


def check_top_mode(top_mode: str) -> None:
    """Refuse an ``eval.top_mode`` that is none of :data:`TOP_MODES`, naming it."""
    if top_mode not in TOP_MODES:
        raise ValueError(f"eval.top_mode={top_mode!r}; expected one of {TOP_MODES}")



@dataclass
class OnlineConfig:
    """The tracker's knobs (``eval.*``; ``extensions=paper`` turns the track management of the ``full``
    extension off: greedy plan matching and nothing else). A plan entry is a match only within one class."""

    match_prob: float = 0.2  # a tracklet-proposal pair is matched when exp(log_plan) >= this (one-to-one, greedy)
    birth_score: float = 0.3  # unmatched proposals at or above this score start a track
    max_age: int = 3  # frames a lost track is kept (coasting on its tracklet-branch prediction); 0 = none
    output_coasted: bool = False  # also report lost tracks' predicted boxes in the submission
    coast_score_decay: float = 0.5  # their tracking_score = last score * decay ** age
    # Track management around the plan (extensions=full turns these on; see conf/extensions/)
    # greedy: descending plan probability | hungarian: max log-likelihood, never against a dustbin
    assignment: str = "greedy"
    gate_m: dict[str, float] | None = None  # per-class gate (m) around each track's predicted position now; None = no gate
    gate_growth: float = 0.5  # a track lost g frames gets gate * (1 + growth * (g - 1))
    min_hits: int = 1  # a track is reported once matched this often (tentative before, as the Kalman's)
    # leftover proposals at or above this score meet the unmatched tracks by distance; None = off ...
    second_stage_score: float | None = None
    second_stage_gate_scale: float = 1.0  # ... inside gate_m * this
    birth_suppress_scale: float | None = None  # no birth within gate_m * this of a track of its class; None = off
    coast_history: bool = True  # True: coasted boxes enter the track's history as observed | False: masked, real time gaps
    coast_min_step_m: float = 0.0  # a coasted step shorter than this keeps the last yaw (a parked car keeps its heading)
    track_score_hits: float = 0.0  # >0: tracking_score = detection score * (1 - exp(-hits / this))
    # m/s per class (needs gate_m): a track seen once, by a detector without velocities, gets gate + speed x gap
    unknown_velocity_speed: dict[str, float] | None = None
    dt: float = 0.5  # prediction step (s): the nuScenes keyframe spacing

    def __post_init__(self) -> None:
        if self.assignment not in ("greedy", "hungarian"):
            raise ValueError(f"eval.assignment={self.assignment!r}; expected greedy or hungarian")
        if self.min_hits < 1:
            raise ValueError(f"eval.min_hits must be >= 1, got {self.min_hits}")
        if self.gate_m is not None:
            from streammotp.nusc.classes import TRACKING_CLASSES

            if set(self.gate_m) != set(TRACKING_CLASSES):
                raise ValueError(f"eval.gate_m must give a gate (m) for each of {list(TRACKING_CLASSES)}, "
                                 f"got {sorted(self.gate_m)}")
        if self.unknown_velocity_speed is not None:
            from streammotp.nusc.classes import TRACKING_CLASSES

            unknown = set(self.unknown_velocity_speed) - set(TRACKING_CLASSES)
            if unknown:
                raise ValueError(f"eval.unknown_velocity_speed: unknown class(es) {sorted(unknown)}; "
                                 f"expected some of {list(TRACKING_CLASSES)}")
        needs_gate = {"second_stage_score": self.second_stage_score, "birth_suppress_scale": self.birth_suppress_scale,
                      "unknown_velocity_speed": self.unknown_velocity_speed}
        for name, value in needs_gate.items():
            if value is not None and self.gate_m is None:
                raise ValueError(f"eval.{name}={value} needs eval.gate_m (the per-class gates it scales)")

    def gates(self) -> np.ndarray | None:
        """Per-class gate in metres, indexed by tracking class (None: no gating)."""
        if self.gate_m is None:
            return None
        from streammotp.nusc.classes import TRACKING_CLASSES

        return np.asarray([float(self.gate_m[c]) for c in TRACKING_CLASSES])

    def unknown_speeds(self) -> np.ndarray | None:
        """Per-class ``unknown_velocity_speed`` (m/s) indexed by tracking class, classes left out 0 (None: off)."""
        if self.unknown_velocity_speed is None:
            return None
        from streammotp.nusc.classes import TRACKING_CLASSES

        return np.asarray([float(self.unknown_velocity_speed.get(c, 0.0)) for c in TRACKING_CLASSES])


SETTINGS = ("one_step", "multi_step")
DEFAULT_HORIZON_S = {"one_step": 3.0, "multi_step": 6.0}


@dataclass
class EvalConfig(OnlineConfig):
    """``eval.*``: the ``eval`` config group's schema and defaults (conf/eval/default.yaml picks the Kalman
    preset): the learned tracker's knobs (the fields of :class:`OnlineConfig`) and what the evaluation runs
    and writes."""

    # one_step (paper Setting 1: GT detections + GT past, 3 s) | multi_step (Setting 2: tracked histories, 6 s)
    setting: str = "multi_step"
    split: str | None = None  # which scenes are run and scored (conf/eval/default.yaml: data.val_split)
    out_dir: str | None = None  # where tracking_results.json / predictions.json go; None = the Hydra run folder
    horizon_s: float | None = None  # None = 3 (one_step) or 6 (multi_step)
    score_min: float = 0.0  # pre-filter: detections below this score are never used
    max_boxes: int = 500  # per sample in the submission (the devkit refuses more); highest tracking_score kept
    tp_recall: float | None = None  # prediction metrics on TP detections at the score reaching this recall (paper ablation: 0.6)
    score: bool = True  # compute metrics with streammotp.evaluation after writing the files
    export_devkit: bool = True  # also write the devkit prediction-challenge file (predictions_devkit.json)
    predictions: bool = True  # False: tracking only (no futures written or scored; tuning by AMOTA)
    # which mode the top probability marks (K = 1): probability (as predicted) | consensus (the mode of least
    # expected ADE to the mixture, tracking/writers.py; extensions=full)
    top_mode: str = "probability"
    # tuned knobs: auto = tracker_knobs-<detector>.json beside the checkpoint (tracking.tune --ckpt writes it)
    # when present | a path | None. Command-line eval.* win over them (motp-eval).
    knobs: str | None = "auto"
    kalman: dict[str, Any] = field(default_factory=dict)  # the Kalman baseline's preset (conf/eval/kalman/)
    # bird's-eye-view figures logged on the eval run (figures/); frames_per_scene 0 = off; width: one (paper
    # column, 3.5 in) | two (columns, 7.16 in) | inches; formats: of png, pdf, svg (motp-viz writes all three)
    figures: dict[str, Any] = field(default_factory=lambda: {"scenes": 1, "frames_per_scene": 3, "width": "one",
                                                             "formats": ["png"]})

    def __post_init__(self) -> None:
        super().__post_init__()
        if self.setting not in SETTINGS:
            raise ValueError(f"eval.setting={self.setting!r}; expected one of {SETTINGS}")
        if not 0 < self.max_boxes <= 500:
            raise ValueError(f"eval.max_boxes={self.max_boxes}: the nuScenes format allows 1..500")
        if self.max_age < 0:
            raise ValueError(f"eval.max_age must be >= 0, got {self.max_age}")
        check_tp_recall(self.tp_recall, "eval.tp_recall")
        check_top_mode(self.top_mode)

    @property
    def horizon(self) -> float:
        return DEFAULT_HORIZON_S[self.setting] if self.horizon_s is None else float(self.horizon_s)

    @property
    def horizon_steps(self) -> int:
        return int(round(self.horizon / self.dt))

    def online(self) -> OnlineConfig:
        """The learned tracker's knobs: the fields of OnlineConfig, by name."""
        return OnlineConfig(**{f.name: getattr(self, f.name) for f in fields(OnlineConfig)})
