"""Export our prediction file to the nuScenes prediction-challenge format.

The challenge format is a list of ``{"instance", "sample", "prediction": [K][T][2],
"probabilities": [K]}`` keyed by GT instance, so only detections matched to GT can be exported:
exactly the pairs our prediction metrics score (same matching, same full-future rule), with the
modes cut to the horizon. ``nuscenes.eval.prediction`` metrics then reproduce our numbers.
"""

from __future__ import annotations

from streammotp.evaluation.gt import GroundTruth
from streammotp.evaluation.prediction import DT_S, PredictionFile, evaluate_prediction
from streammotp.nusc.classes import TRACKING_CLASSES


def to_devkit(pf: PredictionFile, gt: GroundTruth, horizon_s: int, classes: tuple[str, ...] = TRACKING_CLASSES,
              tp_recall: float | None = None) -> list[dict]:
    """Challenge-format entries of the scored pairs at ``horizon_s`` seconds."""
    steps = int(round(horizon_s / DT_S))
    _, pairs = evaluate_prediction(pf, gt, classes=classes, tp_recall=tp_recall, horizons_s=(horizon_s,))
    out = []
    for e, ann in pairs.get(horizon_s, []):
        out.append({
            "instance": gt.ann_instance[ann],
            "sample": e.sample,
            "prediction": e.modes[:, :steps].tolist(),
            "probabilities": e.probs.tolist(),
        })
    return out
