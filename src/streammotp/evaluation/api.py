"""The one scoring entry point: ``motp-score``, training validation, evaluation and sweeps call it,
so MLflow holds exactly these numbers."""

from __future__ import annotations

from pathlib import Path
from typing import Any

from streammotp.evaluation.degenerate import warn_if_degenerate
from streammotp.evaluation.gcpause import paused_gc
from streammotp.evaluation.gt import GroundTruth
from streammotp.evaluation.gtcache import load_cached
from streammotp.evaluation.prediction import check_tp_recall, evaluate_prediction, load_predictions, parse_predictions
from streammotp.evaluation.submission import load_json, parse_tracking
from streammotp.evaluation.tracking import evaluate_tracking
from streammotp.nusc.classes import TRACKING_CLASSES, class_set_label

_GT_CACHE: dict[tuple[str, str, str, str], GroundTruth] = {}


def load_ground_truth(dataroot: str | Path, version: str, split: str, *, cache: bool = True,
                      splits_file: str | Path | None = None) -> GroundTruth:
    """GT of a split, read once per process (training validates every N epochs on the same split) and,
    with ``cache``, kept on disk between processes while the tables are unchanged (:mod:`.gtcache`).
    ``splits_file``: custom splits from this file instead of the dataroot's splits.json."""
    key = (str(Path(dataroot).resolve()), version, split, str(Path(splits_file).resolve()) if splits_file else "")
    if cache and key in _GT_CACHE:
        return _GT_CACHE[key]
    with paused_gc():
        gt = (load_cached(dataroot, version, split, splits_file) if cache
              else GroundTruth.load(dataroot, version, split, splits_file))
    if cache:
        _GT_CACHE[key] = gt
    return gt


def prediction_scope(classes: tuple[str, ...] | None, tp_recall: float | None) -> dict[str, Any]:
    """What prediction metrics covered, to record beside them (``minade_k6_6s`` on vehicles is not the one on all
    classes): ``{"pred_classes": "all" | "vehicle" | "car,bus", "tp_recall": None | 0.6}``."""
    return {"pred_classes": class_set_label(classes or TRACKING_CLASSES), "tp_recall": tp_recall}


def _as_data(obj: str | Path | dict) -> tuple[Any, str]:
    if isinstance(obj, dict):
        return obj, "results"
    return load_json(obj), str(obj)


def score(dataroot: str | Path, version: str, split: str, results: str | Path | dict,
          predictions: str | Path | dict | None = None, *, tp_recall: float | None = None,
          classes: tuple[str, ...] | None = None, gt: GroundTruth | None = None,
          splits_file: str | Path | None = None) -> dict[str, float]:
    """Tracking metrics of ``results`` (a nuScenes tracking submission: path or parsed dict) and, with
    ``predictions``, the prediction metrics; keys as in docs/design.md, 'Metric keys'.

    ``classes`` restricts the *prediction* metrics (e.g. ``VEHICLE_CLASSES`` for the paper's
    Setting 2; tracking always covers the 7 classes, as the devkit does). ``tp_recall`` (e.g. 0.6)
    keeps, for prediction, only detections above the score threshold reaching that recall.
    ``gt`` reuses an already loaded :class:`GroundTruth` of the same split; ``splits_file`` reads a
    custom split from that file instead of the dataroot's splits.json.
    Raises ``SubmissionError`` / ``SplitError`` / ``DatarootError`` (all ValueError) on bad input.
    """
    check_tp_recall(tp_recall)
    with paused_gc():
        return _score(dataroot, version, split, results, predictions, tp_recall, classes, gt, splits_file)


def _score(dataroot, version, split, results, predictions, tp_recall, classes, gt, splits_file) -> dict[str, float]:
    if gt is None:
        gt = load_ground_truth(dataroot, version, split, splits_file=splits_file)
    data, source = _as_data(results)
    boxes = parse_tracking(data, gt, source)
    out, _ = evaluate_tracking(gt, boxes)
    warn_if_degenerate(boxes, out, source)
    if predictions is not None:
        if isinstance(predictions, dict):
            pf = parse_predictions(predictions, gt, "predictions")
        else:
            pf = load_predictions(predictions, gt)
        pm, _ = evaluate_prediction(pf, gt, classes=tuple(classes or TRACKING_CLASSES), tp_recall=tp_recall)
        out.update(pm)
    return out
