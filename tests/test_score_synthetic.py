"""motp-score against the devkit on a synthetic dataroot (runs without ../shared): the same tables
format, version v1.0-trainval, custom split from splits.json, plus its prediction metrics."""

from __future__ import annotations

import math

import pytest

from score_fixtures import SUMMARY_KEYS, GTTables, devkit_prediction_metrics, devkit_tracking, make_predictions, make_submission
from streammotp.evaluation import load_ground_truth, score
from streammotp.evaluation.prediction import evaluate_prediction, parse_predictions
from streammotp.evaluation.prediction_format import to_devkit
from streammotp.evaluation.splits import scenes_of_split

pytestmark = [pytest.mark.slow, pytest.mark.xdist_group("score_devkit")]
VERSION = "v1.0-trainval"
COUNTS = {"ids", "frag", "tp", "fp", "fn", "mt", "ml"}


def test_synthetic_dataroot_equals_devkit(synth_dataroot):
    names = list(scenes_of_split(synth_dataroot, VERSION, "synth_val"))
    tables = GTTables(synth_dataroot, VERSION)
    sub = make_submission(tables, names, seed=4, noise=0.3, drop=0.05, switch=0.03, dup=0.08, far=10, score="levels")
    ours = score(synth_dataroot, VERSION, "synth_val", sub)
    dk = devkit_tracking(synth_dataroot, "synth_val", sub, version=VERSION)
    for k in SUMMARY_KEYS:
        if isinstance(dk[k], float) and math.isnan(dk[k]):
            assert math.isnan(ours[k]), k
        elif k in COUNTS:
            assert ours[k] == dk[k], k
        else:
            assert ours[k] == pytest.approx(dk[k], abs=1e-3), k
    assert ours["tp"] > 0 and ours["ids"] > 0

    gt = load_ground_truth(synth_dataroot, VERSION, "synth_val")
    pf = parse_predictions(make_predictions(tables, names, seed=4), gt)
    m, _ = evaluate_prediction(pf, gt, horizons_s=(3,))
    dkp = devkit_prediction_metrics(synth_dataroot, to_devkit(pf, gt, 3), 3, version=VERSION)
    dkp.pop("lengths")
    for k, v in dkp.items():
        assert m[k] == pytest.approx(v, abs=1e-9), k
