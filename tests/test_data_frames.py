"""Frame records: GT association, tracklet alignment (trk at t == matched det at t-1), GT past and
future against the devkit, padding / max_objects drops, and the memmap cache."""

import json

import numpy as np
import pytest
import torch
from tensordict import MemoryMappedTensor

import streammotp.data.store as store_mod
from streammotp.data import DataConfig, load_frames
from streammotp.nusc.classes import TRACKING_CLASSES

from conftest import REAL_VARIANT, SYNTH_VERSION
from data_fixtures import (TINY_TRAIN, TINY_VAL, TINY_VERSION, mini_det, mini_nusc, synth_cfg,  # noqa: F401
                           synth_det, synth_nusc, tiny_dataroot, tiny_gt_det, tok, write_json, check_tracklets)


def tiny_cfg(root, **kw):
    return DataConfig(dataroot=str(root), version=TINY_VERSION, train_split=TINY_TRAIN, val_split=TINY_VAL, **kw)


def mini_cfg(root, **kw):
    return DataConfig(dataroot=str(root), version="v1.0-mini", train_split="mini_train", val_split="mini_val", **kw)


@pytest.fixture(scope="module", params=[pytest.param("mini", marks=REAL_VARIANT, id="nuscenes-mini"),
                                        pytest.param("synth", id="synthetic")])
def gt_store(request, tmp_path_factory):
    """(frame store of perturbed GT detections, devkit NuScenes, two scene names): the real mini
    keyframes (mini_val's scenes) or the synthetic dataroot (its val and train scenes)."""
    name = request.param
    root, det = request.getfixturevalue(f"{name}_dataroot"), request.getfixturevalue(f"{name}_det")
    if name == "mini":
        cfg, scenes = mini_cfg(root), ("scene-0103", "scene-0916")
    else:
        cfg = synth_cfg(root)
        splits = json.loads((root / SYNTH_VERSION / "splits.json").read_text())
        scenes = (splits["synth_val"][0], splits["synth_train"][0])
    return load_frames(cfg, det, tmp_path_factory.mktemp("cache")), request.getfixturevalue(f"{name}_nusc"), scenes


def box(sample, name, x, y, score, z=1.0):
    return {"sample_token": sample, "translation": [x, y, z], "size": [1.9, 4.5, 1.6], "rotation": [1, 0, 0, 0],
            "velocity": [0.0, 0.0], "detection_name": name, "detection_score": score}


def test_association_same_class_nearest_greedy_by_score_under_2m(tiny_dataroot, tmp_path):
    s1 = tok("scene-0001", "sample", 1)  # car A (12, 0), car B (12, 1.5), pedestrian (5, 3.5)
    boxes = [
        box(s1, "car", 12.0, 0.9, 0.9),          # nearest is B (0.6 m) -> B
        box(s1, "car", 12.0, 0.2, 0.8),          # B taken -> A
        box(s1, "car", 12.0, 0.0, 0.7),          # both taken -> false positive
        box(s1, "pedestrian", 12.0, 0.0, 0.95),  # on a car, wrong class -> false positive
        box(s1, "truck", 5.0, 3.5, 0.5),         # on the pedestrian, wrong class -> false positive
        box(s1, "pedestrian", 5.0, 5.5, 0.45),   # exactly 2 m -> not matched
        box(s1, "pedestrian", 5.0, 5.49, 0.4),   # 1.99 m -> pedestrian
    ]
    det = write_json(tmp_path / "det.json", {"meta": {}, "results": {s1: boxes}})
    store = load_frames(tiny_cfg(tiny_dataroot), det)
    sid = store.scene_id("scene-0001")
    inst = store.instance_tokens(sid)
    a, b, ped = (inst.index(tok("scene-0001", "inst", i)) for i in (0, 1, 2))
    f = store.scene_frames(sid)[1]
    n = int(f["det", "mask"].sum())
    assert n == 7
    assert f["det", "score"][:n].tolist() == pytest.approx([0.95, 0.9, 0.8, 0.7, 0.5, 0.45, 0.4])
    assert f["det", "gt_inst"][:n].tolist() == [-1, b, a, -1, -1, -1, ped]
    assert f["det", "cls"][:n].tolist() == [TRACKING_CLASSES.index(c) for c in
                                            ("pedestrian", "car", "car", "car", "truck", "pedestrian", "pedestrian")]
    assert store.index["counters"]["frames"]["matched"] == 3


def test_tracklets_are_matched_detections_of_previous_frame_tiny(tiny_dataroot, tiny_gt_det):
    store = load_frames(tiny_cfg(tiny_dataroot), tiny_gt_det)
    assert sum(check_tracklets(store, s) for s in range(len(store.scenes))) > 10


def test_tracklets_are_matched_detections_of_previous_frame(gt_store):
    store, _, scenes = gt_store
    assert check_tracklets(store, scenes[0]) > 500


def test_gt_future_and_past_equal_devkit_annotations(gt_store):
    store, nusc, scenes = gt_store
    Th, Tf = 4, 12
    for name in scenes:
        sid = store.scene_id(name)
        fr, samples, inst = store.scene_frames(sid), store.sample_tokens(sid), store.instance_tokens(sid)
        T = len(samples)
        pos = {}  # (instance token, frame) -> xy, from the devkit's sample['anns']
        for f, s in enumerate(samples):
            for a in nusc.get("sample", s)["anns"]:
                ann = nusc.get("sample_annotation", a)
                pos[(ann["instance_token"], f)] = ann["translation"][:2]
        for t in range(0, T, 3):
            for j in torch.nonzero(fr["det", "gt_inst"][t] >= 0).flatten().tolist():
                it = inst[fr["det", "gt_inst"][t, j]]
                for s in range(Tf + 1):
                    want = pos.get((it, t + 1 + s))
                    assert bool(fr["det", "gt_future_mask"][t, j, s]) == (want is not None)
                    if want is not None:
                        assert fr["det", "gt_future"][t, j, s].tolist() == want
                for s in range(Th):
                    want = pos.get((it, t - Th + s))
                    assert bool(fr["det", "gt_past_mask"][t, j, s]) == (want is not None)
                    if want is not None:
                        assert fr["det", "gt_past"][t, j, s].tolist() == want
            for i in torch.nonzero(fr["trk", "mask"][t]).flatten().tolist():
                it = inst[fr["trk", "id"][t, i]]
                for s in range(Tf + 1):
                    want = pos.get((it, t + s))
                    assert bool(fr["trk", "gt_future_mask"][t, i, s]) == (want is not None)
                    if want is not None:
                        assert fr["trk", "gt_future"][t, i, s].tolist() == want
        assert not fr["det", "gt_future_mask"][fr["det", "gt_inst"] < 0].any()


def test_max_objects_drops_lowest_scores_and_counts(tiny_dataroot, tiny_gt_det):
    full = load_frames(tiny_cfg(tiny_dataroot), tiny_gt_det)
    assert full.max_objects == 8  # derived: max 4 boxes per frame, rounded up to 8
    cut = load_frames(tiny_cfg(tiny_dataroot, max_objects=2), tiny_gt_det)
    n_full = full.frames["det", "mask"].sum(-1)
    assert cut.index["counters"]["frames"]["dropped_over_max"] == int((n_full - 2).clamp(min=0).sum())
    assert torch.equal(cut.frames["det", "score"], full.frames["det", "score"][:, :2])
    assert torch.equal(cut.frames["det", "mask"], full.frames["det", "mask"][:, :2])


def test_record_dtypes_and_shapes(tiny_dataroot, tiny_gt_det):
    fr = load_frames(tiny_cfg(tiny_dataroot), tiny_gt_det).frames
    F, N, Th, Tf = len(fr), 8, 4, 12
    want = {
        "scene_id": (torch.int64, (F,)), "frame_idx": (torch.int64, (F,)), "is_init": (torch.bool, (F, 1)),
        "timestamp": (torch.float64, (F,)), "ego": (torch.float64, (F, 3)),
        ("det", "xyz"): (torch.float64, (F, N, 3)), ("det", "wlh"): (torch.float32, (F, N, 3)),
        ("det", "vel"): (torch.float32, (F, N, 2)), ("det", "gt_future"): (torch.float64, (F, N, Tf + 1, 2)),
        ("det", "gt_past_mask"): (torch.bool, (F, N, Th)), ("trk", "hist_xy"): (torch.float64, (F, N, Th, 2)),
        ("trk", "gt_future_mask"): (torch.bool, (F, N, Tf + 1)), ("trk", "t"): (torch.float64, (F, N)),
    }
    for k, (dt, shape) in want.items():
        assert fr[k].dtype == dt and tuple(fr[k].shape) == shape, k
    ts = fr["timestamp"][fr["scene_id"] == 0]
    assert ts[0] == 0 and ts[1] == pytest.approx(0.507) and ts[2] == pytest.approx(1.0)


def test_cache_hit_loads_without_rebuilding_and_is_equal(tiny_dataroot, tiny_gt_det, tmp_path, monkeypatch):
    cfg = tiny_cfg(tiny_dataroot)
    built = load_frames(cfg, tiny_gt_det, tmp_path)
    assert (built.path / "index.json").is_file()
    assert all(isinstance(v, MemoryMappedTensor) for v in built.frames.values(True, True))

    def no_rebuild(*a, **k):
        raise AssertionError("cache miss: the frames were rebuilt")

    monkeypatch.setattr(store_mod, "read_dataroot", no_rebuild)
    hit = load_frames(cfg, tiny_gt_det, tmp_path)
    assert hit.path == built.path and hit.index == built.index
    assert (hit.frames == built.frames).all()
    index = json.loads((hit.path / "index.json").read_text())
    assert [s["name"] for s in index["scenes"]] == ["scene-0001", "scene-0002"]
    assert index["splits"] == {TINY_TRAIN: [0], TINY_VAL: [1]}
    assert len(index["samples"]) == len(hit.frames)
    with pytest.raises(AssertionError, match="cache miss"):  # other config -> other key
        load_frames(tiny_cfg(tiny_dataroot, max_objects=4), tiny_gt_det, tmp_path)
    other = write_json(tmp_path / "other.json", {"meta": {}, "results": {}})
    with pytest.raises(AssertionError, match="cache miss"):  # other detections -> other key
        load_frames(cfg, other, tmp_path)
