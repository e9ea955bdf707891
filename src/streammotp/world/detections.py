"""Synthetic detectors: turn the GT boxes of a scene into a detection-results JSON in the nuScenes
detection submission format, with a noise model per profile (``conf/detector/<name>.yaml``, key
``profile``).

Noise model, per GT box inside the detection area: it is detected with probability
``recall_max * class_recall * range term * point term`` (misses at range and under occlusion); its
centre is perturbed with a standard deviation growing with range (plus rare outliers), its size
multiplicatively, its yaw by Gaussian noise and sometimes by pi (a flipped heading), its velocity by
absolute + relative noise, and its class is sometimes confused with a similar one. Scores are
sigmoids of a logit that falls with range and rises with lidar points. False positives (clutter and
near-duplicates of real objects) get low scores. ``perfect: true`` (the ``gt`` profile) copies every
visible GT box exactly, with score 1 and the devkit-style GT velocity.
"""

from __future__ import annotations

import json
import os
from dataclasses import dataclass, field
from pathlib import Path

import numpy as np

from streammotp.nusc.classes import DETECTION_CLASSES
from streammotp.nusc.geometry import wrap_angle, yaw_to_quaternion
from streammotp.world.config import _build
from streammotp.world.scene import SceneData
from streammotp.world.sensing import Sensed
from streammotp.world.writer import WrittenScene

_CONFUSION = {
    "car": ("truck",), "truck": ("car", "bus", "construction_vehicle"), "bus": ("truck",),
    "trailer": ("truck", "construction_vehicle"), "construction_vehicle": ("truck", "trailer"),
    "pedestrian": ("bicycle", "traffic_cone"), "motorcycle": ("bicycle",), "bicycle": ("motorcycle", "pedestrian"),
    "traffic_cone": ("pedestrian", "barrier"), "barrier": ("traffic_cone",),
}
CATEGORY_TO_DETECTION: dict[str, str] = {
    "movable_object.barrier": "barrier", "vehicle.bicycle": "bicycle", "vehicle.bus.bendy": "bus",
    "vehicle.bus.rigid": "bus", "vehicle.car": "car", "vehicle.construction": "construction_vehicle",
    "vehicle.motorcycle": "motorcycle", "human.pedestrian.adult": "pedestrian", "human.pedestrian.child": "pedestrian",
    "human.pedestrian.construction_worker": "pedestrian", "human.pedestrian.police_officer": "pedestrian",
    "movable_object.trafficcone": "traffic_cone", "vehicle.trailer": "trailer", "vehicle.truck": "truck",
}
"""The devkit's ``category_to_detection_name`` mapping (kept here so synthesis never imports the devkit,
whose import takes seconds; a test checks it against the devkit)."""
_VEHICLE = frozenset({"car", "truck", "bus", "trailer", "construction_vehicle"})
_CYCLE = frozenset({"motorcycle", "bicycle"})


@dataclass(frozen=True)
class PointsUnknown:
    """What replaces the lidar point count where the GT has none (``motp-data detect points=unknown``,
    e.g. the real mini tables, whose every box has ``num_lidar_pts = 1``): the detection probability's
    point term becomes the visible fraction of the GT box's range bin, and the score's point term
    uses ``score_points``. ``motp-data synth`` never uses these values."""

    range_edges_m: tuple[float, ...] = (20.0, 30.0)
    visible_fraction: tuple[float, ...] = (1.0, 1.0, 1.0)
    score_points: float = 0.0

    def visible(self, dist: np.ndarray) -> np.ndarray:
        return np.asarray(self.visible_fraction)[np.searchsorted(self.range_edges_m, dist, side="right")]


@dataclass(frozen=True)
class DetectorProfile:
    perfect: bool = False
    range_m: float = 54.0
    recall_max: float = 0.92
    recall_range_m: float = 45.0
    recall_range_scale_m: float = 6.0
    min_points_half: float = 4.0
    class_recall: dict[str, float] = field(default_factory=dict)
    pos_std_m: float = 0.08
    pos_std_per_m: float = 0.004
    pos_outlier_prob: float = 0.03
    pos_outlier_std_m: float = 0.6
    size_std_frac: float = 0.06
    yaw_std_rad: float = 0.05
    pedestrian_yaw_std_rad: float = 0.4
    yaw_flip_prob: float = 0.03
    vel_std: float = 0.25
    vel_std_frac: float = 0.1
    class_confusion_prob: float = 0.02
    score_logit_mean: float = 2.0
    score_logit_per_m: float = 0.04
    score_points_gain: float = 0.3
    score_logit_std: float = 0.9
    fp_per_sample: float = 25.0
    fp_duplicate_frac: float = 0.3
    fp_score_logit_mean: float = -2.5
    fp_score_logit_std: float = 0.8
    fp_classes: dict[str, float] = field(default_factory=lambda: {"car": 0.4, "pedestrian": 0.3, "barrier": 0.1,
                                                                   "traffic_cone": 0.1, "truck": 0.05, "bicycle": 0.05})
    max_boxes: int = 500
    score_min: float = 0.0
    points_unknown: PointsUnknown = field(default_factory=PointsUnknown)

    @staticmethod
    def from_mapping(data, where: str = "detector.profile") -> "DetectorProfile":
        prof = _build(DetectorProfile, data, where)
        bad = set(prof.class_recall) - set(DETECTION_CLASSES)
        bad |= set(prof.fp_classes) - set(DETECTION_CLASSES)
        if bad:
            raise ValueError(f"{where}: unknown detection class(es) {sorted(bad)}")
        pu = prof.points_unknown
        if len(pu.visible_fraction) != len(pu.range_edges_m) + 1 or not all(0 <= v <= 1 for v in pu.visible_fraction):
            raise ValueError(f"{where}.points_unknown.visible_fraction must be {len(pu.range_edges_m) + 1} values in "
                             f"[0, 1] (one per range bin of range_edges_m), got {list(pu.visible_fraction)}")
        if not 0 < prof.max_boxes <= 500:
            raise ValueError(f"{where}.max_boxes must be in 1..500 (the submission limit), got {prof.max_boxes}")
        return prof


def _attribute(name: str, speed: float) -> str:
    if name in _VEHICLE:
        return "vehicle.moving" if speed > 0.5 else "vehicle.parked"
    if name in _CYCLE:
        return "cycle.with_rider" if speed > 0.5 else "cycle.without_rider"
    if name == "pedestrian":
        return "pedestrian.moving" if speed > 0.3 else "pedestrian.standing"
    return ""


def _sigmoid(x: np.ndarray) -> np.ndarray:
    return 1.0 / (1.0 + np.exp(-x))


@dataclass
class FrameGT:
    """The GT boxes of one keyframe a detector may see (detection classes only) and the ego pose.
    ``num_lidar`` / ``num_radar`` are None when the GT carries no point counts (points-unknown mode)."""

    sample_token: str
    ego: tuple[float, float, float]   # x, y, yaw of the LIDAR_TOP keyframe's ego pose
    names: np.ndarray                 # [n] object: detection class
    xy: np.ndarray                    # [n, 2] global
    z: np.ndarray                     # [n]
    size: np.ndarray                  # [n, 3] w, l, h
    yaw: np.ndarray                   # [n]
    vel: np.ndarray                   # [n, 2] devkit-style GT velocity (NaN where undefined)
    num_lidar: np.ndarray | None = None
    num_radar: np.ndarray | None = None


def detect_scene(prof: DetectorProfile, scene: SceneData, sensed: Sensed, written: WrittenScene,
                 class_sizes: dict[str, np.ndarray], rng: np.random.Generator) -> dict[str, list[dict]]:
    """Detection boxes of every sample of one simulated scene: ``{sample_token: [box, ...]}``."""
    det_name = np.asarray([CATEGORY_TO_DETECTION.get(c, "") for c in scene.category], dtype=object)
    out: dict[str, list[dict]] = {}
    for t in range(sensed.annotated.shape[1]):
        idx = np.nonzero(sensed.annotated[:, t] & (det_name != ""))[0]
        frame = FrameGT(sample_token=written.sample_tokens[t],
                        ego=(float(scene.ego_xy[t, 0]), float(scene.ego_xy[t, 1]), float(scene.ego_yaw[t])),
                        names=det_name[idx], xy=scene.xy[idx, t], z=scene.z[idx], size=scene.size[idx],
                        yaw=scene.yaw[idx, t], vel=written.velocity[idx, t],
                        num_lidar=sensed.num_lidar[idx, t], num_radar=sensed.num_radar[idx, t])
        out[frame.sample_token] = detect_frame(prof, frame, class_sizes, rng)
    return out


def detect_frame(prof: DetectorProfile, gt: FrameGT, class_sizes: dict[str, np.ndarray],
                 rng: np.random.Generator) -> list[dict]:
    """The detection boxes of one keyframe (the one implementation behind ``motp-data synth`` and
    ``motp-data detect``), sorted by descending score."""
    ex, ey, eyaw = gt.ego
    rel = gt.xy - np.asarray([ex, ey])
    c, s = np.cos(eyaw), np.sin(eyaw)
    local = np.stack([rel[:, 0] * c + rel[:, 1] * s, -rel[:, 0] * s + rel[:, 1] * c], axis=1)
    cand = np.all(np.abs(local) < prof.range_m, axis=1)
    known = gt.num_lidar is not None
    if known:
        cand &= (gt.num_lidar + gt.num_radar) > 0
    idx = np.nonzero(cand)[0]
    dist = np.linalg.norm(rel[idx], axis=1)
    vel = np.nan_to_num(gt.vel[idx], nan=0.0)
    names = np.asarray(gt.names[idx], dtype=object)
    xy, yaw, size, z = gt.xy[idx].copy(), gt.yaw[idx].copy(), gt.size[idx].copy(), gt.z[idx].copy()
    lidar = gt.num_lidar[idx] if known else None
    if prof.perfect:
        score = np.ones(len(idx))
    else:
        cls_r = np.asarray([prof.class_recall.get(n, 1.0) for n in names])
        p = prof.recall_max * cls_r * _sigmoid((prof.recall_range_m - dist) / prof.recall_range_scale_m)
        if known:
            p *= 1.0 - np.exp(-np.log(2.0) * lidar / prof.min_points_half)
        else:
            p *= prof.points_unknown.visible(dist)
        keep = rng.random(len(idx)) < p
        idx, dist, vel, names = idx[keep], dist[keep], vel[keep], names[keep]
        xy, yaw, size, z = xy[keep], yaw[keep], size[keep], z[keep]
        n = len(idx)
        std = prof.pos_std_m + prof.pos_std_per_m * dist
        outlier = rng.random(n) < prof.pos_outlier_prob
        std = np.where(outlier, np.hypot(std, prof.pos_outlier_std_m), std)
        xy = xy + std[:, None] * rng.standard_normal((n, 2))
        z = z + 0.5 * std * rng.standard_normal(n)
        size = size * np.exp(prof.size_std_frac * rng.standard_normal((n, 3)))
        ystd = np.where(names == "pedestrian", prof.pedestrian_yaw_std_rad, prof.yaw_std_rad)
        yaw = yaw + ystd * rng.standard_normal(n) + np.pi * (rng.random(n) < prof.yaw_flip_prob)
        vel = vel * (1 + prof.vel_std_frac * rng.standard_normal((n, 2))) + prof.vel_std * rng.standard_normal((n, 2))
        conf = rng.random(n) < prof.class_confusion_prob
        for q in np.nonzero(conf)[0]:
            alts = _CONFUSION[names[q]]
            names[q] = alts[int(rng.integers(len(alts)))]
        points = np.log1p(lidar[keep]) if known else np.full(n, np.log1p(prof.points_unknown.score_points))
        logit = (prof.score_logit_mean - prof.score_logit_per_m * dist + prof.score_points_gain * points
                 - 1.0 * conf + prof.score_logit_std * rng.standard_normal(n))
        score = _sigmoid(logit)
        # false positives: near-duplicates of true objects and clutter
        n_fp = int(rng.poisson(prof.fp_per_sample))
        n_dup = min(int(rng.binomial(n_fp, prof.fp_duplicate_frac)), len(idx))
        fp_names = list(rng.choice(list(prof.fp_classes), size=n_fp - n_dup,
                                   p=_norm(list(prof.fp_classes.values()))))
        dup = rng.choice(len(idx), size=n_dup, replace=False) if n_dup else np.zeros(0, np.int64)
        local_fp = rng.uniform(-prof.range_m, prof.range_m, size=(n_fp - n_dup, 2))
        fp_xy = np.concatenate([
            xy[dup] + rng.normal(0, 1.0, (n_dup, 2)) * np.sign(rng.standard_normal((n_dup, 1))),
            np.stack([ex + local_fp[:, 0] * c - local_fp[:, 1] * s, ey + local_fp[:, 0] * s + local_fp[:, 1] * c], 1)])
        fp_size = np.concatenate([size[dup], np.asarray([class_sizes[n] for n in fp_names]).reshape(-1, 3)])
        fp_size = fp_size * np.exp(0.15 * rng.standard_normal(fp_size.shape))
        fp_yaw = np.concatenate([yaw[dup] + rng.normal(0, 0.3, n_dup), rng.uniform(-np.pi, np.pi, n_fp - n_dup)])
        fp_vel = np.concatenate([vel[dup], rng.normal(0, 0.3, (n_fp - n_dup, 2))]) if n_fp else np.zeros((0, 2))
        fp_score = _sigmoid(prof.fp_score_logit_mean + prof.fp_score_logit_std * rng.standard_normal(n_fp))
        names = np.concatenate([names, names[dup], np.asarray(fp_names, dtype=object)])
        xy = np.concatenate([xy, fp_xy])
        z = np.concatenate([z, fp_size[:, 2] / 2])
        size = np.concatenate([size, fp_size])
        yaw = np.concatenate([yaw, fp_yaw])
        vel = np.concatenate([vel, fp_vel])
        score = np.concatenate([score, fp_score])
    order = np.argsort(-score, kind="stable")
    order = order[score[order] >= prof.score_min][: prof.max_boxes]
    quat = yaw_to_quaternion(wrap_angle(yaw[order])).tolist()
    trans = np.column_stack([xy[order], z[order]]).tolist()
    sz, vv = size[order].tolist(), vel[order].tolist()
    sc, nm = score[order].tolist(), [str(names[q]) for q in order]
    speed = np.hypot(vel[order, 0], vel[order, 1]).tolist()
    return [{"sample_token": gt.sample_token, "translation": trans[q], "size": sz[q], "rotation": quat[q],
             "velocity": vv[q], "detection_name": nm[q], "detection_score": sc[q],
             "attribute_name": _attribute(nm[q], speed[q])} for q in range(len(order))]


def _norm(p: list[float]) -> np.ndarray:
    a = np.asarray(p, dtype=np.float64)
    return a / a.sum()


def write_detections(path: Path, results: dict[str, list[dict]]) -> None:
    """The submission file: ``meta`` + ``results`` (every sample present, possibly with an empty list)."""
    meta = {"use_camera": False, "use_lidar": True, "use_radar": False, "use_map": False, "use_external": False}
    path.parent.mkdir(parents=True, exist_ok=True)
    tmp = path.with_suffix(".json.tmp")
    with open(tmp, "w") as f:
        f.write(json.dumps({"meta": meta, "results": results}, separators=(",", ":")))
    os.replace(tmp, path)
