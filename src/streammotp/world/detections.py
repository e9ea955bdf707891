"""Synthetic detectors: turn the GT boxes of a scene into a detection-results JSON in the nuScenes
detection submission format, with a noise model per profile (``conf/detector/<name>.yaml``, key
``profile``).

Noise model, per GT box inside the detection area: it is detected with probability
``recall_max * class_recall * range term * point term`` (misses at range and under occlusion); its
centre is perturbed with a standard deviation growing with range (plus moderate misplacements and
outliers growing with range), its size multiplicatively, its yaw by Gaussian noise (plus outliers
growing with range) and sometimes by pi (a flipped heading, more often at range; for some classes,
e.g. standing pedestrians, sometimes any heading), its velocity by absolute + relative noise, and its
class is sometimes confused with a similar one. Scores are sigmoids of a logit with a per-class level
and spread that falls with range and rises with lidar points. False positives, all with their own
score distributions: *siblings* (a box of another class on a detected object, as multi-head
detectors emit), *duplicates* (a second box of the same class on it), near misses around objects
and clutter. Boxes below ``score_min`` are not written (the real reference files are cut at 0.1).
``perfect: true`` (the ``gt`` profile) copies every visible GT box exactly, with score 1 and the
devkit-style GT velocity.
"""

from __future__ import annotations

from dataclasses import dataclass
from pathlib import Path

import numpy as np

from streammotp.atomic import write_json_atomic
from streammotp.nusc.classes import DETECTION_CLASSES
from streammotp.nusc.geometry import wrap_angle, yaw_to_quaternion
from streammotp.world.profile import DetectorProfile, ExtraBoxes, TPScore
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
_DETECTION_INDEX = {c: i for i, c in enumerate(DETECTION_CLASSES)}
_VEHICLE = frozenset({"car", "truck", "bus", "trailer", "construction_vehicle"})
_CYCLE = frozenset({"motorcycle", "bicycle"})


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
    idx = idx_all = np.nonzero(cand)[0]
    dist = np.linalg.norm(rel[idx], axis=1)
    vel = np.nan_to_num(gt.vel[idx], nan=0.0)
    names = np.asarray(gt.names[idx], dtype=object)
    xy, yaw, size, z = gt.xy[idx].copy(), gt.yaw[idx].copy(), gt.size[idx].copy(), gt.z[idx].copy()
    lidar = gt.num_lidar[idx] if known else None
    if prof.perfect:
        score = np.ones(len(idx))
    else:
        cls_r = np.asarray([prof.class_recall.get(n, 1.0) for n in names])
        r50 = np.asarray([prof.class_recall_range_m.get(n, prof.recall_range_m) for n in names])
        p = prof.recall_max * cls_r * _sigmoid((r50 - dist) / prof.recall_range_scale_m)
        if known:
            seen = 1.0 - np.exp(-np.log(2.0) * lidar / prof.min_points_half)
        else:
            seen = prof.points_unknown.visible(dist)
        p *= seen
        siblings = _extra_boxes(prof.siblings, names, xy, yaw, vel, seen, class_sizes, rng)
        keep = rng.random(len(idx)) < p
        idx, dist, vel, names = idx[keep], dist[keep], vel[keep], names[keep]
        xy, yaw, size, z = xy[keep], yaw[keep], size[keep], z[keep]
        n = len(idx)
        std = prof.pos_std_m + prof.pos_std_per_m * dist
        outlier = rng.random(n) < prof.pos_outlier_prob + prof.pos_outlier_prob_per_m * dist  # < 0: none
        std = np.where(outlier, np.hypot(std, prof.pos_outlier_std_m), std)
        if prof.pos_tail_prob > 0:
            std = np.where(rng.random(n) < prof.pos_tail_prob, np.hypot(std, prof.pos_tail_std_m), std)
        std = std * np.asarray([prof.class_pos_std_scale.get(c, 1.0) for c in names])
        true_xy, true_yaw, true_names = xy, yaw, names.copy()
        xy = xy + std[:, None] * rng.standard_normal((n, 2))
        z = z + 0.5 * std * rng.standard_normal(n)
        size = size * np.exp(prof.size_std_frac * rng.standard_normal((n, 3)))
        ped = names == "pedestrian"
        ystd = np.where(ped, prof.pedestrian_yaw_std_rad, prof.yaw_std_rad + prof.yaw_std_per_m * dist)
        yaw = yaw + ystd * rng.standard_normal(n)
        if prof.pedestrian_yaw_laplace_rad > 0:
            yaw = np.where(ped, yaw + rng.laplace(0.0, prof.pedestrian_yaw_laplace_rad, n), yaw)
        flip = (prof.yaw_flip_prob + prof.yaw_flip_prob_per_m * dist) * np.asarray(
            [prof.class_yaw_flip_scale.get(c, 1.0) for c in names])
        yaw = yaw + np.pi * (rng.random(n) < flip)
        if prof.yaw_outlier_prob_per_m > 0:
            off = (rng.random(n) < prof.yaw_outlier_prob_per_m * dist) & ~ped
            yaw = yaw + np.where(off, prof.yaw_outlier_std_rad * rng.standard_normal(n), 0.0)
        if prof.class_yaw_uniform_prob:
            lost = rng.random(n) < np.asarray([prof.class_yaw_uniform_prob.get(c, 0.0) for c in names])
            yaw = np.where(lost, rng.uniform(-np.pi, np.pi, n), yaw)
        vel = vel * (1 + prof.vel_std_frac * rng.standard_normal((n, 2))) + prof.vel_std * rng.standard_normal((n, 2))
        conf = rng.random(n) < prof.class_confusion_prob
        for q in np.nonzero(conf)[0]:
            alts = _CONFUSION[names[q]]
            names[q] = alts[int(rng.integers(len(alts)))]
        if known:
            points = prof.score_points_gain * (np.log1p(lidar[keep]) - np.log1p(prof.score_points_ref))
        elif prof.points_unknown.hidden_frac:
            hidden = rng.random(n) < np.asarray([prof.points_unknown.hidden_frac.get(c, 0.0) for c in true_names])
            points = prof.points_unknown.hidden_logit_shift * hidden
        else:
            points = np.zeros(n)
        base = TPScore(prof.score_logit_mean, prof.score_logit_per_m, prof.score_logit_std)
        sm = [prof.class_score.get(c, base) for c in true_names]
        logit = (np.asarray([m.logit_mean for m in sm]) - np.asarray([m.logit_per_m for m in sm]) * dist
                 + points - 1.0 * conf
                 + np.asarray([m.logit_std for m in sm]) * rng.standard_normal(n))
        score = _sigmoid(logit)
        duplicates = _extra_boxes(prof.duplicates, true_names, true_xy, true_yaw, vel, np.ones(n), class_sizes, rng)
        extra = [siblings, duplicates]
        # near misses around detected objects and clutter
        n_fp = int(rng.poisson(prof.fp_per_sample))
        n_dup = min(int(rng.binomial(n_fp, prof.fp_duplicate_frac)), len(idx))
        fp_names = list(rng.choice(list(prof.fp_classes), size=n_fp - n_dup,
                                   p=_norm(list(prof.fp_classes.values()))))
        dup = rng.choice(len(idx), size=n_dup, replace=False) if n_dup else np.zeros(0, np.int64)
        clear = local[idx_all] if prof.fp_clear_m > 0 else np.zeros((0, 2))
        local_fp = _clutter_positions(n_fp - n_dup, prof.range_m, prof.fp_range_m, clear, prof.fp_clear_m, rng)
        fp_xy = np.concatenate([
            xy[dup] + rng.normal(0, 1.0, (n_dup, 2)) * np.sign(rng.standard_normal((n_dup, 1))),
            np.stack([ex + local_fp[:, 0] * c - local_fp[:, 1] * s, ey + local_fp[:, 0] * s + local_fp[:, 1] * c], 1)])
        fp_size = np.concatenate([size[dup], np.asarray([class_sizes[n] for n in fp_names]).reshape(-1, 3)])
        fp_size = fp_size * np.exp(0.15 * rng.standard_normal(fp_size.shape))
        fp_yaw = np.concatenate([yaw[dup] + rng.normal(0, 0.3, n_dup), rng.uniform(-np.pi, np.pi, n_fp - n_dup)])
        fp_vel = np.concatenate([vel[dup], rng.normal(0, 0.3, (n_fp - n_dup, 2))]) if n_fp else np.zeros((0, 2))
        fp_score = _sigmoid(prof.fp_score_logit_mean + prof.fp_score_logit_std * rng.standard_normal(n_fp))
        if prof.fp_score_high_frac > 0:
            high = rng.random(n_fp) < prof.fp_score_high_frac
            fp_score = np.where(high, _sigmoid(prof.fp_score_high_logit_mean
                                               + prof.fp_score_high_logit_std * rng.standard_normal(n_fp)), fp_score)
        extra.append((np.concatenate([names[dup], np.asarray(fp_names, dtype=object)]), fp_xy, fp_size[:, 2] / 2,
                      fp_size, fp_yaw, fp_vel, fp_score))
        parts = [(names, xy, z, size, yaw, vel, score), *extra]
        names, xy, z, size, yaw, vel, score = (np.concatenate([p[k] for p in parts]) for k in range(7))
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


def _extra_boxes(extra: ExtraBoxes, names: np.ndarray, xy: np.ndarray, yaw: np.ndarray, vel: np.ndarray,
                 seen: np.ndarray, class_sizes: dict[str, np.ndarray], rng: np.random.Generator) -> tuple:
    """Siblings or duplicates of the objects ``names`` at true positions ``xy``; each object's
    rates are scaled by how well it is seen (``seen``, the occlusion term)."""
    obj, cls = [], []
    rows = extra.table[np.asarray([_DETECTION_INDEX[c] for c in names], dtype=np.int64)] * np.asarray(seen)[:, None]
    for k, d in enumerate(DETECTION_CLASSES):
        rate = rows[:, k]
        if rate.any():
            whole = np.floor(rate)
            hit = np.repeat(np.arange(len(names)), (whole + (rng.random(len(names)) < rate - whole)).astype(np.int64))
            obj.append(hit)
            cls += [d] * len(hit)
    obj = np.concatenate(obj) if obj else np.zeros(0, np.int64)
    m = len(obj)
    r = rng.uniform(extra.offset_m[0], extra.offset_m[1], m)
    a = rng.uniform(-np.pi, np.pi, m)
    out_xy = xy[obj] + np.stack([r * np.cos(a), r * np.sin(a)], axis=1)
    size = np.asarray([class_sizes[d] for d in cls]).reshape(m, 3) * np.exp(0.1 * rng.standard_normal((m, 3)))
    score = _sigmoid(extra.score_logit_mean + extra.score_logit_std * rng.standard_normal(m))
    return (np.asarray(cls, dtype=object), out_xy, size[:, 2] / 2, size, yaw[obj] + rng.normal(0, 0.2, m),
            vel[obj], score)


def _clutter_positions(n: int, half_width_m: float, max_range_m: float, objects: np.ndarray, clear_m: float,
                       rng: np.random.Generator) -> np.ndarray:
    """``n`` ego-frame points uniform in the square of half width ``half_width_m``, within ``max_range_m``
    of the ego and at least ``clear_m`` from every point of ``objects`` [k, 2]."""
    out = np.zeros((0, 2))
    while len(out) < n:
        p = rng.uniform(-half_width_m, half_width_m, size=(n, 2))
        ok = np.hypot(p[:, 0], p[:, 1]) < max_range_m
        if len(objects):
            gap = np.hypot(p[:, None, 0] - objects[None, :, 0], p[:, None, 1] - objects[None, :, 1])
            ok &= gap.min(axis=1) >= clear_m
        out = np.concatenate([out, p[ok]])
    return out[:n]


def _norm(p: list[float]) -> np.ndarray:
    a = np.asarray(p, dtype=np.float64)
    return a / a.sum()


def write_detections(path: Path, results: dict[str, list[dict]]) -> None:
    """The submission file: ``meta`` + ``results`` (every sample present, possibly with an empty list)."""
    meta = {"use_camera": False, "use_lidar": True, "use_radar": False, "use_map": False, "use_external": False}
    path.parent.mkdir(parents=True, exist_ok=True)
    write_json_atomic(path, {"meta": meta, "results": results}, fsync=False, separators=(",", ":"))
