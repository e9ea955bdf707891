"""Apply a detector profile to the GT of any nuScenes-format dataroot (``motp-data detect``): the
same per-keyframe noise model (:func:`streammotp.world.detections.detect_frame`) and the same random
streams per (seed, scene index, profile) as ``motp-data synth``, so on a synthetic dataroot it gives
what synthesis gave.

Point counts: real tables carry ``num_lidar_pts`` per box, and the profile's detection probability and
score depend on it (occlusion). A dataroot whose every detection-class box has the same lidar and
radar counts (e.g. ``num_lidar_pts = 1`` everywhere in the real mini keyframes) carries no occlusion
information: there (``points=auto`` finds it, ``points=unknown`` forces it) the profile's
``points_unknown`` values replace the point terms.
"""

from __future__ import annotations

from dataclasses import dataclass
from pathlib import Path

import numpy as np
from omegaconf import OmegaConf

from streammotp.data.errors import DataError
from streammotp.data.tables import read_dataroot, table_path
from streammotp.nusc.geometry import quaternion_to_yaw
from streammotp.nusc.jsonfile import load_json
from streammotp.resources import conf_dir
from streammotp.world.detections import CATEGORY_TO_DETECTION, FrameGT, detect_frame
from streammotp.world.profile import DetectorProfile, load_profile_values

POINTS_MODES = ("auto", "known", "unknown")
MAX_VELOCITY_GAP_S = 1.5
"""As ``NuScenes.box_velocity``: no velocity across a gap longer than this (twice it for a centred difference)."""


def load_profile(name_or_path: str) -> DetectorProfile:
    """The ``profile`` block of ``conf/detector/<name>.yaml``, or of a YAML file given by path."""
    path = Path(name_or_path)
    if path.suffix not in (".yaml", ".yml"):
        path = conf_dir() / "detector" / f"{name_or_path}.yaml"
        if not path.exists():
            available = sorted(p.stem for p in (conf_dir() / "detector").glob("*.yaml"))
            raise ValueError(f"no detector profile {name_or_path!r} ({path} missing); available: {available}")
    elif not path.exists():
        raise ValueError(f"{path}: detector profile file not found")
    try:
        node = OmegaConf.load(path)
    except Exception as e:  # a YAML syntax error: name the file
        raise ValueError(f"{path}: not a readable YAML file ({e})") from None
    if node.get("profile") is None:
        raise ValueError(f"{path}: detector {name_or_path!r} has no 'profile' block, so it cannot make detections")
    return load_profile_values(node.profile, where=f"{path}:profile")


def fp_class_sizes() -> dict[str, np.ndarray]:
    """Sizes of false-positive boxes per detection class: the synthetic world's class sizes."""
    from streammotp.world.config import SynthConfig
    from streammotp.world.synth import detection_class_sizes

    node = OmegaConf.load(conf_dir() / "synth" / "default.yaml")
    return detection_class_sizes(SynthConfig.load(node))


@dataclass
class DatarootGT:
    """Per scene (``scene.json`` order) the frames a detector sees, and whether point counts are real."""

    scenes: list[list[FrameGT]]
    points_known: bool


def read_frames(dataroot: str | Path, version: str) -> DatarootGT:
    """Every keyframe's detection-class GT boxes (with devkit-style velocities) and ego pose."""
    root = read_dataroot(dataroot, version)  # validates the structure: scenes, keyframes, ego poses
    tp = lambda name: table_path(Path(dataroot), version, name)  # noqa: E731
    cats = {c["token"]: c["name"] for c in load_json(tp("category"), DataError, "table 'category' is missing")}
    inst_name = {i["token"]: CATEGORY_TO_DETECTION.get(cats.get(i["category_token"], ""), "")
                 for i in load_json(tp("instance"), DataError, "table 'instance' is missing")}
    anns = [a for a in load_json(tp("sample_annotation"), DataError, "table 'sample_annotation' is missing")
            if inst_name.get(a["instance_token"])]
    t_us = {tok: int(s.timestamps_us[fi]) for s in root.scenes for fi, tok in enumerate(s.sample_tokens)}
    n = len(anns)
    try:
        xyz = np.asarray([a["translation"] for a in anns], dtype=np.float64).reshape(n, 3)
        size = np.asarray([a["size"] for a in anns], dtype=np.float64).reshape(n, 3)
        yaw = quaternion_to_yaw(np.asarray([a["rotation"] for a in anns], dtype=np.float64).reshape(n, 4))
        pts = np.asarray([(a["num_lidar_pts"], a["num_radar_pts"]) for a in anns], dtype=np.int64).reshape(n, 2)
    except (TypeError, ValueError):
        raise DataError(f"{tp('sample_annotation')}: a detection-class record has a malformed translation, size, "
                        f"rotation or point count") from None
    bad = ~(np.isfinite(xyz).all(1) & np.isfinite(size).all(1) & np.isfinite(yaw))
    if bad.any():
        raise DataError(f"{tp('sample_annotation')}: record {anns[int(np.argmax(bad))]['token']!r} has a "
                        f"non-finite translation, size or rotation")
    row = {a["token"]: i for i, a in enumerate(anns)}
    vel = np.full((n, 2), np.nan)
    for i, a in enumerate(anns):
        prev, nxt = row.get(a["prev"]), row.get(a["next"])
        if prev is None and nxt is None:
            continue
        first, last = (i if prev is None else prev), (i if nxt is None else nxt)
        dt = 1e-6 * (t_us[anns[last]["sample_token"]] - t_us[anns[first]["sample_token"]])
        limit = MAX_VELOCITY_GAP_S * (2 if prev is not None and nxt is not None else 1)
        if 0 < dt <= limit:
            vel[i] = (xyz[last, :2] - xyz[first, :2]) / dt
    points_known = len({tuple(p) for p in pts.tolist()}) > 1
    per_sample: dict[str, list[int]] = {}
    for i, a in enumerate(anns):
        per_sample.setdefault(a["sample_token"], []).append(i)
    scenes = []
    for s in root.scenes:
        frames = []
        for fi, tok in enumerate(s.sample_tokens):
            k = np.asarray(per_sample.get(tok, []), dtype=np.int64)
            frames.append(FrameGT(sample_token=tok, ego=(float(s.ego[fi, 0]), float(s.ego[fi, 1]), float(s.ego[fi, 2])),
                                  names=np.asarray([inst_name[anns[j]["instance_token"]] for j in k], dtype=object),
                                  xy=xyz[k, :2], z=xyz[k, 2], size=size[k], yaw=yaw[k], vel=vel[k],
                                  num_lidar=pts[k, 0], num_radar=pts[k, 1]))
        scenes.append(frames)
    return DatarootGT(scenes=scenes, points_known=points_known)


def resolve_points(mode: str, gt: DatarootGT) -> bool:
    """Whether the point counts are used: ``auto`` trusts them unless they are one constant."""
    if mode not in POINTS_MODES:
        raise ValueError(f"points must be one of {POINTS_MODES}, got {mode!r}")
    return gt.points_known if mode == "auto" else mode == "known"


def detect_dataroot(gt: DatarootGT, profile_name: str, profile: DetectorProfile, seed: int, points_known: bool,
                    class_sizes: dict[str, np.ndarray] | None = None,
                    only_samples: set[str] | None = None) -> dict[str, list[dict]]:
    """``{sample_token: [box, ...]}`` for every keyframe (of the scenes holding one of ``only_samples``,
    when given); scene i draws from the stream ``motp-data synth`` gives scene i for this profile."""
    from streammotp.world.synth import scene_rng

    sizes = class_sizes if class_sizes is not None else fp_class_sizes()
    out: dict[str, list[dict]] = {}
    for i, frames in enumerate(gt.scenes):
        if only_samples is not None and not any(f.sample_token in only_samples for f in frames):
            continue
        rng = scene_rng(seed, i, f"detector/{profile_name}")
        for f in frames:
            if not points_known:
                f = FrameGT(f.sample_token, f.ego, f.names, f.xy, f.z, f.size, f.yaw, f.vel)
            out[f.sample_token] = detect_frame(profile, f, sizes, rng)
    return out
