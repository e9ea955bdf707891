"""Result writers: the 500-box cap by score, ids unique per scene, every sample present, strict JSON."""

import json

import numpy as np
import pytest

from streammotp.tracking.boxes import TrackedBoxes
from streammotp.tracking.config import TOP_MODES
from streammotp.tracking.writers import ResultsCollector, consensus_first


def _boxes(n, k=2, t=4, seed=0):
    rng = np.random.default_rng(seed)
    vel = rng.normal(size=(n, 2)).astype(np.float32)
    vel[0] = np.nan
    return TrackedBoxes(xyz=rng.normal(size=(n, 3)) * 10, wlh=np.ones((n, 3), np.float32), yaw=rng.normal(size=n),
                        vel=vel, cls=rng.integers(0, 7, n), score=rng.random(n).astype(np.float32),
                        track_id=np.arange(n), slot=np.arange(n), modes=rng.normal(size=(n, k, t, 2)),
                        probs=np.full((n, k), 0.5))


def test_cap_keeps_the_highest_scores_and_filters_predictions(tmp_path):
    col = ResultsCollector(horizon_steps=3, num_modes=2, max_boxes=500)
    b = _boxes(620)
    keep_pred = np.arange(620) % 2 == 0
    col.add("s1", "s0", b, keep_pred)
    col.add("s2", "s1", _boxes(3, seed=1))
    col.ensure_samples(["s1", "s2", "s3"])
    trk, pred = col.write(tmp_path)
    res = json.loads(trk.read_text())["results"]
    assert set(res) == {"s1", "s2", "s3"} and res["s3"] == []
    assert len(res["s1"]) == 500 and col.capped_boxes == 120
    kept_scores = sorted(x["tracking_score"] for x in res["s1"])
    assert kept_scores[0] >= np.sort(b.score)[-500] - 1e-5
    ids = [x["tracking_id"] for x in res["s1"]]
    assert len(set(ids)) == 500 and all(i.startswith("s0_") for i in ids)
    assert all(x["tracking_name"] in ("car", "truck", "bus", "trailer", "motorcycle", "bicycle", "pedestrian")
               for x in res["s1"])
    p = json.loads(pred.read_text())
    assert p["meta"]["horizon"] == 3 and p["meta"]["k"] == 2
    kept_ids = {int(i.split("_")[1]) for i in ids}
    assert {int(e["tracking_id"].split("_")[1]) for e in p["results"]["s1"]} == {i for i in kept_ids if i % 2 == 0}
    assert np.asarray(p["results"]["s1"][0]["modes"]).shape == (2, 3, 2)


def test_a_sample_is_added_once_and_classes_are_checked():
    col = ResultsCollector(3, 2)
    col.add("s1", "s0", _boxes(2))
    with pytest.raises(ValueError, match="twice"):
        col.add("s1", "s0", _boxes(2))
    bad = _boxes(1)
    bad.cls[:] = 9
    with pytest.raises(ValueError, match="class index 9"):
        col.add("s2", "s0", bad)


def test_prediction_file_holds_every_sample_at_1mm(tmp_path):
    """motp-eval's writer: the two result files only, every sample present, modes as 1 mm numbers."""
    col = ResultsCollector(horizon_steps=3, num_modes=2)
    col.add("s1", "s0", _boxes(5))
    col.add("s2", "s0", _boxes(4, seed=2))
    col.ensure_samples(["s1", "s2", "s3"])
    _, pred = col.write(tmp_path)
    assert sorted(p.name for p in tmp_path.iterdir()) == ["predictions.json", "tracking_results.json"]
    data = json.loads(pred.read_text())
    assert data["meta"]["k"] == 2 and data["meta"]["horizon"] == 3
    assert [len(data["results"][t]) for t in ("s1", "s2", "s3")] == [5, 4, 0]
    flat = np.array([e["modes"] for v in data["results"].values() for e in v])
    assert flat.shape == (9, 2, 3, 2)
    np.testing.assert_array_equal(flat, np.round(flat, 3))


def _fan(t=6):
    """Three straight modes fanning out (left, middle, right) and a far one; the far one is the most probable."""
    x = np.arange(1, t + 1, dtype=np.float64)
    paths = [np.stack([x, s * x], -1) for s in (0.5, 0.0, -0.5)] + [np.stack([-x, 0 * x], -1)]
    return np.stack(paths), np.array([0.25, 0.2, 0.25, 0.3])


def test_consensus_first_gives_the_least_expected_ade_mode_the_top_probability():
    modes, probs = _fan()
    out = consensus_first(modes, probs)
    assert out.argmax() == 1  # the middle one: close to the others, near half of the mass on each side
    assert sorted(out) == sorted(probs) and out[3] == probs[1] and out[[0, 2]].tolist() == probs[[0, 2]].tolist()
    one_mode = consensus_first(modes[:1], np.array([1.0]))
    assert one_mode.tolist() == [1.0]
    probs2 = np.array([0.1, 0.7, 0.1, 0.1])  # already the consensus: unchanged
    assert consensus_first(modes, probs2).tolist() == probs2.tolist()


def test_collector_top_mode_consensus_rewrites_only_the_probabilities(tmp_path):
    modes, probs = _fan()
    b = TrackedBoxes(xyz=np.zeros((1, 3)), wlh=np.ones((1, 3), np.float32), yaw=np.zeros(1),
                     vel=np.zeros((1, 2), np.float32), cls=np.zeros(1, np.int64), score=np.ones(1, np.float32),
                     track_id=np.arange(1), slot=np.arange(1), modes=modes[None], probs=probs[None])
    out = {}
    for top in TOP_MODES:
        col = ResultsCollector(horizon_steps=6, num_modes=4, top_mode=top)
        col.add("s1", "s0", b)
        out[top] = col.predictions["s1"][0]
    assert out["probability"]["modes"] == out["consensus"]["modes"]
    assert np.argmax(out["probability"]["probs"]) == 3 and np.argmax(out["consensus"]["probs"]) == 1
    with pytest.raises(ValueError, match="top_mode"):
        ResultsCollector(horizon_steps=6, num_modes=4, top_mode="mean")
    from streammotp.config_types import build
    from streammotp.tracking.config import EvalConfig

    with pytest.raises(ValueError, match="eval.top_mode='mean'"):  # refused with the config, before any run
        build(EvalConfig, {"top_mode": "mean"}, "eval")
