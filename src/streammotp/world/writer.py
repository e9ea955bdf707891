"""Write simulated scenes as a nuScenes v1.0 dataroot: the 13 tables the devkit loads (with valid
tokens and links), a map PNG, ``<version>/splits.json`` and ``maps/prediction/prediction_scenes.json``.

Scene names come from the devkit's official lists (``nuscenes.utils.splits``) so that the predefined
``train`` / ``val`` splits and the version check work: training scenes take ``train[200:]`` first
(the prediction challenge's ``train`` split), then ``train[:200]`` (its ``train_val``); validation scenes
take ``val`` in order.
"""

from __future__ import annotations

import functools
import hashlib
import struct
import zlib
from dataclasses import dataclass
from pathlib import Path

import numpy as np

from streammotp.atomic import write_json_atomic
from streammotp.nusc.classes import category_to_tracking_name
from streammotp.nusc.geometry import yaw_to_quaternion
from streammotp.nusc.splits import devkit_literals, predefined_splits
from streammotp.world.scene import SceneData
from streammotp.world.sensing import Sensed

TABLES = ("category", "attribute", "visibility", "instance", "sensor", "calibrated_sensor", "ego_pose",
          "log", "scene", "sample", "sample_data", "sample_annotation", "map")

CATEGORIES = {
    "human.pedestrian.adult": "Adult pedestrian.",
    "human.pedestrian.child": "Child pedestrian.",
    "human.pedestrian.wheelchair": "Person in a wheelchair.",
    "human.pedestrian.stroller": "Person pushing a stroller.",
    "human.pedestrian.personal_mobility": "Person on a scooter or similar device.",
    "human.pedestrian.police_officer": "Police officer.",
    "human.pedestrian.construction_worker": "Construction worker.",
    "animal": "Animal.",
    "vehicle.car": "Passenger car, van, SUV.",
    "vehicle.motorcycle": "Motorcycle or scooter.",
    "vehicle.bicycle": "Bicycle.",
    "vehicle.bus.bendy": "Articulated bus.",
    "vehicle.bus.rigid": "Rigid bus.",
    "vehicle.truck": "Truck for goods.",
    "vehicle.construction": "Construction vehicle.",
    "vehicle.emergency.ambulance": "Ambulance.",
    "vehicle.emergency.police": "Police car.",
    "vehicle.trailer": "Trailer.",
    "movable_object.barrier": "Temporary road barrier.",
    "movable_object.trafficcone": "Traffic cone.",
    "movable_object.pushable_pullable": "Pushable or pullable object.",
    "movable_object.debris": "Debris.",
    "static_object.bicycle_rack": "Bicycle rack.",
}
ATTRIBUTES = {
    "vehicle.moving": "Vehicle is moving.",
    "vehicle.stopped": "Vehicle is stopped temporarily.",
    "vehicle.parked": "Vehicle is parked.",
    "cycle.with_rider": "Cycle with a rider.",
    "cycle.without_rider": "Cycle without a rider.",
    "pedestrian.sitting_lying_down": "Pedestrian is sitting or lying down.",
    "pedestrian.standing": "Pedestrian is standing.",
    "pedestrian.moving": "Pedestrian is moving.",
}
VISIBILITY = (("1", "v0-40"), ("2", "v40-60"), ("3", "v60-80"), ("4", "v80-100"))
LIDAR_ROTATION = [float(np.cos(-np.pi / 4)), 0.0, 0.0, float(np.sin(-np.pi / 4))]
"""LIDAR_TOP is mounted rotated by -90 deg about z, as on the real nuScenes car."""


def token(*parts: object) -> str:
    """A deterministic 32-hex token from its parts."""
    return hashlib.md5("/".join(str(p) for p in parts).encode()).hexdigest()


def sample_tokens(seed: int, name: str, num_frames: int) -> list[str]:
    """Tokens of a scene's samples (deterministic, so detectors can run before the tables are written)."""
    return [token("sample", seed, name, t) for t in range(num_frames)]


@functools.lru_cache(maxsize=1)
def official_splits() -> tuple[list[str], list[str], int]:
    """The devkit's official train and val scene names and the prediction challenge's train_val size."""
    official = predefined_splits()
    n_train_val = devkit_literals("nuscenes.eval.prediction.splits", ("NUM_IN_TRAIN_VAL",))["NUM_IN_TRAIN_VAL"]
    return list(official["train"]), list(official["val"]), int(n_train_val)


def official_scene_names(num_train: int, num_val: int) -> tuple[list[str], list[str]]:
    official_train, official_val, n_tv = official_splits()
    train = official_train[n_tv:] + official_train[:n_tv]
    if num_train > len(train) or num_val > len(official_val):
        raise ValueError(f"at most {len(train)} train and {len(official_val)} val scenes (official scene names); "
                         f"asked for {num_train} and {num_val}")
    return train[:num_train], official_val[:num_val]


def attribute_name(category: str, parked: bool, speed: float) -> str | None:
    if category in ("vehicle.bicycle", "vehicle.motorcycle"):
        return "cycle.without_rider" if parked else "cycle.with_rider"
    if category.startswith("vehicle."):
        return "vehicle.parked" if parked else ("vehicle.moving" if speed > 0.5 else "vehicle.stopped")
    if category.startswith("human."):
        return "pedestrian.moving" if speed > 0.3 else "pedestrian.standing"
    return None


def annotation_velocity(xy: np.ndarray, annotated: np.ndarray, t_s: np.ndarray) -> np.ndarray:
    """GT velocity as ``NuScenes.box_velocity`` derives it: centred difference of the neighbouring
    annotations, one-sided at track ends, NaN for single-annotation tracks; [N, T, 2]."""
    N, T = annotated.shape
    tt = np.arange(T)
    prev = np.where(np.roll(annotated, 1, axis=1) & (tt > 0)[None], tt[None] - 1, tt[None])
    nxt = np.where(np.roll(annotated, -1, axis=1) & (tt < T - 1)[None], tt[None] + 1, tt[None])
    rows = np.arange(N)[:, None]
    dt = t_s[nxt] - t_s[prev]
    vel = (xy[rows, nxt] - xy[rows, prev]) / np.where(dt > 0, dt, np.nan)[..., None]
    return np.where(annotated[..., None], vel, np.nan)


@dataclass
class WrittenScene:
    """What the detection writer needs to know about a scene: its sample tokens and GT velocities."""

    name: str
    sample_tokens: list[str]
    velocity: np.ndarray       # [N, T, 2] devkit-style GT velocity


def _png(path: Path, size: int = 16) -> None:
    """A tiny valid greyscale PNG (the devkit only checks that the map file exists)."""
    raw = b"".join(b"\x00" + bytes([255] * size) for _ in range(size))
    def chunk(kind: bytes, data: bytes) -> bytes:
        return struct.pack(">I", len(data)) + kind + data + struct.pack(">I", zlib.crc32(kind + data) & 0xFFFFFFFF)
    png = b"\x89PNG\r\n\x1a\n" + chunk(b"IHDR", struct.pack(">IIBBBBB", size, size, 8, 0, 0, 0, 0))
    png += chunk(b"IDAT", zlib.compress(raw)) + chunk(b"IEND", b"")
    path.write_bytes(png)


class DatarootWriter:
    """Accumulates scenes, then writes every table at once (``finish``)."""

    def __init__(self, out: Path, version: str, seed: int, lidar_forward_m: float, lidar_height_m: float):
        self.out, self.version, self.seed = Path(out), version, seed
        self.tables: dict[str, list[dict]] = {t: [] for t in TABLES}
        self.prediction: dict[str, list[str]] = {}
        self.splits: dict[str, list[str]] = {"synth_train": [], "synth_tune": [], "synth_val": []}
        self.sensor_token = token("sensor", "LIDAR_TOP")
        self.tables["sensor"].append({"token": self.sensor_token, "channel": "LIDAR_TOP", "modality": "lidar"})
        self.cat_tokens = {name: token("category", name) for name in CATEGORIES}
        self.tables["category"] = [{"token": self.cat_tokens[n], "name": n, "description": d} for n, d in CATEGORIES.items()]
        self.attr_tokens = {name: token("attribute", name) for name in ATTRIBUTES}
        self.tables["attribute"] = [{"token": self.attr_tokens[n], "name": n, "description": d} for n, d in ATTRIBUTES.items()]
        self.tables["visibility"] = [{"token": t, "level": lv, "description": f"visibility of whole object is {lv[1:]} %"}
                                     for t, lv in VISIBILITY]
        self.map_token = token("map", seed)
        self.lidar_forward_m, self.lidar_height_m = lidar_forward_m, lidar_height_m

    def add_scene(self, scene_idx: int, name: str, split: str, scene: SceneData, sensed: Sensed,
                  prediction_classes: tuple[str, ...], past_s: float, future_s: float) -> WrittenScene:
        T = len(scene.timestamps_us)
        N = len(scene.category)
        key = (self.seed, name)
        scene_tok, log_tok, cs_tok = token("scene", *key), token("log", *key), token("calib", *key)
        t0 = 1_530_000_000_000_000 + (self.seed % 1000) * 86_400_000_000 + scene_idx * 3_600_000_000
        ts = t0 + scene.timestamps_us
        samples = sample_tokens(self.seed, name, T)
        sds = [token("sample_data", *key, t) for t in range(T)]
        poses = [token("ego_pose", *key, t) for t in range(T)]
        tb = self.tables
        tb["log"].append({"token": log_tok, "logfile": f"synth-{self.seed}-{name}", "vehicle": "synth",
                          "date_captured": "2018-08-01", "location": "synth-town"})
        tb["calibrated_sensor"].append({"token": cs_tok, "sensor_token": self.sensor_token,
                                        "translation": [self.lidar_forward_m, 0.0, self.lidar_height_m],
                                        "rotation": LIDAR_ROTATION, "camera_intrinsic": []})
        tb["scene"].append({"token": scene_tok, "log_token": log_tok, "nbr_samples": T,
                            "first_sample_token": samples[0], "last_sample_token": samples[-1], "name": name,
                            "description": f"synthetic town, seed {self.seed}, split {split}"})
        ego_q = yaw_to_quaternion(scene.ego_yaw)
        for t in range(T):
            prev, nxt = (samples[t - 1] if t else ""), (samples[t + 1] if t < T - 1 else "")
            tb["sample"].append({"token": samples[t], "timestamp": int(ts[t]), "prev": prev, "next": nxt,
                                 "scene_token": scene_tok})
            tb["ego_pose"].append({"token": poses[t], "timestamp": int(ts[t]), "rotation": ego_q[t].tolist(),
                                   "translation": [float(scene.ego_xy[t, 0]), float(scene.ego_xy[t, 1]), 0.0]})
            tb["sample_data"].append({
                "token": sds[t], "sample_token": samples[t], "ego_pose_token": poses[t],
                "calibrated_sensor_token": cs_tok, "timestamp": int(ts[t]), "fileformat": "pcd",
                "is_key_frame": True, "height": 0, "width": 0,
                "filename": f"samples/LIDAR_TOP/{name}__LIDAR_TOP__{int(ts[t])}.pcd.bin",
                "prev": sds[t - 1] if t else "", "next": sds[t + 1] if t < T - 1 else ""})
        rot = yaw_to_quaternion(scene.yaw)
        t_s = scene.timestamps_us / 1e6
        pred_tokens: list[str] = []
        n_past = int(round(past_s / 0.5))
        n_fut = int(round(future_s / 0.5))
        for n in range(N):
            frames = np.nonzero(sensed.annotated[n])[0]
            if len(frames) == 0:
                continue
            inst = token("instance", *key, n)
            toks = [token("ann", *key, n, t) for t in frames]
            cat = scene.category[n]
            tb["instance"].append({"token": inst, "category_token": self.cat_tokens[cat], "nbr_annotations": len(frames),
                                   "first_annotation_token": toks[0], "last_annotation_token": toks[-1]})
            w, l, h = (float(v) for v in scene.size[n])
            for q, t in enumerate(frames):
                attr = attribute_name(cat, bool(scene.parked[n]), float(scene.speed[n, t]))
                tb["sample_annotation"].append({
                    "token": toks[q], "sample_token": samples[t], "instance_token": inst,
                    "visibility_token": str(int(sensed.visibility[n, t])),
                    "attribute_tokens": [self.attr_tokens[attr]] if attr else [],
                    "translation": [float(scene.xy[n, t, 0]), float(scene.xy[n, t, 1]), float(scene.z[n])],
                    "size": [w, l, h], "rotation": rot[n, t].tolist(),
                    "prev": toks[q - 1] if q else "", "next": toks[q + 1] if q < len(frames) - 1 else "",
                    "num_lidar_pts": int(sensed.num_lidar[n, t]), "num_radar_pts": int(sensed.num_radar[n, t])})
            if category_to_tracking_name(cat) in prediction_classes:
                for q, t in enumerate(frames):
                    if q < n_past or q + n_fut >= len(frames):
                        continue
                    if t_s[frames[q + n_fut]] - t_s[t] >= future_s + 0.15:
                        continue
                    pred_tokens.append(f"{inst}_{samples[t]}")
        self.prediction[name] = pred_tokens
        self.splits[f"synth_{split}"].append(name)
        return WrittenScene(name=name, sample_tokens=samples,
                            velocity=annotation_velocity(scene.xy, sensed.annotated, t_s))

    def finish(self) -> None:
        root = self.out / self.version
        root.mkdir(parents=True, exist_ok=True)
        (self.out / "maps" / "prediction").mkdir(parents=True, exist_ok=True)
        map_file = f"maps/{self.map_token}.png"
        _png(self.out / map_file)
        self.tables["map"] = [{"token": self.map_token, "log_tokens": [r["token"] for r in self.tables["log"]],
                               "category": "semantic_prior", "filename": map_file}]
        for name in TABLES:
            _dump(root / f"{name}.json", self.tables[name])
        _dump(root / "splits.json", self.splits)
        _dump(self.out / "maps" / "prediction" / "prediction_scenes.json", self.prediction)


def _dump(path: Path, obj: object) -> None:
    write_json_atomic(path, obj, fsync=False, separators=(",", ":"))
