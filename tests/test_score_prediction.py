"""Prediction metrics of motp-score against the devkit's MinADEK / MinFDEK / MissRateTopK and
PredictHelper futures, plus the rules the devkit has no class for (matching, skips, tp-recall, tc). On
copies (``build_score_root``) of the real mini keyframes and of the synthetic dataroot."""

from __future__ import annotations

import json
import math

import numpy as np
import pytest

from score_fixtures import (
    SCORE_ROOTS,
    GTTables,
    ScoreRoot,
    devkit_prediction_metrics,
    first_samples_only,
    make_predictions,
    make_submission,
    score_root_case,
)
from streammotp.evaluation import SubmissionError, load_ground_truth, score
from streammotp.evaluation.prediction import evaluate_prediction, match_entries, parse_predictions
from streammotp.evaluation.prediction_format import to_devkit
from streammotp.nusc.classes import TRACKING_CLASSES, VEHICLE_CLASSES

pytestmark = pytest.mark.xdist_group("score_devkit")


@pytest.fixture(scope="session", params=SCORE_ROOTS)
def case(request, tmp_path_factory) -> ScoreRoot:
    return score_root_case(request, tmp_path_factory.mktemp("score_pred") / "root")


@pytest.fixture(scope="session")
def tables(case):
    return GTTables(case.root, case.version)


@pytest.fixture(scope="session")
def gt(case):
    return load_ground_truth(case.root, case.version, "two")


@pytest.fixture(scope="session")
def preds(tables, case):
    return make_predictions(tables, case.two, seed=0)


@pytest.fixture(scope="session")
def small_preds(preds):
    return first_samples_only(preds)


@pytest.mark.slow
def test_equals_devkit_metric_classes(case, gt, preds):
    pf = parse_predictions(preds, gt)
    ours, _ = evaluate_prediction(pf, gt)
    matched, _ = match_entries(pf, gt, TRACKING_CLASSES)
    n_matched = sum(1 for _, a in matched if a is not None)
    for h in (3, 6):
        entries = to_devkit(pf, gt, h)
        assert len(entries) == ours[f"pred_pairs_{h}s"] > 50
        dk = devkit_prediction_metrics(case.root, entries, h, version=case.version)
        assert all(n == 2 * h for n in dk.pop("lengths"))
        for key, v in dk.items():
            assert ours[key] == pytest.approx(v, abs=1e-9), key
        assert ours[f"pred_pairs_{h}s"] + ours[f"pred_short_future_{h}s"] == n_matched
    assert ours["pred_short_future_6s"] > ours["pred_short_future_3s"] > 0


def test_short_futures_are_the_devkits(case, gt, preds):
    """Every matched pair we skip at 6 s has a devkit future shorter than 12 steps."""
    pf = parse_predictions(preds, gt)
    matched, _ = match_entries(pf, gt, TRACKING_CLASSES)
    skipped = [(e, a) for e, a in matched if a is not None and len(gt.future_xy(a, 6)) < 12]
    assert skipped
    entries = [{"instance": gt.ann_instance[a], "sample": e.sample, "prediction": e.modes.tolist(),
                "probabilities": e.probs.tolist()} for e, a in skipped[:40]]
    from nuscenes import NuScenes
    from nuscenes.prediction import PredictHelper

    helper = PredictHelper(NuScenes(case.version, dataroot=str(case.root), verbose=False))
    for e in entries:
        fut = helper.get_future_for_agent(e["instance"], e["sample"], 6, in_agent_frame=False)
        assert len(fut) < 12
        np.testing.assert_array_equal(np.asarray(fut).reshape(-1, 2), gt.future_xy(next(a for x, a in skipped if x.sample == e["sample"]
                                                             and gt.ann_instance[a] == e["instance"]), 6))


def test_uniform_probabilities_rank_last_mode_first(gt):
    """The devkit's ranking flips argsort: with equal probabilities top-1 is the last mode."""
    s = gt.scenes[0].samples[0]
    ann = next(a for a in s.ann if len(gt.future_xy(a, 3)) == 6)
    fut = gt.future_xy(ann, 3)
    i = s.ann.index(ann)
    modes = np.stack([fut + 5.0, fut + 5.0, fut])  # only the last mode is right
    entry = {"tracking_id": "x", "tracking_name": TRACKING_CLASSES[int(s.cls[i])], "tracking_score": 1.0,
             "translation": s.xyz[i].tolist(), "modes": modes.tolist(), "probs": [1 / 3] * 3}
    res = {t: [] for t in gt.sample_tokens}
    res[s.token] = [entry]
    m, _ = evaluate_prediction(parse_predictions({"meta": {"dt": 0.5, "horizon": 6, "k": 3}, "results": res}, gt), gt,
                               horizons_s=(3,), ks=(1, 3))
    assert m["minade_k1_3s"] == pytest.approx(0.0) and m["mr_k1_3s"] == 0.0
    assert math.isnan(m["tc_3s"])


def test_mode_calibration_knows_a_perfect_top_mode_from_a_useless_one(gt):
    """mode_nll = -log p(the mode with the lowest ADE), mode_acc = the most probable mode is that mode."""
    s = gt.scenes[0].samples[0]
    ann = next(a for a in s.ann if len(gt.future_xy(a, 3)) == 6)
    fut = gt.future_xy(ann, 3)
    i = s.ann.index(ann)
    modes = np.stack([fut, fut + 3.0, fut - 4.0])  # mode 0 is right

    def metrics(probs):
        entry = {"tracking_id": "x", "tracking_name": TRACKING_CLASSES[int(s.cls[i])], "tracking_score": 1.0,
                 "translation": s.xyz[i].tolist(), "modes": modes.tolist(), "probs": probs}
        res = {t: [] for t in gt.sample_tokens}
        res[s.token] = [entry]
        m, _ = evaluate_prediction(parse_predictions({"meta": {"dt": 0.5, "horizon": 6, "k": 3}, "results": res}, gt),
                                   gt, horizons_s=(3,), ks=(1, 3))
        return m

    perfect = metrics([1.0, 0.0, 0.0])
    assert perfect["mode_nll_3s"] == pytest.approx(0.0, abs=1e-9) and perfect["mode_acc_3s"] == 1.0
    uniform = metrics([1.0, 1.0, 1.0])  # ties: the devkit ranks the last mode first, a wrong one
    assert uniform["mode_nll_3s"] == pytest.approx(math.log(3)) and uniform["mode_acc_3s"] == 0.0
    wrong = metrics([0.05, 0.9, 0.05])  # sure of a wrong mode: worse than knowing nothing
    assert wrong["mode_nll_3s"] == pytest.approx(-math.log(0.05)) and wrong["mode_nll_3s"] > uniform["mode_nll_3s"]
    assert wrong["mode_acc_3s"] == 0.0 and wrong["minade_k1_3s"] > 2.0 and wrong["minade_k3_3s"] == pytest.approx(0.0)
    assert metrics([2.0, 1.0, 1.0])["mode_nll_3s"] == pytest.approx(math.log(2))  # probabilities are normalised


def test_temporal_consistency(gt):
    """Two consecutive frames of one track whose top modes are 1 m apart on the overlap: tc = 1."""
    sc = gt.scenes[0]
    s0, s1 = sc.samples[0], sc.samples[1]
    base = np.cumsum(np.ones((12, 2)), axis=0)
    res = {t: [] for t in gt.sample_tokens}
    for s, shift, off in ((s0, 0, 0.0), (s1, 1, 1.0)):
        top = base[shift:shift + 6] + np.array([off, 0.0])
        modes = np.stack([top + 100, top])
        res[s.token] = [{"tracking_id": 7, "tracking_name": "car", "tracking_score": 0.5,
                         "translation": [1e4, 1e4, 0], "modes": modes.tolist(), "probs": [0.2, 0.8]}]
    m, _ = evaluate_prediction(parse_predictions({"meta": {"dt": 0.5, "horizon": 6, "k": 2}, "results": res}, gt),
                               gt, horizons_s=(3,))
    assert m["tc_3s"] == pytest.approx(1.0) and m["tc_pairs_3s"] == 1
    assert m["pred_pairs_3s"] == 0  # far from any GT: nothing matched


def test_miss_rate_uses_max_error_mrfde_final_error(gt):
    """MR: a mode misses when its largest pointwise error is >= 2 m; MRFDE looks at the final error only."""
    s = gt.scenes[0].samples[0]
    ann = next(a for a in s.ann if len(gt.future_xy(a, 3)) == 6)
    fut = gt.future_xy(ann, 3)
    i = s.ann.index(ann)
    spike = fut.copy()
    spike[2, 0] += 3.0
    res = {t: [] for t in gt.sample_tokens}
    res[s.token] = [{"tracking_id": "x", "tracking_name": TRACKING_CLASSES[int(s.cls[i])], "tracking_score": 1.0,
                     "translation": s.xyz[i].tolist(), "modes": [spike.tolist()], "probs": [1.0]}]
    m, _ = evaluate_prediction(parse_predictions({"meta": {"dt": 0.5, "horizon": 6, "k": 1}, "results": res}, gt), gt,
                               horizons_s=(3,), ks=(1,))
    assert m["mr_k1_3s"] == 1.0 and m["mrfde_k1_3s"] == 0.0 and m["minfde_k1_3s"] == pytest.approx(0.0)
    assert m["minade_k1_3s"] == pytest.approx(0.5)


def test_vehicle_filter_and_tp_recall(gt, preds):
    pf = parse_predictions(preds, gt)
    full, _ = evaluate_prediction(pf, gt)
    veh, pairs = evaluate_prediction(pf, gt, classes=VEHICLE_CLASSES)
    assert all(TRACKING_CLASSES[e.cls] != "pedestrian" for e, _ in pairs[3])
    assert veh["pred_pairs_3s"] < full["pred_pairs_3s"]
    tp, pairs_tp = evaluate_prediction(pf, gt, tp_recall=0.6)
    thr = tp["pred_score_threshold"]
    assert all(e.score >= thr for e, _ in pairs_tp[3])
    matched, n_gt = match_entries(pf, gt, TRACKING_CLASSES)
    kept = [a for e, a in matched if e.score >= thr and a is not None]
    below = [a for e, a in matched if e.score > thr and a is not None]
    assert len(kept) / n_gt >= 0.6 > len(below) / n_gt
    assert tp["pred_pairs_3s"] < full["pred_pairs_3s"]


def test_score_api_with_predictions(case, tables, preds):
    sub = make_submission(tables, case.two, seed=1, noise=0.2, score="const")
    m = score(case.root, case.version, "two", sub, preds, tp_recall=0.6, classes=VEHICLE_CLASSES)
    for key in ("amota", "minade_k1_3s", "minade_k6_6s", "minfde_k6_3s", "mr_k6_6s", "mrfde_k1_6s", "tc_3s", "tc_6s",
                "pred_short_future_6s", "amota_car"):
        assert key in m
    assert m["minade_k6_3s"] <= m["minade_k1_3s"]


@pytest.mark.parametrize("mutate, message", [
    (lambda r, t: r[t][0].pop("modes"), "entry 0: missing field 'modes'"),
    (lambda r, t: r[t][0].__setitem__("tracking_name", "barrier"), "unknown tracking_name 'barrier'"),
    (lambda r, t: r[t][0]["modes"][0][0].__setitem__(0, float("nan")), "modes has NaN"),
    (lambda r, t: r[t][0].__setitem__("probs", [1.0]), "probs must have k=6"),
    (lambda r, t: r.__setitem__("nosuchtoken", []), "unknown sample token 'nosuchtoken'"),
    (lambda r, t: r.pop(t), "is missing"),
    (lambda r, t: r[t][1].__setitem__("tracking_id", r[t][0]["tracking_id"]), "entry 1: tracking_id"),
    (lambda r, t: r[t][0].__setitem__("tracking_id", True), "tracking_id must be a string or an integer"),
    (lambda r, t: r[t][0].__setitem__("modes", [sum(m, []) for m in r[t][0]["modes"]]), "modes must have shape"),
    (lambda r, t: r[t][0].__setitem__("tracking_score", [0.5]), "must be numeric"),
    (lambda r, t: r[t][0].__setitem__("translation", [1.0, 2.0, 3.0, 4.0]), "translation must have 2 or 3"),
])
def test_bad_prediction_files_name_the_entry(gt, small_preds, mutate, message):
    import copy

    data = copy.deepcopy(small_preds)
    token = next(t for t, v in data["results"].items() if v)
    mutate(data["results"], token)
    with pytest.raises(SubmissionError, match=message.replace("(", r"\(").replace("[", r"\[")):
        parse_predictions(data, gt)


def test_ids_of_both_types_and_2d_translations_are_accepted(gt, small_preds):
    """"7" and 7 are different track ids (as in the tracking submission); translation may omit z."""
    import copy

    data = copy.deepcopy(small_preds)
    token = next(t for t, v in data["results"].items() if len(v) >= 3)
    entries = data["results"][token]
    entries[0]["tracking_id"], entries[1]["tracking_id"] = "7", 7
    entries[2]["translation"] = entries[2]["translation"][:2]
    pf = parse_predictions(data, gt)
    row = int(np.flatnonzero(pf.sample_pos == gt.sample_tokens.index(token))[0])
    assert pf.ids[row:row + 2] == ["7", 7] and pf.track[row] != pf.track[row + 1]
    np.testing.assert_array_equal(pf.xy[row + 2], entries[2]["translation"])


@pytest.mark.parametrize("k, horizon", [(2, 6), (6, 2), (2, 2)])
def test_two_modes_or_two_steps_read_as_the_nested_lists(tables, case, gt, k, horizon):
    """A width of 2 at the [k] or [horizon] level of modes (as that of a point) is read like any other."""
    data = first_samples_only(make_predictions(tables, case.two, seed=2, k=k, horizon=horizon))
    pf = parse_predictions(data, gt)
    want = np.array([e["modes"] for t in gt.sample_tokens for e in data["results"][t]])
    assert want.shape == (len(pf.ids), k, horizon, 2) and len(pf.ids) > 10
    np.testing.assert_array_equal(pf.modes, want)


def _plain_greedy(pf, gt, classes):
    """The matching rule written out per sample: entries by descending score (class, file order on ties), each
    taking the nearest untaken GT box of its class closer than 2 m (the lower GT index among equal distances)."""
    wanted = {TRACKING_CLASSES.index(c) for c in classes}
    samples = gt.samples
    out = {}
    for pos, token in enumerate(gt.sample_tokens):
        s = samples[token]
        rows = [r for r in np.flatnonzero(pf.sample_pos == pos).tolist() if int(pf.cls[r]) in wanted]
        rows.sort(key=lambda r: (-pf.score[r], pf.cls[r], r))
        taken = set()
        for r in rows:
            cand = []
            for j in range(len(s.ann)):
                d = float(np.hypot(s.xyz[j, 0] - pf.xy[r, 0], s.xyz[j, 1] - pf.xy[r, 1]))
                if int(s.cls[j]) == int(pf.cls[r]) and d < 2.0 and j not in taken:
                    cand.append((d, j))
            if cand:
                j = min(cand)[1]
                taken.add(j)
                out[r] = s.ann[j]
    return out


def test_matching_equals_the_plain_greedy_rule(gt, preds):
    """Contended GT boxes: copies of entries 0.3-1.5 m off, some with equal scores, some exactly on a box."""
    rng = np.random.default_rng(11)
    data = json.loads(json.dumps(preds))
    for token, entries in data["results"].items():
        extra = []
        for e in entries[: len(entries) // 2]:
            c = dict(e, tracking_id=f"{e['tracking_id']}-copy")
            shift = rng.uniform(0.3, 1.5) * np.array([np.cos(1.0), np.sin(1.0)])
            c["translation"] = [e["translation"][0] + shift[0], e["translation"][1] + shift[1], e["translation"][2]]
            c["tracking_score"] = e["tracking_score"] if rng.random() < 0.3 else float(rng.random())
            extra.append(c)
        entries.extend(extra)
    pf = parse_predictions(data, gt)
    for classes in (TRACKING_CLASSES, VEHICLE_CLASSES):
        matched, n_gt = match_entries(pf, gt, classes)
        ours = {e.idx: a for e, a in matched if a is not None}
        assert ours == _plain_greedy(pf, gt, classes) and len(ours) > 100
        scores = [e.score for e, _ in matched]
        assert scores == sorted(scores, reverse=True)


def test_cli_states_the_class_set_and_tp_recall_of_its_prediction_metrics(case, tables, preds, tmp_path, capsys):
    """The same key (minade_k6_6s) differs with the class set: the table and the JSON line say which was scored."""
    from streammotp.evaluation.cli import main

    results, predictions = tmp_path / "r.json", tmp_path / "p.json"
    results.write_text(json.dumps(make_submission(tables, case.two, seed=1, noise=0.2, score="const")))
    predictions.write_text(json.dumps(preds))
    args = ["--dataroot", str(case.root), "--version", case.version, "--split", "two", "--results", str(results),
            "--predictions", str(predictions)]
    assert main(args) == 0
    assert "prediction (classes: all, tp_recall: none)" in capsys.readouterr().out
    assert main([*args, "--classes", "vehicle", "--tp-recall", "0.6", "--json"]) == 0
    line = json.loads(capsys.readouterr().out)
    assert (line["pred_classes"], line["tp_recall"]) == ("vehicle", 0.6)
