"""The synthetic dataroot is a genuine nuScenes dataroot: the devkit loads it, links are consistent,
the splits and the prediction agent set are readable by the devkit's own helpers."""

import json
from pathlib import Path

import numpy as np
import pytest

from streammotp.nusc.classes import TRACKING_CLASSES, category_to_tracking_name
from streammotp.world.writer import TABLES

VERSION = "v1.0-trainval"


@pytest.fixture(scope="module")
def nusc(synth_dataroot: Path):
    from nuscenes import NuScenes

    return NuScenes(version=VERSION, dataroot=str(synth_dataroot), verbose=False)


def test_all_tables_written(synth_dataroot: Path):
    for t in TABLES:
        assert (synth_dataroot / VERSION / f"{t}.json").exists(), t
    assert len(TABLES) == 13


def test_devkit_loads_and_links_are_valid(nusc):
    assert len(nusc.scene) == 3
    for scene in nusc.scene:
        tok, seen, prev = scene["first_sample_token"], [], ""
        while tok:
            s = nusc.get("sample", tok)
            assert s["prev"] == prev and s["scene_token"] == scene["token"]
            assert "LIDAR_TOP" in s["data"]
            sd = nusc.get("sample_data", s["data"]["LIDAR_TOP"])
            pose = nusc.get("ego_pose", sd["ego_pose_token"])
            assert sd["timestamp"] == s["timestamp"] == pose["timestamp"]
            seen.append(s)
            prev, tok = tok, s["next"]
        assert len(seen) == scene["nbr_samples"] == 40
        assert seen[-1]["token"] == scene["last_sample_token"]
        gaps = np.diff([s["timestamp"] for s in seen]) / 1e6
        assert np.all((gaps > 0.4) & (gaps < 0.6)) and np.std(gaps) > 0  # 2 Hz with jitter
    for inst in nusc.instance:
        tok, n, prev = inst["first_annotation_token"], 0, ""
        while tok:
            a = nusc.get("sample_annotation", tok)
            assert a["prev"] == prev and a["instance_token"] == inst["token"]
            n += 1
            prev, tok = tok, a["next"]
        assert n == inst["nbr_annotations"] and prev == inst["last_annotation_token"]
    for a in nusc.sample_annotation[:500]:
        q = np.asarray(a["rotation"])
        assert q.shape == (4,) and abs(np.linalg.norm(q) - 1) < 1e-9
        assert a["num_lidar_pts"] >= 0 and a["num_radar_pts"] >= 0
    assert all(Path(nusc.dataroot, m["filename"]).exists() for m in nusc.map)


def test_all_tracking_classes_and_statics_present(nusc):
    cats = {a["category_name"] for a in nusc.sample_annotation}
    tracked = {category_to_tracking_name(c) for c in cats} - {None}
    assert tracked <= set(TRACKING_CLASSES) and {"car", "pedestrian"} <= tracked and len(tracked) >= 5
    assert "movable_object.trafficcone" in cats or "movable_object.barrier" in cats


def test_occluded_boxes_have_no_points(nusc):
    pts = np.asarray([a["num_lidar_pts"] for a in nusc.sample_annotation])
    vis = np.asarray([int(a["visibility_token"]) for a in nusc.sample_annotation])
    radar = np.asarray([a["num_radar_pts"] for a in nusc.sample_annotation])
    hidden = (pts == 0) & (radar == 0)
    assert 0.02 < hidden.mean() < 0.6
    assert np.mean(vis[hidden] == 1) > 0.5  # mostly occluded; the rest are far away
    assert np.median(pts[vis == 4]) > 5 * max(np.median(pts[vis == 1]), 1)


def test_splits_and_prediction_set_readable_by_devkit(nusc, synth_dataroot: Path):
    from nuscenes.eval.prediction.splits import get_prediction_challenge_split
    from nuscenes.prediction import PredictHelper
    from nuscenes.utils.splits import create_splits_scenes, get_scenes_of_split

    names = {s["name"] for s in nusc.scene}
    official = create_splits_scenes()
    train = get_scenes_of_split("synth_train", nusc)
    val = get_scenes_of_split("synth_val", nusc)
    tune = get_scenes_of_split("synth_tune", nusc)  # carved out of the train scenes: official train names
    assert len(train) == 1 and len(tune) == 1 and len(val) == 1 and set(train + tune + val) == names
    assert set(train + tune) <= set(official["train"]) and set(val) <= set(official["val"])
    pred_train = get_prediction_challenge_split("train", str(synth_dataroot))
    pred_val = get_prediction_challenge_split("val", str(synth_dataroot))
    assert pred_train and pred_val
    helper = PredictHelper(nusc)
    for item in pred_train[::25] + pred_val[::25]:
        inst, sample = item.split("_")
        fut = helper.get_future_for_agent(inst, sample, 6, in_agent_frame=False)
        past = helper.get_past_for_agent(inst, sample, 2, in_agent_frame=False)
        assert fut.shape == (12, 2) and len(past) >= 4
    raw = json.loads((synth_dataroot / "maps" / "prediction" / "prediction_scenes.json").read_text())
    assert set(raw) == names
