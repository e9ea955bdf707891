"""The data stage on the world's synthetic dataroot, configured the way users run it (Hydra root
config: data=synth, detector=<profile>), and the `motp-data synth` dispatch."""

import json
import subprocess
import sys

import pytest
import torch

from streammotp.data import load_frames_from_cfg
from streammotp.data.info import summarize
from streammotp.hydra_app import compose

from data_fixtures import check_tracklets


def root_cfg(dataroot, cache, *overrides):
    return compose(overrides=["data=synth", f"data.dataroot={dataroot}", f"paths.cache={cache}", *overrides])


@pytest.fixture(scope="module")
def synth_store(synth_dataroot, tmp_path_factory):
    # the paper's training tracklets (check_tracklets); the tracker-state ones are test_data_tracklet_sim's
    return load_frames_from_cfg(root_cfg(synth_dataroot, tmp_path_factory.mktemp("cache"), "detector=centerpoint",
                                         "extensions=paper"))


def test_synth_frames_from_root_config(synth_store, synth_dataroot):
    idx = synth_store.index
    assert idx["detections"] == str((synth_dataroot / "detections" / "centerpoint.json").resolve())
    assert len(synth_store.split_scene_ids("synth_train")) == 1 and len(synth_store.split_scene_ids("synth_val")) == 1
    c = idx["counters"]
    assert c["frames"]["detections"] == c["detections"]["kept"] - c["frames"]["dropped_over_max"]
    assert 0 < c["frames"]["matched"] < c["frames"]["detections"]  # a noisy detector: some FPs
    for s in range(len(synth_store.scenes)):
        assert check_tracklets(synth_store, s) > 100
        fr = synth_store.scene_frames(s)
        assert len(fr) == 40 and torch.all(fr["timestamp"].diff() > 0)


def test_synth_gt_detector_matches_every_box(synth_dataroot, tmp_path):
    store = load_frames_from_cfg(root_cfg(synth_dataroot, tmp_path, "detector=gt"))
    m = store.frames["det", "mask"]
    assert (store.frames["det", "gt_inst"][m] >= 0).all()


def test_synth_info_counts_equal_devkit(synth_dataroot):
    from collections import Counter

    from nuscenes.nuscenes import NuScenes

    from streammotp.nusc.classes import TRACKING_CLASSES, category_to_tracking_name

    nusc = NuScenes("v1.0-trainval", str(synth_dataroot), verbose=False)
    s = summarize(synth_dataroot, "v1.0-trainval", synth_dataroot / "detections" / "megvii.json")
    ann = Counter(category_to_tracking_name(a["category_name"]) for a in nusc.sample_annotation)
    assert (s["scenes"], s["samples"]) == (len(nusc.scene), len(nusc.sample))
    assert s["annotations"] == {c: ann.get(c, 0) for c in TRACKING_CLASSES}
    assert s["splits"]["synth_train"]["scenes"] == 1 and s["splits"]["synth_val"]["scenes"] == 1
    assert s["splits"]["synth_tune"]["scenes"] == 1
    assert s["splits"]["train"]["scenes"] == 2 and s["splits"]["val"]["scenes"] == 1  # official names, predefined splits
    per = s["detections"]["per_class"]
    assert sum(d["matched"] for d in per.values()) < sum(d["kept"] for d in per.values())


@pytest.mark.slow  # a subprocess: its imports take most of it
def test_motp_data_synth_dispatches_to_the_world():
    r = subprocess.run([sys.executable, "-m", "streammotp.data.cli", "synth"], capture_output=True, text=True,
                       timeout=120)
    assert r.returncode == 2 and "motp-data synth: give the output dataroot" in r.stderr


def test_detector_json_without_path_is_a_clear_error(tmp_path):
    from streammotp.data import DataError

    with pytest.raises(DataError, match="detector.path is not set"):
        load_frames_from_cfg(root_cfg(tmp_path, tmp_path, "detector=json"))
