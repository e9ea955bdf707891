"""The table reader against nuscenes-devkit's own NuScenes class: same scenes, keyframe order, ego
poses and GT trajectories (tiny hand-written dataroot, the synthetic fixture, real mini keyframes)."""

import numpy as np
import pytest
from pyquaternion import Quaternion

from streammotp.data.tables import read_dataroot
from streammotp.nusc.classes import TRACKING_CLASSES, category_to_tracking_name

from data_fixtures import TINY_VERSION, mini_nusc, tiny_dataroot, tiny_nusc  # noqa: F401


def assert_matches_devkit(nusc, dataroot, version):
    ours = read_dataroot(dataroot, version)
    assert [s.name for s in ours.scenes] == [s["name"] for s in nusc.scene]
    for rec, scene in zip(nusc.scene, ours.scenes):
        chain, tok = [], rec["first_sample_token"]
        while tok:
            chain.append(tok)
            tok = nusc.get("sample", tok)["next"]
        assert scene.sample_tokens == chain
        assert scene.timestamps_us.tolist() == [nusc.get("sample", t)["timestamp"] for t in chain]
        for f, t in enumerate(chain):
            sd = nusc.get("sample_data", nusc.get("sample", t)["data"]["LIDAR_TOP"])
            ep = nusc.get("ego_pose", sd["ego_pose_token"])
            np.testing.assert_array_equal(scene.ego[f, :2], ep["translation"][:2])
            assert scene.ego[f, 2] == pytest.approx(Quaternion(ep["rotation"]).yaw_pitch_roll[0], abs=1e-9)
        frame_of = {t: f for f, t in enumerate(chain)}
        n_tracked = 0
        for inst in nusc.instance:
            first = nusc.get("sample_annotation", inst["first_annotation_token"])
            if nusc.get("sample", first["sample_token"])["scene_token"] != rec["token"]:
                continue
            cls = category_to_tracking_name(nusc.get("category", inst["category_token"])["name"])
            if cls is None:
                assert inst["token"] not in scene.instance_tokens
                continue
            n_tracked += 1
            traj, a = [], first
            while True:
                traj.append(a)
                if not a["next"]:
                    break
                a = nusc.get("sample_annotation", a["next"])
            i = scene.instance_tokens.index(inst["token"])
            assert TRACKING_CLASSES[scene.instance_cls[i]] == cls
            rows = np.flatnonzero(scene.ann_inst == i)
            assert scene.ann_frame[rows].tolist() == [frame_of[a["sample_token"]] for a in traj]
            np.testing.assert_array_equal(scene.ann_xyz[rows], [a["translation"] for a in traj])
            np.testing.assert_allclose(scene.ann_wlh[rows], [a["size"] for a in traj], rtol=1e-6)
            np.testing.assert_allclose(scene.ann_yaw[rows], [Quaternion(a["rotation"]).yaw_pitch_roll[0] for a in traj],
                                       atol=1e-9)
            assert scene.ann_tokens[rows[0]] == first["token"]
        assert n_tracked == len(scene.instance_tokens)
    counts = {c: 0 for c in TRACKING_CLASSES}
    for a in nusc.sample_annotation:
        c = category_to_tracking_name(a["category_name"])
        if c:
            counts[c] += 1
    assert ours.annotations_per_class == counts


def test_reader_equals_devkit_on_tiny_dataroot(tiny_nusc, tiny_dataroot):
    assert_matches_devkit(tiny_nusc, tiny_dataroot, TINY_VERSION)


def test_reader_equals_devkit_on_synthetic_dataroot(synth_dataroot):
    from nuscenes.nuscenes import NuScenes

    root = synth_dataroot
    assert_matches_devkit(NuScenes("v1.0-trainval", str(root), verbose=False), root, "v1.0-trainval")


@pytest.mark.shared
@pytest.mark.synthetic_twin("test_reader_equals_devkit_on_synthetic_dataroot")
def test_reader_equals_devkit_on_real_mini(mini_nusc, mini_dataroot):
    assert_matches_devkit(mini_nusc, mini_dataroot, "v1.0-mini")


def test_instance_order_does_not_depend_on_table_order(tiny_dataroot, tmp_path):
    import json
    import shutil

    copy = tmp_path / "root"
    shutil.copytree(tiny_dataroot, copy)
    for name in ("sample_annotation", "instance", "sample", "scene"):
        p = copy / TINY_VERSION / f"{name}.json"
        p.write_text(json.dumps(json.loads(p.read_text())[::-1]))
    a, b = read_dataroot(tiny_dataroot, TINY_VERSION), read_dataroot(copy, TINY_VERSION)
    for sa, sb in zip(sorted(a.scenes, key=lambda s: s.name), sorted(b.scenes, key=lambda s: s.name)):
        assert sa.instance_tokens == sb.instance_tokens and sa.sample_tokens == sb.sample_tokens
        np.testing.assert_array_equal(sa.ann_xyz, sb.ann_xyz)
        np.testing.assert_array_equal(sa.ann_inst, sb.ann_inst)


def test_predefined_splits_equal_the_devkits():
    from nuscenes.utils.splits import create_splits_scenes

    from streammotp.data.splits import predefined_splits

    assert {k: list(v) for k, v in predefined_splits().items()} == create_splits_scenes()
