"""motp-score tracking metrics against the real nuscenes-devkit TrackingEval on submissions made from
GT (with 0-point boxes and bike racks added) of the real mini keyframes and of a synthetic dataroot,
and its documented behaviour where the devkit crashes. Devkit runs are kept small (one or two scenes,
few distinct scores): the devkit is slow."""

from __future__ import annotations

import json
import math

import pytest

from score_fixtures import SCORE_ROOTS, SUMMARY_KEYS, GTTables, ScoreRoot, devkit_tracking, make_submission, score_root_case
from streammotp.evaluation import SubmissionError, load_ground_truth, score
from streammotp.nusc.classes import TRACKING_CLASSES

pytestmark = pytest.mark.xdist_group("score_devkit")

COUNTS = ("ids", "frag", "tp", "fp", "fn", "mt", "ml")


@pytest.fixture(scope="session", params=SCORE_ROOTS)
def case(request, tmp_path_factory) -> ScoreRoot:
    return score_root_case(request, tmp_path_factory.mktemp("score") / "root")


@pytest.fixture(scope="session")
def gt_tables(case):
    return GTTables(case.root, case.version)


def assert_same(ours: dict, dk: dict) -> None:
    keys = list(SUMMARY_KEYS) + [f"amota_{c}" for c in TRACKING_CLASSES]
    bad = []
    for k in keys:
        a, b = ours[k], dk[k]
        if isinstance(b, float) and math.isnan(b):
            ok = math.isnan(a)
        elif k in COUNTS:
            ok = a == b
        else:
            ok = abs(a - b) <= 1e-3
        if not ok:
            bad.append((k, a, b))
    assert not bad, f"differs from the devkit (key, ours, devkit): {bad}"


VARIANTS = {
    # name: (split: "one" or the predefined one, make_submission kwargs)
    # Distinct per-track scores: all 40 recall thresholds differ (the devkit's slowest case, so 3 classes only).
    "perfect_track_scores": ("one", dict(score="track", classes={"car", "bicycle", "truck"})),
    "noisy_switches_dups_far_levels": ("one", dict(seed=1, noise=0.35, drop=0.05, switch=0.03, dup=0.12, far=15,
                                                   score="levels")),
    "one_class_gaps": ("one", dict(seed=2, noise=0.2, classes={"car"}, gap_every=3, score="levels")),
    "predefined_split_switches": ("predefined", dict(seed=3, noise=0.5, switch=0.05, dup=0.05, drop=0.1,
                                                     score="const")),
}


@pytest.mark.slow
@pytest.mark.parametrize("variant", sorted(VARIANTS))
def test_equals_devkit(variant, case, gt_tables):
    split, kw = VARIANTS[variant]
    split, scenes = (case.predefined, case.predefined_scenes) if split == "predefined" else ("one", [case.one])
    sub = make_submission(gt_tables, scenes, **kw)
    ours = score(case.root, case.version, split, sub)
    dk = devkit_tracking(case.root, split, sub, version=case.version)
    assert_same(ours, dk)
    if variant.startswith("perfect"):
        assert ours["ids"] == 0 and ours["fp"] > 0  # 0-point GT copied into the submission become FPs


def test_perfect_submission_of_filtered_gt(case):
    """GT that survives the filter, re-submitted with per-track scores, scores perfectly."""
    gt = load_ground_truth(case.root, case.version, "one")
    res = {s.token: [] for sc in gt.scenes for s in sc.samples}
    for sc in gt.scenes:
        for s in sc.samples:
            for inst, c, xyz in zip(s.instance, s.cls.tolist(), s.xyz.tolist()):
                res[s.token].append({"sample_token": s.token, "translation": xyz, "size": [1, 1, 1],
                                     "rotation": [1, 0, 0, 0], "velocity": [0, 0], "tracking_id": inst,
                                     "tracking_name": TRACKING_CLASSES[c], "tracking_score": 0.9})
    m = score(case.root, case.version, "one", {"meta": {}, "results": res})
    assert m["amota"] == pytest.approx(1.0) and m["mota"] == pytest.approx(1.0)
    assert m["ids"] == 0 and m["fp"] == 0 and m["fn"] == 0 and m["motp"] == pytest.approx(0.0, abs=1e-4)


def test_no_box_at_all_is_scored_devkit_crashes(case, gt_tables):
    """The devkit crashes on a submission without any box ('Invalid box type: None'); we score it:
    every class with GT gets AMOTA 0, AMOTP 2, MOTA 0, recall 0, all GT boxes missed."""
    sub = make_submission(gt_tables, [case.one], classes={"nothing"})
    assert all(v == [] for v in sub["results"].values())
    m = score(case.root, case.version, "one", sub)
    gt = load_ground_truth(case.root, case.version, "one")
    assert m["amota"] == 0.0 and m["amotp"] == 2.0 and m["mota"] == 0.0 and m["recall"] == 0.0
    assert m["tp"] == 0 and m["fp"] == 0 and m["ids"] == 0
    assert m["fn"] >= gt.num_boxes()  # interpolation can only add GT
    with pytest.raises(Exception, match="Invalid box type"):
        devkit_tracking(case.root, "one", sub, version=case.version)


def test_duplicate_id_in_one_frame_is_refused(case, gt_tables):
    """Two boxes with one tracking_id in one sample: the devkit asserts or silently miscounts; we refuse
    the submission naming the sample, box and id."""
    sub = make_submission(gt_tables, [case.one], score="const")
    token = next(t for t, boxes in sub["results"].items() if len(boxes) >= 2)
    sub["results"][token][1]["tracking_id"] = sub["results"][token][0]["tracking_id"]
    with pytest.raises(SubmissionError, match=rf"{token}.*box 1.*appears twice"):
        score(case.root, case.version, "one", sub)


def test_ground_truth_is_loaded_once_and_reused(case, gt_tables):
    gt1 = load_ground_truth(case.root, case.version, "one")
    assert load_ground_truth(case.root, case.version, "one") is gt1
    sub = make_submission(gt_tables, [case.one], seed=5, noise=0.3, score="track")
    a, b = score(case.root, case.version, "one", sub), score(case.root, case.version, "one", sub, gt=gt1)
    assert json.dumps(a, sort_keys=True) == json.dumps(b, sort_keys=True)


def test_point_and_bike_rack_filters_apply_to_gt(case):
    """The copy zeroes the points of some GT boxes and puts a rack round a bicycle: fewer GT boxes."""
    orig = load_ground_truth(case.source, case.version, case.source_split)
    mod = load_ground_truth(case.root, case.version, case.source_split)
    n = {s.token: len(s.instance) for sc in orig.scenes for s in sc.samples}
    m = {s.token: len(s.instance) for sc in mod.scenes for s in sc.samples}
    assert sum(m.values()) < sum(n.values())
    bikes = lambda g: sum(int((s.cls == TRACKING_CLASSES.index("bicycle")).sum()) for sc in g.scenes for s in sc.samples)  # noqa: E731
    assert bikes(mod) < bikes(orig)
