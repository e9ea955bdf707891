"""The ``detector`` config group's schema: a detector's name, its detections file and, for a synthetic
detector, the noise model :mod:`streammotp.world.detections` applies (``profile``). The dataclasses hold
every key's type, meaning and default; ``conf/detector/<name>.yaml`` holds only what a detector changes.
A light module (numpy is imported only where a profile is used), so composing the root config stays fast.

A dict field merges over its default when a config is composed, so every dict default is empty: a
profile names the classes it uses and no others appear. ``TPScore`` is not frozen: OmegaConf makes the
node of a frozen dataclass read-only, and a dict's elements are made during the merge that fills them.
"""

from __future__ import annotations

from dataclasses import dataclass, field
from functools import cached_property
from typing import Any

from streammotp.config_types import build
from streammotp.nusc.classes import DETECTION_CLASSES


@dataclass(frozen=True)
class PointsUnknown:
    """What replaces the lidar point count where the GT has none (``motp-data detect points=unknown``,
    e.g. the real mini tables, whose every box has ``num_lidar_pts = 1``): the detection probability's
    point term becomes the visible fraction of the GT box's range bin, and the score's point term
    becomes a share ``hidden_frac[class]`` of boxes scored as partly hidden (their logit moved by
    ``hidden_logit_shift``; the others as a box with ``score_points_ref`` points). ``motp-data synth``
    never uses these values."""

    range_edges_m: tuple[float, ...] = (20.0, 30.0)
    visible_fraction: tuple[float, ...] = (1.0, 1.0, 1.0)
    hidden_frac: dict[str, float] = field(default_factory=dict)
    hidden_logit_shift: float = 0.0

    def visible(self, dist: Any) -> Any:
        """The visible fraction at each range ``dist`` [n] (metres): [n]."""
        import numpy as np

        return np.asarray(self.visible_fraction)[np.searchsorted(self.range_edges_m, dist, side="right")]


@dataclass(frozen=True)
class ExtraBoxes:
    """False positives attached to objects: per object of class c the detector sees (siblings) or
    detects (duplicates), ``rate[c][d]`` extra boxes of class d on average (siblings: d != c;
    duplicates: d == c; the integer part always, one more with the fractional part's probability),
    each at a distance in ``offset_m`` (min, max) from the true centre, scored by
    ``sigmoid(N(score_logit_mean, score_logit_std))``."""

    rate: dict[str, dict[str, float]] = field(default_factory=dict)
    offset_m: tuple[float, float] = (0.0, 0.5)
    score_logit_mean: float = -2.0
    score_logit_std: float = 0.8

    @cached_property
    def table(self) -> Any:
        """``rate`` as a [object class, extra class] array over DETECTION_CLASSES."""
        import numpy as np

        return np.asarray([[self.rate.get(c, {}).get(d, 0.0) for d in DETECTION_CLASSES] for c in DETECTION_CLASSES])


@dataclass
class TPScore:
    """A class's true-positive score: ``sigmoid(logit_mean - logit_per_m * range + N(0, logit_std))``
    (plus the profile's points term)."""

    logit_mean: float
    logit_per_m: float
    logit_std: float


@dataclass(frozen=True)
class DetectorProfile:
    """A synthetic detector's noise model (see :mod:`streammotp.world.detections`). Ranges are the xy
    distance from the ego in metres, probabilities per box; a ``class_*`` mapping overrides or scales a
    value for the classes it names (the others keep it)."""

    perfect: bool = False               # copy every visible GT box exactly (score 1); the rest is unused
    range_m: float = 54.0               # half width of the square detection area around the ego (m)
    # detection probability = recall_max * class_recall * sigmoid((class range - range) / scale) * point term
    recall_max: float = 0.92            # the probability's ceiling
    recall_range_m: float = 45.0        # range at which the range term halves (m)
    recall_range_scale_m: float = 6.0   # softness of the range term's fall (m)
    class_recall_range_m: dict[str, float] = field(default_factory=dict)  # per-class recall_range_m (m)
    class_recall: dict[str, float] = field(default_factory=dict)  # per-class factor (others: 1)
    min_points_half: float = 4.0        # lidar points at which the point term halves (synthetic GT only)
    # centre error per axis: std (pos_std_m + pos_std_per_m * range) * class scale, plus tails and outliers
    pos_std_m: float = 0.08             # std at the ego (m)
    pos_std_per_m: float = 0.004        # its growth with range (m per m)
    class_pos_std_scale: dict[str, float] = field(default_factory=dict)  # per-class factor of the std
    pos_tail_prob: float = 0.0          # probability of a moderate misplacement, at any range ...
    pos_tail_std_m: float = 0.0         # ... adding this std in quadrature (m)
    pos_outlier_prob: float = 0.03      # outlier probability at the ego (negative: none up close) ...
    pos_outlier_prob_per_m: float = 0.0  # ... growing by this per metre of range ...
    pos_outlier_std_m: float = 0.6      # ... adding this std in quadrature (m)
    size_std_frac: float = 0.06         # std of the log of each size factor (log-normal size noise)
    # heading: Gaussian noise growing with range (pedestrians: their own, plus Laplace), outliers, flips by pi
    yaw_std_rad: float = 0.05           # non-pedestrians' std at the ego (rad) ...
    yaw_std_per_m: float = 0.0          # ... growing by this per metre of range (rad per m)
    pedestrian_yaw_std_rad: float = 0.4  # pedestrians' Gaussian std at any range (rad)
    pedestrian_yaw_laplace_rad: float = 0.0  # pedestrians' Laplace scale added on top (rad)
    yaw_outlier_prob_per_m: float = 0.0  # non-pedestrians: outlier probability per metre of range ...
    yaw_outlier_std_rad: float = 0.0    # ... adding N(0, this) to the heading (rad)
    yaw_flip_prob: float = 0.03         # flip probability at the ego (negative: none up close) ...
    yaw_flip_prob_per_m: float = 0.0    # ... growing by this per metre of range, times the class scale
    class_yaw_flip_scale: dict[str, float] = field(default_factory=dict)  # per-class factor of the flip probability
    class_yaw_uniform_prob: dict[str, float] = field(default_factory=dict)  # per-class chance of any heading
    vel_std: float = 0.25               # absolute velocity noise per axis (m/s) ...
    vel_std_frac: float = 0.1           # ... plus this fraction of the velocity
    class_confusion_prob: float = 0.02  # probability that a TP is relabelled as a similar class
    # TP score = sigmoid(logit_mean - logit_per_m * range + N(0, logit_std) + points term), per class
    score_logit_mean: float = 2.0       # logit at the ego of classes not in class_score
    score_logit_per_m: float = 0.04     # its fall per metre of range
    score_logit_std: float = 0.9        # its noise std
    class_score: dict[str, TPScore] = field(default_factory=dict)  # per-class score model
    score_points_gain: float = 0.3      # points term = gain * log((1 + points) / (1 + ref)) ...
    score_points_ref: float = 0.0       # ... zero at this many lidar points
    siblings: ExtraBoxes = field(default_factory=ExtraBoxes)    # boxes of another class on a seen object
    duplicates: ExtraBoxes = field(default_factory=ExtraBoxes)  # boxes of the same class on a detected one
    # clutter: a Poisson count per sample, in the square within fp_range_m, at least fp_clear_m from GT boxes
    fp_per_sample: float = 25.0         # mean count per sample, before the score cut
    fp_range_m: float = float("inf")    # clutter lies within this distance of the ego (m) ...
    fp_clear_m: float = 0.0             # ... and this far from every GT box the detector sees (m)
    fp_duplicate_frac: float = 0.3      # share of the count placed around detected objects (near misses)
    fp_classes: dict[str, float] = field(default_factory=dict)  # relative class weights of the rest
    fp_score_logit_mean: float = -2.5   # clutter score = sigmoid(N(mean, std)) ...
    fp_score_logit_std: float = 0.8
    fp_score_high_frac: float = 0.0     # ... but this share is confident: sigmoid(N(high mean, high std))
    fp_score_high_logit_mean: float = 0.0
    fp_score_high_logit_std: float = 1.0
    score_min: float = 0.0              # boxes scored below are not written
    max_boxes: int = 500                # boxes written per sample at most, best first (submission limit 500)
    points_unknown: PointsUnknown = field(default_factory=PointsUnknown)  # only where the GT has no point counts


@dataclass(frozen=True)
class DetectorConfig:
    """The ``detector`` config group: the detections a run reads (``path``, ``name`` in run params) and,
    for a synthetic detector (``motp-data synth``, ``motp-data detect``), its noise model: an option
    changes the default profile, or sets ``profile: null`` (the results file of a real detector)."""

    name: str
    path: str
    profile: DetectorProfile | None = field(default_factory=DetectorProfile)


def load_profile_values(values: Any, where: str = "detector.profile") -> DetectorProfile:
    """A ``DetectorProfile`` from ``values`` (a mapping or OmegaConf node) over the dataclass defaults:
    an unknown key or a wrong type is a ``ConfigError`` (a ValueError) naming ``where.key``, and so are
    values the noise model cannot use (unknown classes, a visible fraction per range bin, ...)."""
    prof = build(DetectorProfile, values, where)
    check_profile(prof, where)
    return prof


def check_profile(prof: DetectorProfile, where: str) -> None:
    """Refuse what types cannot say: class names, the rates' class pairs, bin counts, box limits."""
    bad = set(prof.class_recall) | set(prof.fp_classes) | set(prof.points_unknown.hidden_frac)
    for d in (prof.class_recall_range_m, prof.class_score, prof.class_pos_std_scale, prof.class_yaw_flip_scale,
              prof.class_yaw_uniform_prob):
        bad |= set(d)
    for extra in (prof.siblings, prof.duplicates):
        bad |= set(extra.rate) | {k for v in extra.rate.values() for k in v}
    bad -= set(DETECTION_CLASSES)
    if bad:
        raise ValueError(f"{where}: unknown detection class(es) {sorted(bad)}")
    pu = prof.points_unknown
    if len(pu.visible_fraction) != len(pu.range_edges_m) + 1 or not all(0 <= v <= 1 for v in pu.visible_fraction):
        raise ValueError(f"{where}.points_unknown.visible_fraction must be {len(pu.range_edges_m) + 1} values in "
                         f"[0, 1] (one per range bin of range_edges_m), got {list(pu.visible_fraction)}")
    if any(c != d for c, v in prof.duplicates.rate.items() for d in v):
        raise ValueError(f"{where}.duplicates.rate: a duplicate has its object's class (rate[c][c] only)")
    if any(c == d for c, v in prof.siblings.rate.items() for d in v):
        raise ValueError(f"{where}.siblings.rate: a sibling has another class than its object (rate[c][d], d != c)")
    if not 0 < prof.max_boxes <= 500:
        raise ValueError(f"{where}.max_boxes must be in 1..500 (the submission limit), got {prof.max_boxes}")
    if not prof.perfect and prof.fp_per_sample > 0 and not prof.fp_classes:
        raise ValueError(f"{where}.fp_classes: give the clutter's class weights (fp_per_sample is "
                         f"{prof.fp_per_sample}), e.g. {{car: 1.0}}")
