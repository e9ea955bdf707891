"""Result writers: the 500-box cap by score, ids unique per scene, every sample present, strict JSON."""

import json

import numpy as np
import pytest

from streammotp.tracking.boxes import TrackedBoxes
from streammotp.tracking.writers import ResultsCollector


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


def test_prediction_file_has_a_valid_companion(tmp_path):
    """motp-eval's writer puts the binary companion beside predictions.json: modes as the JSON's 1 mm numbers."""
    from streammotp.evaluation.prediction_sidecar import read_sidecar, sidecar_path

    col = ResultsCollector(horizon_steps=3, num_modes=2)
    col.add("s1", "s0", _boxes(5))
    col.add("s2", "s0", _boxes(4, seed=2))
    col.ensure_samples(["s1", "s2", "s3"])
    _, pred = col.write(tmp_path)
    assert sorted(p.name for p in tmp_path.iterdir()) == [
        "predictions.json", "predictions.json.sidecar", "tracking_results.json"]
    assert sidecar_path(pred).is_file()
    side = read_sidecar(pred)
    data = json.loads(pred.read_text())
    assert side.doc["meta"] == data["meta"] and side.tokens == ["s1", "s2", "s3"] and side.counts.tolist() == [5, 4, 0]
    flat = np.array([e["modes"] for v in data["results"].values() for e in v])
    assert flat.shape == (9, 2, 3, 2)
    np.testing.assert_array_equal(side.modes.modes, flat)
    np.testing.assert_array_equal(flat, np.round(flat, 3))
