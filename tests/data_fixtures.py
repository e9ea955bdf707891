"""Data-area fixtures: a tiny hand-written nuScenes-format dataroot (exact control for association,
tracklet and bad-input tests) and detection files the tests make (GT-derived, perturbed)."""

from __future__ import annotations

import hashlib
import json
import shutil
from pathlib import Path

import numpy as np
import pytest
import torch

from conftest import SYNTH_VERSION
from streammotp.nusc.classes import category_to_tracking_name
from streammotp.nusc.geometry import yaw_to_quaternion

TINY_VERSION = "v1.0-trainval"
TINY_TRAIN, TINY_VAL = "tiny_train", "tiny_val"
PNG_1x1 = bytes.fromhex(
    "89504e470d0a1a0a0000000d4948445200000001000000010800000000"
    "3a7e9b550000000a49444154789c6360000000020001e221bc330000000049454e44ae426082"
)


def tok(*parts) -> str:
    return hashlib.md5("/".join(map(str, parts)).encode()).hexdigest()


def tiny_tracks() -> dict[str, list[dict]]:
    """scene name -> objects: category, frames (keyframe indices), xy per frame, yaw, size."""
    return {
        "scene-0001": [
            {"cat": "vehicle.car", "frames": range(0, 6), "xy": lambda f: (10.0 + 2.0 * f, 0.0), "yaw": 0.0},
            {"cat": "vehicle.car", "frames": range(1, 5), "xy": lambda f: (10.0 + 2.0 * f, 1.5), "yaw": 0.0},
            {"cat": "human.pedestrian.adult", "frames": [0, 1, 3, 4], "xy": lambda f: (5.0, 3.0 + 0.5 * f), "yaw": 1.57},
            {"cat": "movable_object.trafficcone", "frames": range(0, 6), "xy": lambda f: (2.0, -2.0), "yaw": 0.0},
        ],
        "scene-0002": [
            {"cat": "vehicle.truck", "frames": range(0, 5), "xy": lambda f: (-20.0 - 1.0 * f, 4.0), "yaw": 3.14},
            {"cat": "vehicle.bicycle", "frames": range(2, 5), "xy": lambda f: (0.0, -8.0 + f), "yaw": 1.57},
        ],
    }


def write_tiny_dataroot(root: Path, frames: dict[str, int] | None = None) -> Path:
    """Write the 13 tables (+ splits.json, map PNG); tables are written in shuffled order on purpose."""
    frames = frames or {"scene-0001": 6, "scene-0002": 5}
    tracks = tiny_tracks()
    v = root / TINY_VERSION
    v.mkdir(parents=True, exist_ok=True)
    (root / "maps").mkdir(exist_ok=True)
    (root / "maps" / "tiny.png").write_bytes(PNG_1x1)
    cats = sorted({o["cat"] for objs in tracks.values() for o in objs})
    t = {name: [] for name in ("category", "attribute", "visibility", "instance", "sensor", "calibrated_sensor",
                               "ego_pose", "log", "scene", "sample", "sample_data", "sample_annotation", "map")}
    t["category"] = [{"token": tok("cat", c), "name": c, "description": c} for c in cats]
    t["visibility"] = [{"token": "4", "level": "v80-100", "description": "visible"}]
    t["sensor"] = [{"token": tok("sensor"), "channel": "LIDAR_TOP", "modality": "lidar"}]
    t["calibrated_sensor"] = [{"token": tok("cs"), "sensor_token": tok("sensor"), "translation": [0.9, 0.0, 1.8],
                               "rotation": [0.7071, 0.0, 0.0, -0.7071], "camera_intrinsic": []}]
    t["log"] = [{"token": tok("log"), "logfile": "tiny", "vehicle": "v", "date_captured": "2026-01-01",
                 "location": "singapore-onenorth"}]
    t["map"] = [{"token": tok("map"), "log_tokens": [tok("log")], "category": "semantic_prior",
                 "filename": "maps/tiny.png"}]
    base_ts = 1_600_000_000_000_000
    for si, (scene, n) in enumerate(frames.items()):
        samples = [tok(scene, "sample", f) for f in range(n)]
        for f in range(n):
            ts = base_ts + si * 100_000_000 + f * 500_000 + (7_000 if f % 2 else 0)
            t["sample"].append({"token": samples[f], "timestamp": ts, "prev": samples[f - 1] if f else "",
                                "next": samples[f + 1] if f + 1 < n else "", "scene_token": tok(scene)})
            t["ego_pose"].append({"token": tok(scene, "ego", f), "timestamp": ts,
                                  "translation": [1.0 * f, 0.5 * si, 0.0],
                                  "rotation": yaw_to_quaternion(0.1 * f).tolist()})
            t["sample_data"].append({"token": tok(scene, "sd", f), "sample_token": samples[f],
                                     "ego_pose_token": tok(scene, "ego", f), "calibrated_sensor_token": tok("cs"),
                                     "timestamp": ts, "fileformat": "pcd", "is_key_frame": True, "height": 0,
                                     "width": 0, "filename": f"samples/LIDAR_TOP/{scene}_{f}.pcd.bin",
                                     "prev": tok(scene, "sd", f - 1) if f else "",
                                     "next": tok(scene, "sd", f + 1) if f + 1 < n else ""})
        t["scene"].append({"token": tok(scene), "log_token": tok("log"), "nbr_samples": n,
                           "first_sample_token": samples[0], "last_sample_token": samples[-1],
                           "name": scene, "description": "tiny"})
        for oi, obj in enumerate(tracks.get(scene, [])):
            fs = [f for f in obj["frames"] if f < n]
            if not fs:
                continue
            inst = tok(scene, "inst", oi)
            anns = [tok(scene, "ann", oi, f) for f in fs]
            t["instance"].append({"token": inst, "category_token": tok("cat", obj["cat"]), "nbr_annotations": len(fs),
                                  "first_annotation_token": anns[0], "last_annotation_token": anns[-1]})
            for k, f in enumerate(fs):
                x, y = obj["xy"](f)
                t["sample_annotation"].append({
                    "token": anns[k], "sample_token": samples[f], "instance_token": inst, "visibility_token": "4",
                    "attribute_tokens": [], "translation": [x, y, 1.0], "size": [1.9, 4.5, 1.6],
                    "rotation": yaw_to_quaternion(obj["yaw"]).tolist(), "prev": anns[k - 1] if k else "",
                    "next": anns[k + 1] if k + 1 < len(fs) else "", "num_lidar_pts": 5, "num_radar_pts": 0})
    rng = np.random.default_rng(0)
    for name, records in t.items():
        order = rng.permutation(len(records))
        (v / f"{name}.json").write_text(json.dumps([records[i] for i in order]))
    (v / "splits.json").write_text(json.dumps({TINY_TRAIN: ["scene-0001"], TINY_VAL: ["scene-0002"]}))
    return root


NON_TRACKING_DET_NAME = {"movable_object.barrier": "barrier", "movable_object.trafficcone": "traffic_cone",
                         "vehicle.construction": "construction_vehicle"}


def category_to_detection_name(category: str) -> str | None:
    """The devkit's detection-class mapping (its module import costs seconds)."""
    return category_to_tracking_name(category) or NON_TRACKING_DET_NAME.get(category)


def gt_detections(dataroot: Path, version: str, noise_m: float = 0.0, seed: int = 0) -> dict:
    """A detection submission made from the GT boxes (detection classes only), xy noise, random scores."""
    v = Path(dataroot) / version
    load = lambda n: json.loads((v / f"{n}.json").read_text())  # noqa: E731
    cat = {c["token"]: c["name"] for c in load("category")}
    inst = {i["token"]: cat[i["category_token"]] for i in load("instance")}
    rng = np.random.default_rng(seed)
    results: dict[str, list] = {s["token"]: [] for s in load("sample")}
    for a in load("sample_annotation"):
        name = category_to_detection_name(inst[a["instance_token"]])
        if name is None:
            continue
        xyz = np.asarray(a["translation"], dtype=float)
        xyz[:2] += rng.normal(0.0, noise_m, 2) if noise_m else 0.0
        results[a["sample_token"]].append({
            "sample_token": a["sample_token"], "translation": xyz.tolist(), "size": a["size"],
            "rotation": a["rotation"], "velocity": [0.0, 0.0], "detection_name": name,
            "detection_score": float(rng.uniform(0.05, 1.0)), "attribute_name": ""})
    return {"meta": {"use_lidar": True}, "results": results}


def write_json(path: Path, obj) -> Path:
    path.write_text(json.dumps(obj))
    return path


@pytest.fixture(scope="session")
def tiny_dataroot(tmp_path_factory) -> Path:
    return write_tiny_dataroot(tmp_path_factory.mktemp("tiny") / "root")


@pytest.fixture(scope="session")
def tiny_gt_det(tiny_dataroot, tmp_path_factory) -> Path:
    return write_json(tmp_path_factory.mktemp("tinydet") / "gt.json", gt_detections(tiny_dataroot, TINY_VERSION))


@pytest.fixture(scope="session")
def mini_det(mini_dataroot, tmp_path_factory) -> Path:
    """Perturbed GT detections on the real mini keyframes (0.3 m xy noise)."""
    return write_json(tmp_path_factory.mktemp("minidet") / "det.json",
                      gt_detections(mini_dataroot, "v1.0-mini", noise_m=0.3))


def synth_cfg(root: Path, **kw):
    """The data config of the synthetic dataroot: synth_train / synth_val."""
    from streammotp.data import DataConfig

    return DataConfig(dataroot=str(root), version=SYNTH_VERSION, train_split="synth_train", val_split="synth_val", **kw)


@pytest.fixture(scope="session")
def synth_det(synth_dataroot, tmp_path_factory) -> Path:
    """``mini_det``'s twin: perturbed GT detections on the synthetic dataroot (0.3 m xy noise)."""
    return write_json(tmp_path_factory.mktemp("synthdet") / "det.json",
                      gt_detections(synth_dataroot, SYNTH_VERSION, noise_m=0.3))


def copy_dataroot(src: Path, dst: Path) -> Path:
    """A writable copy of a dataroot's tables (tests then break one thing)."""
    shutil.copytree(src, dst)
    return dst


@pytest.fixture(scope="session")
def mini_nusc(mini_dataroot):
    from nuscenes.nuscenes import NuScenes

    return NuScenes("v1.0-mini", str(mini_dataroot), verbose=False)


@pytest.fixture(scope="session")
def synth_nusc(synth_dataroot):
    from nuscenes.nuscenes import NuScenes

    return NuScenes(SYNTH_VERSION, str(synth_dataroot), verbose=False)


@pytest.fixture(scope="session")
def tiny_nusc(tiny_dataroot):
    from nuscenes.nuscenes import NuScenes

    return NuScenes(TINY_VERSION, str(tiny_dataroot), verbose=False)


def check_tracklets(store, scene):
    fr = store.scene_frames(scene)
    dm, dg = fr["det", "mask"], fr["det", "gt_inst"]
    assert not fr["trk", "mask"][0].any() and fr["is_init"][0].all() and not fr["is_init"][1:].any()
    tm = fr["trk", "mask"]
    assert torch.equal(tm[1:], (dm & (dg >= 0))[:-1])
    for k in ("xyz", "wlh", "yaw", "vel", "cls", "score"):
        assert torch.equal(fr["trk", k][1:][tm[1:]], fr["det", k][:-1][tm[1:]]), k
    assert torch.equal(fr["trk", "id"][1:][tm[1:]], dg[:-1][tm[1:]])
    assert (fr["trk", "id"][~tm] == -1).all()
    t_prev = fr["timestamp"][:-1, None].expand_as(tm[1:])
    assert torch.equal(fr["trk", "t"][1:][tm[1:]], t_prev[tm[1:]])
    hm, hxy = fr["trk", "hist_mask"], fr["trk", "hist_xy"]
    assert torch.equal(hm[..., -1], tm)
    assert torch.equal(hxy[..., -1, :][tm], fr["trk", "xyz"][..., :2][tm])
    th = hm.shape[-1]
    checked = 0
    for t, i, s in zip(*torch.nonzero(hm, as_tuple=True)):
        f = t - th + s
        g = fr["trk", "id"][t, i]
        j = torch.nonzero(dg[f] == g).flatten()
        assert len(j) == 1, "history step without the matched detection of that frame"
        assert torch.equal(hxy[t, i, s], fr["det", "xyz"][f, j[0], :2])
        assert fr["trk", "hist_t"][t, i, s] == fr["timestamp"][f]
        checked += 1
    # steps without a matched detection of the instance are masked
    for t in range(1, len(fr)):
        for i in torch.nonzero(tm[t]).flatten():
            g = fr["trk", "id"][t, i]
            for s in range(th):
                f = t - th + s
                has = f >= 0 and bool((dg[f] == g).any())
                assert bool(hm[t, i, s]) == has
    return checked
