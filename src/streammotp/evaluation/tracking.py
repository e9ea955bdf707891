"""nuScenes tracking metrics (TrackingEval, 'tracking_nips_2019'), equal to nuscenes-devkit 1.2.0.

Pipeline, as the devkit runs it: filter predictions like GT (range, points, bike racks), replace
each prediction's score by its track's mean score in the scene, interpolate GT and predicted tracks
over their gaps, then per class: a first matching pass without threshold collects the scores of
MATCHed predictions, 40 recall points ``linspace(0.1, 1, 40)`` become score thresholds, and each
distinct threshold gets its own CLEAR-MOT pass. AMOTA/AMOTP average MOTAR/MOTP over the 40 points
(unreached points count as 0 / 2 m); MOTA etc. are taken at the best-MOTA threshold.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from streammotp.evaluation.boxfilter import keep_mask
from streammotp.evaluation.clear_mot import FrameData, PassCounts, make_frame, run_pass
from streammotp.evaluation.gt import GroundTruth
from streammotp.evaluation.submission import SampleBoxes
from streammotp.evaluation.tracks import Frame, average_track_scores, interpolate_tracks
from streammotp.nusc.classes import TRACKING_CLASSES


@dataclass(frozen=True)
class TrackingConfig:
    """The constants of the devkit's 'tracking_nips_2019' config that the metrics use."""

    dist_th_tp: float = 2.0
    min_recall: float = 0.1
    num_thresholds: int = 40
    amota_worst: float = 0.0  # metric_worst['motar'] stands in for unreached recall points
    amotp_worst: float = 2.0


NIPS_2019 = TrackingConfig()

PER_THRESHOLD = ("mota", "motar", "motp", "recall", "faf", "tp", "fp", "fn", "ids", "frag", "mt", "ml")
SUMMED = ("ids", "frag", "tp", "fp", "fn", "mt", "ml")
AVERAGED = ("amota", "amotp", "mota", "motar", "motp", "recall", "faf")


def gt_tracks(gt: GroundTruth) -> list[list[Frame]]:
    """Interpolated GT tracks per scene (GT tracking_id = instance token); cached on the GT object."""
    cached = getattr(gt, "_gt_tracks", None)
    if cached is not None:
        return cached
    scenes = []
    for sc in gt.scenes:
        frames: list[Frame] = []
        for s in sc.samples:
            xy = s.xyz[:, :2].tolist()
            frames.append([(inst, int(c), p[0], p[1], -1.0) for inst, c, p in zip(s.instance, s.cls.tolist(), xy)])
        scenes.append(interpolate_tracks(frames, [s.timestamp for s in sc.samples]))
    object.__setattr__(gt, "_gt_tracks", scenes)
    return scenes


def pred_tracks(gt: GroundTruth, boxes: dict[str, SampleBoxes]) -> list[list[Frame]]:
    """Filtered, score-averaged, interpolated predicted tracks per scene."""
    scenes = []
    for sc in gt.scenes:
        frames: list[Frame] = []
        for s in sc.samples:
            b = boxes[s.token]
            keep = keep_mask(b.xyz, b.cls, b.num_pts, s.ego_xyz, s.racks)
            idx = np.flatnonzero(keep).tolist()
            xy = b.xyz[:, :2].tolist()
            cls = b.cls.tolist()
            frames.append([(b.track_id[i], cls[i], xy[i][0], xy[i][1], b.score[i]) for i in idx])
        frames = average_track_scores(frames)
        scenes.append(interpolate_tracks(frames, [s.timestamp for s in sc.samples]))
    return scenes


def class_frames(gt_scenes: list[list[Frame]], pr_scenes: list[list[Frame]], cls: int,
                 dist_th: float) -> tuple[list[list[FrameData]], int, int]:
    """Per-scene frames of one class; also the class's GT box count and GT track count."""
    out: list[list[FrameData]] = []
    obj_index: dict[tuple[int, object], int] = {}
    n_boxes = 0
    for si, (gframes, pframes) in enumerate(zip(gt_scenes, pr_scenes)):
        hyp_index: dict[object, int] = {}
        frames = []
        for gf, pf in zip(gframes, pframes):
            g = [b for b in gf if b[1] == cls]
            p = [b for b in pf if b[1] == cls]
            if not g and not p:
                continue
            n_boxes += len(g)
            gids = [obj_index.setdefault((si, b[0]), len(obj_index)) for b in g]
            pids = [hyp_index.setdefault(b[0], len(hyp_index)) for b in p]
            gxy = np.array([(b[2], b[3]) for b in g], dtype=np.float64).reshape(-1, 2)
            pxy = np.array([(b[2], b[3]) for b in p], dtype=np.float64).reshape(-1, 2)
            frames.append(make_frame(gids, gxy, pids, pxy, [b[4] for b in p], dist_th))
        out.append(frames)
    return out, n_boxes, len(obj_index)


def compute_thresholds(match_scores: list[float], gt_box_count: int, cfg: TrackingConfig) -> list[float]:
    """Score thresholds of the recall points, highest recall first (NaN = recall never reached)."""
    if not match_scores:
        return [float("nan")] * cfg.num_thresholds
    scores = np.sort(np.array(match_scores))[::-1]
    rec = np.arange(1, len(scores) + 1) / gt_box_count
    if len(scores) > gt_box_count:
        raise AssertionError("more matched predictions than GT boxes (duplicate tracking ids?)")
    rec_interp = np.linspace(cfg.min_recall, 1, cfg.num_thresholds).round(12)
    th = np.interp(rec_interp, rec, scores, right=0)
    th[rec_interp > np.max(rec)] = np.nan
    return th.tolist()[::-1]


def pass_metrics(c: PassCounts, num_objects: int) -> dict[str, float]:
    """The devkit's per-threshold metrics from one pass's counts."""
    nan = float("nan")
    tp, ids, fp, fn = c.matches, c.switches, c.false_positives, c.misses
    errors = fn + ids + fp
    rec_m = tp / num_objects
    den = rec_m * num_objects
    motar = nan if den == 0 else max(0.0, 1 - (errors - (1 - rec_m) * num_objects) / den)
    det = tp + ids
    ratios = [t / n for t, n in zip(c.tracked, c.present) if n]
    return {
        "mota": max(0.0, 1.0 - errors / num_objects),
        "motar": motar,
        "motp": nan if det == 0 else c.dist_sum / det,
        "recall": det / num_objects,
        "faf": fp / c.num_frames * 100,
        "tp": float(tp), "fp": float(fp), "fn": float(fn), "ids": float(ids),
        "frag": float(c.fragmentations),
        "mt": float(sum(1 for r in ratios if r >= 0.8)),
        "ml": float(sum(1 for r in ratios if r < 0.2)),
    }


@dataclass
class ClassResult:
    """Per-threshold curves (length num_thresholds, highest recall first) and the summary of one class."""

    name: str
    gt_boxes: int
    thresholds: list[float]
    curves: dict[str, list[float]]
    metrics: dict[str, float]


def evaluate_class(frames: list[list[FrameData]], gt_boxes: int, gt_tracks_n: int, name: str,
                   cfg: TrackingConfig = NIPS_2019) -> ClassResult:
    nan = float("nan")
    if gt_boxes == 0:
        return ClassResult(name, 0, [nan] * cfg.num_thresholds, {}, {k: nan for k in PER_THRESHOLD + ("amota", "amotp")})
    first = run_pass(frames, None, gt_tracks_n, collect_scores=True)
    thresholds = compute_thresholds(first.match_scores, gt_boxes, cfg)
    valid = [t for t in thresholds if not np.isnan(t)]
    curves: dict[str, list[float]] = {k: [] for k in PER_THRESHOLD}
    if not valid:
        worst = {"mota": 0.0, "motar": 0.0, "motp": 2.0, "recall": 0.0, "faf": 500.0, "tp": 0.0, "mt": 0.0,
                 "ml": float(gt_tracks_n), "fn": float(gt_boxes), "fp": nan, "ids": nan, "frag": nan}
        curves = {k: [worst[k]] * cfg.num_thresholds for k in PER_THRESHOLD}
    else:
        n_unreached = len(thresholds) - len(valid)
        for k in PER_THRESHOLD:
            curves[k] = [nan] * n_unreached
        done: dict[float, dict[str, float]] = {}
        for t in valid:
            if t not in done:
                done[t] = pass_metrics(run_pass(frames, t, gt_tracks_n), gt_boxes)
            for k in PER_THRESHOLD:
                curves[k].append(done[t][k])
    mota = np.array(curves["mota"])
    metrics: dict[str, float] = {}
    if np.all(np.isnan(mota)):
        metrics = {k: nan for k in PER_THRESHOLD}
    else:
        best = int(np.nanargmax(mota))
        metrics = {k: float(curves[k][best]) for k in PER_THRESHOLD}
    for key, curve, worst in (("amota", "motar", cfg.amota_worst), ("amotp", "motp", cfg.amotp_worst)):
        v = np.array(curves[curve], dtype=np.float64)
        if np.all(np.isnan(v)):
            metrics[key] = nan
        else:
            v[np.isnan(v)] = worst
            metrics[key] = float(np.nanmean(v))
    return ClassResult(name, gt_boxes, thresholds, curves, metrics)


def summarize(per_class: dict[str, ClassResult]) -> dict[str, float]:
    """Class means / sums as ``TrackingMetrics.compute_metric('all')`` forms them, plus ``amota_<class>``."""
    out: dict[str, float] = {}
    for k in AVERAGED:
        vals = np.array([r.metrics[k] for r in per_class.values()], dtype=np.float64)
        out[k] = float(np.nanmean(vals)) if not np.all(np.isnan(vals)) else float("nan")
    for k in SUMMED:
        out[k] = float(np.nansum([r.metrics[k] for r in per_class.values()]))
    for name, r in per_class.items():
        out[f"amota_{name}"] = r.metrics["amota"]
    return out


def evaluate_tracking(gt: GroundTruth, boxes: dict[str, SampleBoxes], cfg: TrackingConfig = NIPS_2019,
                      classes: tuple[str, ...] = TRACKING_CLASSES) -> tuple[dict[str, float], dict[str, ClassResult]]:
    """Summary metrics and per-class results of a validated submission."""
    gts = gt_tracks(gt)
    prs = pred_tracks(gt, boxes)
    per_class: dict[str, ClassResult] = {}
    for name in sorted(classes):
        frames, n_boxes, n_tracks = class_frames(gts, prs, TRACKING_CLASSES.index(name), cfg.dist_th_tp)
        per_class[name] = evaluate_class(frames, n_boxes, n_tracks, name, cfg)
    return summarize(per_class), per_class
