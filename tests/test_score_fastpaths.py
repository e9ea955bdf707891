"""motp-score's file paths give the in-memory paths' results: the on-disk GT cache (and its invalidation
when a table changes) and the prediction-file reader (its modes converted flat, not by ``np.array``). On
copies of the real mini keyframes and of the synthetic dataroot."""

from __future__ import annotations

import json
import math

import numpy as np
import pytest

from score_fixtures import SCORE_ROOTS, GTTables, ScoreRoot, first_samples_only, make_predictions, score_root_case
from streammotp.evaluation import SubmissionError, gtcache
from streammotp.evaluation.gt import GroundTruth
from streammotp.evaluation.prediction import evaluate_prediction, load_predictions, parse_predictions
from streammotp.nusc.classes import VEHICLE_CLASSES


@pytest.fixture(scope="module", params=SCORE_ROOTS)
def case(request, tmp_path_factory) -> ScoreRoot:
    """A copy of its own: the cache test changes a table of it (and puts it back)."""
    return score_root_case(request, tmp_path_factory.mktemp("score_fast") / "root")


@pytest.fixture(scope="module")
def plain_gt(case):
    return GroundTruth.load(case.root, case.version, "two")


@pytest.fixture(scope="module")
def preds(case):
    return make_predictions(GTTables(case.root, case.version), case.two, seed=3)


@pytest.fixture(scope="module")
def small_preds(preds):
    return first_samples_only(preds)


def _dump(metrics: dict) -> str:
    return json.dumps({k: (None if isinstance(v, float) and math.isnan(v) else v) for k, v in metrics.items()},
                      sort_keys=True)


def _same_gt(a: GroundTruth, b: GroundTruth) -> None:
    assert a.sample_tokens == b.sample_tokens and a.ann_next == b.ann_next and a.ann_xy == b.ann_xy
    for sa, sb in zip((s for sc in a.scenes for s in sc.samples), (s for sc in b.scenes for s in sc.samples)):
        assert sa.ann == sb.ann and sa.instance == sb.instance
        np.testing.assert_array_equal(sa.xyz, sb.xyz)
        np.testing.assert_array_equal(sa.cls, sb.cls)


def test_gt_cache_hit_miss_and_invalidation(case, plain_gt, tmp_path, monkeypatch):
    root, version = case.root, case.version
    monkeypatch.setenv("STREAMMOTP_SCORE_CACHE", str(tmp_path / "cache"))
    first = gtcache.load_cached(root, version, "two")  # miss: built from the tables, then written
    assert len(list((tmp_path / "cache").glob("gt-*.arrays"))) == 1
    _same_gt(first, plain_gt)
    real_load = GroundTruth.load

    def refuse(*a, **k):
        raise AssertionError("tables parsed although the cache is valid")

    monkeypatch.setattr(GroundTruth, "load", refuse)
    hit = gtcache.load_cached(root, version, "two")
    _same_gt(hit, plain_gt)
    xy, t = hit.box_futures()
    xy0, t0 = plain_gt.box_futures()
    assert np.array_equal(xy, xy0) and np.array_equal(t, t0)

    # A changed table (one split annotation loses its points: the point filter drops it) invalidates the cache.
    path = root / version / "sample_annotation.json"
    original = path.read_text()
    anns = json.loads(original)
    kept = {a for sc in plain_gt.scenes for s in sc.samples for a in s.ann}
    victim = next(a for a in anns if a["token"] in kept)
    victim["num_lidar_pts"], victim["num_radar_pts"] = 0, 0
    path.write_text(json.dumps(anns))
    try:
        with pytest.raises(AssertionError, match="tables parsed"):
            gtcache.load_cached(root, version, "two")
        monkeypatch.setattr(GroundTruth, "load", real_load)
        changed = gtcache.load_cached(root, version, "two")
        assert changed.num_boxes() == plain_gt.num_boxes() - 1
        monkeypatch.setattr(GroundTruth, "load", refuse)
        assert gtcache.load_cached(root, version, "two").num_boxes() == changed.num_boxes()  # re-cached
    finally:
        path.write_text(original)
        monkeypatch.setattr(GroundTruth, "load", real_load)


def test_gt_cache_off_writes_nothing(case, plain_gt, tmp_path, monkeypatch):
    monkeypatch.setenv("STREAMMOTP_SCORE_CACHE", "off")
    monkeypatch.setenv("XDG_CACHE_HOME", str(tmp_path / "xdg"))
    _same_gt(gtcache.load_cached(case.root, case.version, "two"), plain_gt)
    assert not (tmp_path / "xdg").exists()


@pytest.mark.parametrize("style", ["default", "compact", "indented"])
def test_file_reader_equals_plain_parse(plain_gt, preds, tmp_path, style):
    """Same metrics, pairs and modes, for json.dumps' default separators, compact ones and an indented file."""
    kw = {"default": {}, "compact": {"separators": (",", ":")}, "indented": {"indent": 1}}[style]
    path = tmp_path / "p.json"
    path.write_text(json.dumps(preds, **kw))
    plain = parse_predictions(json.loads(path.read_text()), plain_gt)
    for kwargs in ({}, {"classes": VEHICLE_CLASSES, "tp_recall": 0.6}, {"horizons_s": (3,)}):
        fast = load_predictions(path, plain_gt)
        a, pa = evaluate_prediction(fast, plain_gt, **kwargs)
        b, pb = evaluate_prediction(plain, plain_gt, **kwargs)
        assert _dump(a) == _dump(b)
        assert {h: [(e.idx, ann) for e, ann in v] for h, v in pa.items()} == \
            {h: [(e.idx, ann) for e, ann in v] for h, v in pb.items()}
    fast = load_predictions(path, plain_gt)
    np.testing.assert_array_equal(fast.modes, plain.modes)
    np.testing.assert_array_equal(fast.modes, np.array([e["modes"] for t in plain_gt.sample_tokens
                                                        for e in preds["results"][t]]))
    assert fast.entries[5].modes.tolist() == plain.entries[5].modes.tolist()


def _first_entry(data: dict) -> dict:
    return next(v for v in data["results"].values() if v)[0]


@pytest.mark.parametrize("mutate, message", [
    (lambda e: e["modes"][0][0].__setitem__(0, float("nan")), "modes has NaN"),
    (lambda e: e["modes"][1].pop(), "must be numeric"),
    (lambda e: e["modes"][0][0].append(1.0), "must be numeric"),
    (lambda e: (e["modes"][0][0].append(1.0), e["modes"][0][1].pop()), "must be numeric"),  # same count of numbers
    (lambda e: e["modes"][0].__setitem__(0, "12"), "must be numeric"),  # a point of two characters
    (lambda e: e["modes"][0][0].__setitem__(0, "1.5"), "must be numeric"),  # np.array would read it as 1.5
    (lambda e: e["modes"][0][0].__setitem__(1, None), "must be numeric"),
    (lambda e: e["probs"].__setitem__(0, "0.5"), "must be numeric"),
    (lambda e: e["translation"].__setitem__(2, "1.5"), "must be numeric"),
    (lambda e: e.__setitem__("tracking_score", "0.5"), "must be numeric"),
    (lambda e: e["modes"].pop(), "modes must have shape"),
    (lambda e: e.pop("modes"), "entry 0: missing field 'modes'"),
    (lambda e: e.__setitem__("modes", 3), "modes must have shape"),
    (lambda e: e.__setitem__("tracking_name", "barrier"), "unknown tracking_name 'barrier'"),
])
def test_file_reader_names_the_bad_entry(plain_gt, small_preds, tmp_path, mutate, message):
    """The file path refuses what the in-memory parse refuses, with the same message (and file name)."""
    data = json.loads(json.dumps(small_preds))
    mutate(_first_entry(data))
    path = tmp_path / "bad.json"
    path.write_text(json.dumps(data))
    with pytest.raises(SubmissionError) as plain:
        parse_predictions(data, plain_gt, str(path))
    assert message in str(plain.value)
    with pytest.raises(SubmissionError) as fast:
        load_predictions(path, plain_gt)
    assert str(fast.value) == str(plain.value)


def test_malformed_number_names_the_file(plain_gt, small_preds, tmp_path):
    """A number JSON refuses ('1.2.3'): a clear error naming the file."""
    text = json.dumps(small_preds)
    first = _first_entry(small_preds)["modes"][0][0][0]
    text = text.replace(json.dumps(first), "1.2.3", 1)
    path = tmp_path / "bad.json"
    path.write_text(text)
    with pytest.raises(SubmissionError, match=f"{path}: not valid JSON"):
        load_predictions(path, plain_gt)


def test_box_futures_equal_each_box_future_chain(plain_gt):
    """The vectorised futures of every split box equal the devkit-rule chain walked box by box."""
    xy, times = plain_gt.box_futures()
    n = xy.shape[1]
    for i, tok in enumerate(plain_gt.split_boxes()[4]):
        cxy, ct = plain_gt.future_chain(tok, plain_gt.FUTURE_SECONDS)
        want_xy, want_t = np.full((n, 2), np.inf), np.full(n, np.inf)
        if ct:
            want_xy[: len(ct)], want_t[: len(ct)] = cxy, ct
        assert np.array_equal(xy[i], want_xy) and np.array_equal(times[i], want_t), tok
