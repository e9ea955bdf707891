"""Synthetic detection JSONs: devkit-loadable, and the profiles are ordered gt < centerpoint < megvii in
recall and centre error, as the real detectors they are calibrated on (docs/realism.md)."""

import json
from pathlib import Path

import numpy as np
import pytest

from streammotp.nusc.classes import DETECTION_CLASSES
from streammotp.world.detections import CATEGORY_TO_DETECTION

VERSION = "v1.0-trainval"
PROFILES = ("gt", "centerpoint", "megvii")


@pytest.fixture(scope="module")
def nusc(synth_dataroot: Path):
    from nuscenes import NuScenes

    return NuScenes(version=VERSION, dataroot=str(synth_dataroot), verbose=False)


@pytest.fixture(scope="module")
def gt_boxes(nusc):
    """Per sample: GT detection-class boxes that the gt profile must see (visible, inside +-54 m)."""
    from nuscenes.eval.detection.utils import category_to_detection_name
    from streammotp.nusc.geometry import quaternion_to_yaw

    out = {}
    for s in nusc.sample:
        pose = nusc.get("ego_pose", nusc.get("sample_data", s["data"]["LIDAR_TOP"])["ego_pose_token"])
        yaw = quaternion_to_yaw(np.asarray(pose["rotation"]))
        rows = []
        for tok in s["anns"]:
            a = nusc.get("sample_annotation", tok)
            name = category_to_detection_name(a["category_name"])
            if name is None:
                continue
            rel = np.asarray(a["translation"][:2]) - np.asarray(pose["translation"][:2])
            local = [rel[0] * np.cos(yaw) + rel[1] * np.sin(yaw), -rel[0] * np.sin(yaw) + rel[1] * np.cos(yaw)]
            rows.append((tok, name, a["translation"][0], a["translation"][1], np.hypot(*rel),
                         a["num_lidar_pts"], a["num_radar_pts"], max(abs(local[0]), abs(local[1])) < 54.0))
        out[s["token"]] = rows
    return out


def _load(dataroot: Path, profile: str) -> dict:
    return json.loads((dataroot / "detections" / f"{profile}.json").read_text())


def test_category_mapping_matches_devkit():
    from nuscenes.eval.detection.utils import category_to_detection_name
    from streammotp.world.writer import CATEGORIES

    for cat in CATEGORIES:
        assert CATEGORY_TO_DETECTION.get(cat) == category_to_detection_name(cat), cat


@pytest.mark.parametrize("profile", PROFILES)
def test_devkit_loads_detections(synth_dataroot: Path, nusc, profile: str):
    from nuscenes.eval.common.config import config_factory
    from nuscenes.eval.common.loaders import load_prediction
    from nuscenes.eval.detection.data_classes import DetectionBox

    config_factory("detection_cvpr_2019")
    boxes, meta = load_prediction(str(synth_dataroot / "detections" / f"{profile}.json"), 500, DetectionBox)
    assert set(boxes.sample_tokens) == {s["token"] for s in nusc.sample}
    names = {b.detection_name for b in boxes.all}
    assert names <= set(DETECTION_CLASSES) and {"car", "pedestrian"} <= names
    assert names & {"traffic_cone", "barrier"}
    assert meta["use_lidar"] is True
    assert all(np.all(np.isfinite(b.velocity)) for b in boxes.all)


def _match(dets: list[dict], gts: list[tuple]) -> tuple[list[tuple[float, float, int, int]], list[float]]:
    """Greedy by descending score: same class, centre < 2 m. Returns (error, range, lidar pts, gt idx) per
    match and the scores of unmatched detections."""
    used = set()
    matches, fps = [], []
    for d in sorted(dets, key=lambda b: -b["detection_score"]):
        best, best_e = None, 2.0
        for k, g in enumerate(gts):
            if k in used or g[1] != d["detection_name"]:
                continue
            e = np.hypot(d["translation"][0] - g[2], d["translation"][1] - g[3])
            if e < best_e:
                best, best_e = k, e
        if best is None:
            fps.append(d["detection_score"])
        else:
            used.add(best)
            matches.append((best_e, gts[best][4], gts[best][5], best, d["detection_score"]))
    return matches, fps


@pytest.fixture(scope="module")
def quality(synth_dataroot: Path, gt_boxes):
    out = {}
    for p in PROFILES:
        res = _load(synth_dataroot, p)["results"]
        errs, ranges, pts, tp_scores, fp_scores = [], [], [], [], []
        n_visible, n_hit, pts_all, hit_all = 0, 0, [], []
        for sample, gts in gt_boxes.items():
            matches, fps = _match(res[sample], gts)
            fp_scores += fps
            hit = {m[3] for m in matches}
            for k, g in enumerate(gts):
                if g[7] and g[5] + g[6] > 0:
                    n_visible += 1
                    n_hit += k in hit
                    pts_all.append(g[5])
                    hit_all.append(k in hit)
            for e, r, n, _, sc in matches:
                errs.append(e)
                ranges.append(r)
                pts.append(n)
                tp_scores.append(sc)
        out[p] = dict(err=np.asarray(errs), range=np.asarray(ranges), tp=np.asarray(tp_scores),
                      fp=np.asarray(fp_scores), recall=n_hit / n_visible, pts=np.asarray(pts_all),
                      hit=np.asarray(hit_all), n_det=sum(len(v) for v in res.values()))
    return out


def test_gt_profile_is_perfect(quality):
    q = quality["gt"]
    assert q["recall"] == 1.0 and len(q["fp"]) == 0
    assert q["err"].max() < 1e-6 and np.all(q["tp"] == 1.0)


def test_gt_velocity_is_the_devkit_box_velocity(synth_dataroot: Path, nusc):
    res = _load(synth_dataroot, "gt")["results"]
    checked = 0
    for s in nusc.sample[:: 7]:
        by_pos = {(round(b["translation"][0], 6), round(b["translation"][1], 6)): b for b in res[s["token"]]}
        for tok in s["anns"]:
            a = nusc.get("sample_annotation", tok)
            b = by_pos.get((round(a["translation"][0], 6), round(a["translation"][1], 6)))
            if b is None:
                continue
            v = np.nan_to_num(nusc.box_velocity(tok)[:2], nan=0.0)
            np.testing.assert_allclose(b["velocity"], v, rtol=1e-5, atol=1e-5)
            checked += 1
    assert checked > 100


def test_noise_ordering(quality):
    cp, mg = quality["centerpoint"], quality["megvii"]
    assert 1.0 > cp["recall"] > mg["recall"] > 0.3
    assert 0.0 < np.median(cp["err"]) < np.median(mg["err"])
    # as the real files: CenterPoint writes more (mostly low-score) boxes than MEGVII
    assert 0 < len(mg["fp"]) and mg["n_det"] < cp["n_det"]


def test_noise_grows_with_range_and_occlusion(quality):
    cp = quality["centerpoint"]
    near, far = cp["err"][cp["range"] < 20], cp["err"][cp["range"] > 35]
    assert np.median(far) > np.median(near)
    few, many = cp["hit"][cp["pts"] < 5], cp["hit"][cp["pts"] > 50]
    assert few.mean() < many.mean()


def test_scores_separate_true_and_false_positives(quality):
    for p in ("centerpoint", "megvii"):
        q = quality[p]
        assert np.median(q["tp"]) > np.median(q["fp"]) + 0.3
        assert 0.0 < q["fp"].min() and q["tp"].max() < 1.0
        # a realistic spread of scores, not a constant
        assert np.std(q["tp"]) > 0.05
