"""Typed configuration of tracking and evaluation: the ``eval`` config group's schema (conf/eval/): the
learned tracker's knobs (:class:`OnlineConfig`), what ``motp-eval`` and the trainer's validation run and
write (:class:`EvalConfig`), and the Kalman baseline's parameters (:class:`KalmanConfig`, the schema of
conf/eval/kalman/). Plain dataclasses without torch, so that composing a config stays light
(:func:`streammotp.config_types.register`)."""

from __future__ import annotations

from collections.abc import Mapping
from dataclasses import dataclass, field, fields
from numbers import Real
from typing import Any

import numpy as np

from streammotp.evaluation.prediction import check_tp_recall
from streammotp.nusc.classes import TRACKING_CLASSES
from streammotp.tracking.motion import MotionMode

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
        if self.gate_m is not None and set(self.gate_m) != set(TRACKING_CLASSES):
            raise ValueError(f"eval.gate_m must give a gate (m) for each of {list(TRACKING_CLASSES)}, "
                             f"got {sorted(self.gate_m)}")
        unknown = set(self.unknown_velocity_speed or ()) - set(TRACKING_CLASSES)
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
        return np.asarray([float(self.gate_m[c]) for c in TRACKING_CLASSES])

    def unknown_speeds(self) -> np.ndarray | None:
        """Per-class ``unknown_velocity_speed`` (m/s) indexed by tracking class, classes left out 0 (None: off)."""
        if self.unknown_velocity_speed is None:
            return None
        return np.asarray([float(self.unknown_velocity_speed.get(c, 0.0)) for c in TRACKING_CLASSES])


ASSOCIATIONS = ("center", "giou_bev", "mahalanobis")
PER_CLASS = ("match_distance", "giou_min", "mahalanobis_gate", "unknown_velocity_speed")
"""The Kalman fields given as one number (every class) or ``{class: number}`` over the field's default
(0 for ``unknown_velocity_speed``, whose default None is off)."""


@dataclass
class KalmanConfig:
    """``eval.kalman.*``: the Kalman baseline's parameters (:mod:`streammotp.tracking.kalman` says what each
    does), the schema of the presets conf/eval/kalman/. The :data:`PER_CLASS` fields are ``Any``: OmegaConf
    types no union of a number and a mapping, so ``__post_init__`` checks them and makes each one value per
    class (``{class: float}`` over :data:`TRACKING_CLASSES`)."""

    match_distance: Any = 2.0  # m, centre distance gate (association=center)
    association: str = "center"  # center | giou_bev | mahalanobis
    giou_min: Any = -0.5  # BEV GIoU above this matches (giou_bev), in (-1, 1)
    mahalanobis_gate: Any = 3.0  # standard deviations of the predicted position (mahalanobis)
    second_stage_score: float | None = None  # detections below it meet only the tracks left unmatched; None = one stage
    unknown_velocity_speed: Any = None  # m/s (center): gate + speed x gap for a track whose velocity is not yet seen
    min_hits: int = 1  # matches before a track is reported (tentative until then)
    max_age: int = 2  # frames a lost track is kept before it is dropped
    birth_score: float = 0.0  # an unmatched detection starts a track at or above this score
    accel_std: float = 2.0  # m/s^2, process noise of the constant-velocity model
    pos_std: float = 0.3  # m, measurement noise of a detection's centre
    vel_std: float = 1.0  # m/s, measurement noise of a detection's velocity
    use_det_velocity: bool = True  # measure the detector's velocity (False: position only)
    omega_smoothing: float = 0.5  # weight of the newest heading change in the turn-rate average (CTRV mode)
    omega_max: float = 1.0  # rad/s, turn-rate clip; a jump beyond twice this is a yaw flip, not a turn
    heading_min_speed: float = 1.0  # m/s, below this a track's heading is the detection's yaw, not its velocity's
    report_detection: bool = True  # report the matched detection's centre (else the KF posterior)
    report_coasted: bool = False  # also report lost (confirmed) tracks, up to max_age, at their KF prediction
    coast_score_decay: float = 0.5  # ... with tracking_score = last score * decay ** misses
    track_score_hits: float = 0.0  # > 0: tracking_score = score * (1 - exp(-hits / this))
    # K = 6 futures: CTRV, CV, CTRV +/- 0.15 rad/s, slower, faster
    modes: list[MotionMode] = field(default_factory=lambda: [
        MotionMode(1.0, 0.0, 1.0, 0.30), MotionMode(0.0, 0.0, 1.0, 0.25),
        MotionMode(1.0, 0.15, 1.0, 0.1), MotionMode(1.0, -0.15, 1.0, 0.1),
        MotionMode(1.0, 0.0, 0.6, 0.15), MotionMode(1.0, 0.0, 1.3, 0.10)])

    def __post_init__(self) -> None:
        defaults = {f.name: f.default for f in fields(KalmanConfig) if f.name in PER_CLASS}
        for key in PER_CLASS:
            value = getattr(self, key)
            if value is not None or defaults[key] is not None:
                setattr(self, key, _class_values(key, value, defaults[key] or 0.0))
        if self.association not in ASSOCIATIONS:
            raise ValueError(f"eval.kalman.association={self.association!r}; expected one of {ASSOCIATIONS}")
        if not all(-1.0 < v < 1.0 for v in self.giou_min.values()):
            raise ValueError(f"eval.kalman.giou_min must lie in (-1, 1), got {self.giou_min}")
        if not self.modes:
            raise ValueError("eval.kalman.modes: at least one mode is needed")


def _class_values(key: str, value: Any, default: float) -> dict[str, float]:
    """``eval.kalman.<key>`` as ``{class: float}``: one number for every class, or a partial
    ``{class: number}`` over ``default``."""
    def number(name: str, v: Any, expected: str = "a number") -> float:
        if isinstance(v, bool) or not isinstance(v, Real):
            raise ValueError(f"eval.kalman.{name}={v!r}: expected {expected}")
        return float(v)

    if not isinstance(value, Mapping):
        return {c: number(key, value, "a number or {class: number}") for c in TRACKING_CLASSES}
    unknown = set(value) - set(TRACKING_CLASSES)
    if unknown:
        raise ValueError(f"eval.kalman.{key}: unknown class(es) {sorted(unknown)}; expected some of "
                         f"{list(TRACKING_CLASSES)}")
    return {c: number(f"{key}.{c}", value[c]) if c in value else float(default) for c in TRACKING_CLASSES}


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
    # the Kalman baseline's parameters: a mapping, typed by KalmanConfig when composed (conf/eval/kalman/)
    # and built into one when the baseline runs
    kalman: dict[str, Any] = field(default_factory=dict)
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
