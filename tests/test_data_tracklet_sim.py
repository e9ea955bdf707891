"""Training tracklets as a tracker holds them (``data.tracklets.mode=tracker``): lost tracks with their
real time gap, false-positive and duplicate tracks labelled dustbin, at the configured rates,
deterministic by seed; and the paper's ``previous`` mode unchanged."""

from __future__ import annotations

import numpy as np
import pytest

from streammotp.data.detections import read_detections
from streammotp.data.frames import FrameShape, TrackletSim, build_scene
from streammotp.data.tables import read_dataroot

SHAPE = FrameShape(max_objects=96, history_len=4, future_len=12)


@pytest.fixture(scope="module")
def scene_and_dets(synth_dataroot):
    root = read_dataroot(synth_dataroot, "v1.0-trainval")
    tokens = [t for s in root.scenes for t in s.sample_tokens]
    dets, _ = read_detections(synth_dataroot / "detections" / "centerpoint.json", tokens)
    scene = root.scenes[0]
    return scene, [dets[t] for t in scene.sample_tokens]


def _build(scene_and_dets, **kw):
    """No drops, false positives or twins unless ``kw`` asks for them (the config's defaults have all three)."""
    scene, dets = scene_and_dets
    rec, _ = build_scene(scene, dets, SHAPE, TrackletSim(**{"drop_prob": 0.0, "fp_prob": 0.0, "dup_prob": 0.0, **kw}))
    return rec


def test_previous_mode_is_the_matched_detections_of_t_minus_1(scene_and_dets):
    rec = _build(scene_and_dets)  # mode=previous
    det, trk = rec["det"], rec["trk"]
    want = np.zeros_like(trk["mask"])
    want[1:] = det["mask"][:-1] & (det["gt_inst"][:-1] >= 0)
    assert np.array_equal(trk["mask"], want)
    assert np.array_equal(trk["gt_inst"], trk["id"])
    assert np.array_equal(trk["xyz"][1:][want[1:]], det["xyz"][:-1][want[1:]])
    # its random knobs change nothing
    assert all(np.array_equal(a, b) for a, b in zip(rec["trk"].values(),
                                                     _build(scene_and_dets, drop_prob=0.5, seed=7)["trk"].values()))


def test_lost_tracklets_keep_their_last_box_and_real_time(scene_and_dets):
    rec = _build(scene_and_dets, mode="tracker", max_age=3, fp_prob=0.0, dup_prob=0.0)
    det, trk, t = rec["det"], rec["trk"], rec["timestamp"]
    gap = np.rint((t[:, None] - trk["t"]) / 0.5)
    lost = trk["mask"] & (gap > 1)
    assert lost.any(), "the centerpoint profile misses some instances, so some tracks are lost"
    assert gap[trk["mask"]].max() <= 4  # last seen at most max_age frames before t-1
    assert (trk["gt_inst"][trk["mask"]] >= 0).all()
    for f, s in zip(*np.nonzero(lost)):
        src = int(round(trk["t"][f, s] / 0.5))
        inst = trk["gt_inst"][f, s]
        hit = np.flatnonzero(det["gt_inst"][src] == inst)
        assert hit.size == 1 and np.allclose(det["xyz"][src, hit[0]], trk["xyz"][f, s])
        assert not (det["gt_inst"][src + 1:f] == inst).any()  # truly unseen since
        assert trk["hist_t"][f, s][trk["hist_mask"][f, s]].max() == trk["t"][f, s]  # history ends at its box
        # the tracklet branch's target starts one frame after the box, not after t-1
        assert np.allclose(trk["gt_future"][f, s, 0], det["gt_future"][src, hit[0], 0])


def test_false_positive_and_duplicate_rates_and_labels(scene_and_dets):
    rec = _build(scene_and_dets, mode="tracker", max_age=3, fp_prob=1.0, fp_score=0.2, dup_prob=0.0)
    det, trk = rec["det"], rec["trk"]
    fp_prev = (det["mask"] & (det["gt_inst"] < 0) & (det["score"] >= 0.2))[:-1].sum()
    assert (trk["mask"] & (trk["gt_inst"] < 0)).sum() == fp_prev > 0
    half = _build(scene_and_dets, mode="tracker", max_age=3, fp_prob=0.5, fp_score=0.2, dup_prob=0.0)["trk"]
    n_half = (half["mask"] & (half["gt_inst"] < 0)).sum()
    assert abs(n_half - 0.5 * fp_prev) < 4 * np.sqrt(0.25 * fp_prev)
    dup = _build(scene_and_dets, mode="tracker", max_age=3, fp_prob=0.0, dup_prob=0.3)["trk"]
    twins = dup["mask"] & (dup["gt_inst"] < 0)
    assert twins.any()
    t = rec["timestamp"]
    for f in range(1, dup["mask"].shape[0]):  # a twin is a track of its own: ids stay unique in a frame
        ids = dup["id"][f][dup["mask"][f]]
        assert len(set(ids.tolist())) == ids.size
        fresh = dup["mask"][f] & (dup["gt_inst"][f] >= 0) & np.isclose(dup["t"][f], t[f - 1])
        for s in np.flatnonzero(twins[f]):  # ... at an older box, beside a track of the same object seen at t-1
            assert dup["t"][f, s] < t[f - 1]
            near = fresh & (np.linalg.norm(dup["xyz"][f, :, :2] - dup["xyz"][f, s, :2], axis=1) < 15.0)
            assert near.any()


def test_drop_rate_hides_matched_detections(scene_and_dets):
    base = _build(scene_and_dets, mode="tracker", max_age=0)["trk"]
    dropped = _build(scene_and_dets, mode="tracker", max_age=0, drop_prob=0.3)["trk"]
    frac = 1 - dropped["mask"].sum() / base["mask"].sum()
    assert 0.2 < frac < 0.4


def test_simulation_is_deterministic_by_seed(scene_and_dets):
    kw = dict(mode="tracker", max_age=3, drop_prob=0.2, fp_prob=0.5, dup_prob=0.2)
    a, b = _build(scene_and_dets, seed=1, **kw)["trk"], _build(scene_and_dets, seed=1, **kw)["trk"]
    c = _build(scene_and_dets, seed=2, **kw)["trk"]
    assert all(np.array_equal(a[k], b[k]) for k in a)
    assert not np.array_equal(a["mask"], c["mask"])
