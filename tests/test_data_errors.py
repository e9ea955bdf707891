"""Bad input: each case raises DataError naming the file, field or token, or is a documented, counted drop."""

import json
import math

import pytest
import torch

from streammotp.data import DataConfig, DataError, load_frames, read_dataroot
from streammotp.data.config import data_config
from streammotp.data.detections import read_detections

from data_fixtures import (TINY_TRAIN, TINY_VAL, TINY_VERSION, copy_dataroot, tiny_dataroot, tiny_gt_det,  # noqa: F401
                           tok, write_json, write_tiny_dataroot)

S0 = tok("scene-0001", "sample", 0)
S1 = tok("scene-0001", "sample", 1)


@pytest.fixture
def broken(tiny_dataroot, tmp_path):
    """A writable copy and an editor: edit(table, fn) applies fn to the table's record list."""
    root = copy_dataroot(tiny_dataroot, tmp_path / "root")

    def edit(table, fn):
        p = root / TINY_VERSION / f"{table}.json"
        records = json.loads(p.read_text())
        fn(records)
        p.write_text(json.dumps(records))
        return root

    return root, edit


def by_token(records, token):
    return next(r for r in records if r["token"] == token)


def test_missing_table(broken):
    root, _ = broken
    (root / TINY_VERSION / "visibility.json").unlink()
    with pytest.raises(DataError, match=r"visibility\.json: table 'visibility' is missing"):
        read_dataroot(root, TINY_VERSION)


def test_missing_version_folder(tiny_dataroot):
    with pytest.raises(DataError, match="v1.0-mini: no such table folder"):
        read_dataroot(tiny_dataroot, "v1.0-mini")


def test_record_missing_field(broken):
    root, edit = broken
    edit("sample", lambda r: by_token(r, S1).pop("timestamp"))
    with pytest.raises(DataError, match=rf"sample\.json: record \d+ \(token '{S1}'\) is missing field 'timestamp'"):
        read_dataroot(root, TINY_VERSION)


def test_broken_sample_link(broken):
    root, edit = broken
    edit("sample", lambda r: by_token(r, S1).update(next="deadbeef"))
    with pytest.raises(DataError, match=f"'next' of sample '{S1}' points to unknown sample 'deadbeef'"):
        read_dataroot(root, TINY_VERSION)


def test_broken_annotation_links(broken):
    root, edit = broken
    ann = tok("scene-0001", "ann", 0, 2)
    edit("sample_annotation", lambda r: by_token(r, ann).update(instance_token="cafe"))
    with pytest.raises(DataError, match=f"record '{ann}' field 'instance_token' points to unknown instance 'cafe'"):
        read_dataroot(root, TINY_VERSION)


def test_broken_annotation_next(broken):
    root, edit = broken
    ann = tok("scene-0001", "ann", 0, 2)
    edit("sample_annotation", lambda r: by_token(r, ann).update(next="f00d"))
    with pytest.raises(DataError, match=f"record '{ann}' field 'next' points to unknown sample_annotation 'f00d'"):
        read_dataroot(root, TINY_VERSION)


def test_nbr_samples_mismatch(broken):
    root, edit = broken
    edit("scene", lambda r: by_token(r, tok("scene-0002")).update(nbr_samples=7))
    with pytest.raises(DataError, match="scene 'scene-0002': nbr_samples is 7 but its 'next' chain has 5"):
        read_dataroot(root, TINY_VERSION)


def test_scene_of_one_frame(tmp_path):
    root = write_tiny_dataroot(tmp_path / "one", frames={"scene-0001": 6, "scene-0002": 1})
    with pytest.raises(DataError, match=r"scene\.json: scene 'scene-0002' .* has 1 keyframe; .* at least 2"):
        read_dataroot(root, TINY_VERSION)


def test_missing_ego_pose_keyframe(broken):
    root, edit = broken
    edit("sample_data", lambda r: r.remove(by_token(r, tok("scene-0002", "sd", 3))))
    with pytest.raises(DataError, match=f"sample '{tok('scene-0002', 'sample', 3)}' .* has no LIDAR_TOP keyframe"):
        read_dataroot(root, TINY_VERSION)


def test_bad_vector_length(broken):
    root, edit = broken
    ann = tok("scene-0002", "ann", 0, 1)
    edit("sample_annotation", lambda r: by_token(r, ann).update(size=[1.0, 2.0]))
    with pytest.raises(DataError, match=f"record '{ann}' field 'size' must be a list of 3 numbers"):
        read_dataroot(root, TINY_VERSION)


def det_file(tmp_path, results):
    return write_json(tmp_path / "det.json", {"meta": {}, "results": results})


def box(name="car", xyz=(10.0, 0.0, 1.0), score=0.5, **kw):
    b = {"translation": list(xyz), "size": [1.9, 4.5, 1.6], "rotation": [1.0, 0.0, 0.0, 0.0],
         "velocity": [0.0, 0.0], "detection_name": name, "detection_score": score}
    b.update(kw)
    return b


TOKENS = [S0, S1]


def test_detection_unknown_sample_token(tmp_path):
    with pytest.raises(DataError, match=r"det\.json: results\['nope'\]: unknown sample token"):
        read_detections(det_file(tmp_path, {"nope": [box()]}), TOKENS)


def test_detection_unknown_class(tmp_path):
    with pytest.raises(DataError, match=rf"results\['{S1}'\]\[1\] field 'detection_name': unknown class 'van'"):
        read_detections(det_file(tmp_path, {S1: [box(), box("van")]}), TOKENS)


def test_detection_missing_field(tmp_path):
    b = box()
    del b["velocity"]
    with pytest.raises(DataError, match=rf"results\['{S0}'\]\[0\] is missing field 'velocity'"):
        read_detections(det_file(tmp_path, {S0: [b]}), TOKENS)


def test_detection_sample_token_mismatch(tmp_path):
    with pytest.raises(DataError, match=f"field 'sample_token' is '{S1}', not the results key '{S0}'"):
        read_detections(det_file(tmp_path, {S0: [box(sample_token=S1)]}), TOKENS)


def test_non_finite_boxes_and_non_tracking_classes_are_dropped_and_counted(tmp_path):
    results = {S0: [box(xyz=(math.nan, 0, 0)), box(score=math.inf), box("barrier"), box("traffic_cone"),
                    box("construction_vehicle"), box(velocity=[math.nan, 1.0], score=0.9), box("pedestrian", score=0.2)]}
    path = tmp_path / "det.json"
    path.write_text(json.dumps({"meta": {}, "results": results}))  # json writes NaN / Infinity literals
    dets, c = read_detections(path, TOKENS)
    assert (c.boxes, c.non_finite, c.non_tracking, c.non_finite_velocity, c.kept) == (7, 2, 3, 1, 2)
    assert dets[S0].score.tolist() == pytest.approx([0.9, 0.2]) and dets[S0].vel[0].tolist() == [0.0, 0.0]
    assert len(dets[S1]) == 0 and c.empty_samples == 1


def test_tracking_format_boxes_are_accepted(tmp_path):
    b = box(tracking_name="bus", tracking_score=0.7, tracking_id="1")
    del b["detection_name"], b["detection_score"]
    dets, _ = read_detections(det_file(tmp_path, {S0: [b]}), TOKENS)
    assert dets[S0].cls.tolist() == [2] and dets[S0].score.tolist() == pytest.approx([0.7])


def test_empty_frames_are_empty_records_and_counted(tiny_dataroot, tmp_path):
    cfg = DataConfig(dataroot=str(tiny_dataroot), version=TINY_VERSION, train_split=TINY_TRAIN, val_split=TINY_VAL)
    store = load_frames(cfg, det_file(tmp_path, {S1: [box()]}))
    assert store.index["counters"]["detections"]["empty_samples"] == 10
    mask = store.frames["det", "mask"]
    assert mask.sum() == 1 and mask[1].sum() == 1 and not store.frames["trk", "mask"].any()
    assert not torch.isnan(store.frames["det", "xyz"]).any()


def test_split_errors(tiny_dataroot, tiny_gt_det):
    cfg = lambda **kw: DataConfig(dataroot=str(tiny_dataroot), version=TINY_VERSION,  # noqa: E731
                                  **{"train_split": TINY_TRAIN, "val_split": TINY_VAL, **kw})
    with pytest.raises(DataError, match="split 'mini_val' needs a version ending in 'mini', got version 'v1.0-trainval'"):
        load_frames(cfg(val_split="mini_val"), tiny_gt_det)
    with pytest.raises(DataError, match=r"unknown split 'nope': .*splits\.json"):
        load_frames(cfg(val_split="nope"), tiny_gt_det)
    with pytest.raises(DataError, match="split 'val': none of its 150 scenes is in"):
        load_frames(cfg(val_split="val"), tiny_gt_det)


def test_config_and_path_errors(tiny_dataroot, tmp_path):
    with pytest.raises(DataError, match="data.slice_len must be >= 1"):
        DataConfig(dataroot=str(tiny_dataroot), slice_len=0)
    with pytest.raises(DataError, match="data.dataroot is not set"):
        data_config({"dataroot": "???"})
    cfg = DataConfig(dataroot=str(tiny_dataroot), version=TINY_VERSION, train_split=TINY_TRAIN, val_split=TINY_VAL)
    with pytest.raises(DataError, match=r"missing\.json: detection file not found"):
        load_frames(cfg, tmp_path / "missing.json")
    bad = tmp_path / "bad.json"
    bad.write_text("{not json")
    with pytest.raises(DataError, match=r"bad\.json: not valid JSON"):
        load_frames(cfg, bad)
