"""Reader of a nuScenes-format dataroot (real v1.0-* or synthetic), parsing the JSON tables directly.

The devkit's ``NuScenes`` class is slow to construct and adds joins at load time (``sample['anns']``,
``sample['data']``, ``sample_annotation['category_name']``, ...). This reader rebuilds the joins it
needs by following tokens (never table order), validates what it touches, and keeps per scene only
what the frame builder needs: keyframes in temporal order, the LIDAR_TOP ego pose of each, and the
GT boxes of the 7 tracking classes. Every problem raises :class:`DataError` naming the file, field
or token. GT velocity is not read (it is not a table field).
"""

from __future__ import annotations

from collections import Counter
from dataclasses import dataclass, field
from pathlib import Path

import numpy as np

from streammotp.nusc.classes import TRACKING_CLASSES, category_to_tracking_name
from streammotp.nusc.geometry import quaternion_to_yaw
from streammotp.nusc.tables import FIELDS, Annotations, check_annotations, index_records, read_table, vectors

from .errors import DataError

DEVKIT_TABLES: tuple[str, ...] = (
    "category", "attribute", "visibility", "instance", "sensor", "calibrated_sensor", "ego_pose",
    "log", "scene", "sample", "sample_data", "sample_annotation", "map",
)
"""The 13 tables ``NuScenes(version, dataroot)`` loads; all must exist for a dataroot to be valid."""

EGO_CHANNEL = "LIDAR_TOP"
"""Evaluation distances are measured from the ego pose of the LIDAR_TOP keyframe (devkit convention)."""

@dataclass
class SceneGT:
    """One scene as the frame builder needs it. ``T`` keyframes, ``I`` tracked instances, ``A`` boxes."""

    name: str
    token: str
    sample_tokens: list[str]
    timestamps_us: np.ndarray  # int64 [T]
    ego: np.ndarray  # float64 [T, 3]: x, y, yaw of the LIDAR_TOP keyframe's ego pose
    instance_tokens: list[str]  # [I], ordered by (first keyframe, token): independent of table order
    instance_cls: np.ndarray  # int64 [I], tracking class index
    ann_frame: np.ndarray  # int64 [A]
    ann_inst: np.ndarray  # int64 [A], index into instance_tokens
    ann_xyz: np.ndarray  # float64 [A, 3]
    ann_wlh: np.ndarray  # float32 [A, 3]
    ann_yaw: np.ndarray  # float64 [A]
    ann_pts: np.ndarray  # int64 [A], num_lidar_pts + num_radar_pts
    ann_tokens: list[str] = field(default_factory=list)  # [A]

    @property
    def num_frames(self) -> int:
        return len(self.sample_tokens)


@dataclass
class Dataroot:
    """Every scene of ``<dataroot>/<version>``, plus counts for ``motp-data info``."""

    path: Path
    version: str
    scenes: list[SceneGT]
    annotations_per_class: dict[str, int]  # tracking class -> count over all scenes
    other_annotations: int  # annotations whose category maps to no tracking class

    def scene_by_name(self) -> dict[str, int]:
        return {s.name: i for i, s in enumerate(self.scenes)}

    def sample_index(self) -> dict[str, tuple[int, int]]:
        """sample token -> (scene index, keyframe index)."""
        return {tok: (si, fi) for si, s in enumerate(self.scenes) for fi, tok in enumerate(s.sample_tokens)}


def table_path(dataroot: Path, version: str, name: str) -> Path:
    return Path(dataroot) / version / f"{name}.json"


def check_tables_exist(dataroot: Path, version: str) -> None:
    folder = Path(dataroot) / version
    if not folder.is_dir():
        raise DataError(f"{folder}: no such table folder (dataroot={dataroot}, version={version!r})")
    for name in DEVKIT_TABLES:
        path = table_path(dataroot, version, name)
        if not path.is_file():
            raise DataError(f"{path}: table {name!r} is missing (nuscenes-devkit needs all 13 tables)")


def read_dataroot(dataroot: str | Path, version: str) -> Dataroot:
    """Read and validate ``<dataroot>/<version>/*.json``; scenes in ``scene.json`` order."""
    root = Path(dataroot)
    check_tables_exist(root, version)
    tp = lambda name: table_path(root, version, name)  # noqa: E731
    idx = {name: index_records(tp(name), name, read_table(tp(name), name, DataError), DataError) for name in FIELDS}

    channel_of_cs = {}
    for tok, cs in idx["calibrated_sensor"].items():
        sensor = idx["sensor"].get(cs["sensor_token"])
        if sensor is None:
            raise DataError(f"{tp('calibrated_sensor')}: record {tok!r} field 'sensor_token' "
                            f"points to unknown sensor {cs['sensor_token']!r}")
        channel_of_cs[tok] = sensor["channel"]

    ego_of_sample: dict[str, str] = {}
    for tok, sd in idx["sample_data"].items():
        if not sd["is_key_frame"]:
            continue
        ch = channel_of_cs.get(sd["calibrated_sensor_token"])
        if ch is None:
            raise DataError(f"{tp('sample_data')}: record {tok!r} field 'calibrated_sensor_token' points to "
                            f"unknown calibrated_sensor {sd['calibrated_sensor_token']!r}")
        if ch != EGO_CHANNEL:
            continue
        if sd["ego_pose_token"] not in idx["ego_pose"]:
            raise DataError(f"{tp('sample_data')}: record {tok!r} field 'ego_pose_token' points to unknown "
                            f"ego_pose {sd['ego_pose_token']!r}")
        ego_of_sample[sd["sample_token"]] = sd["ego_pose_token"]

    scenes: list[SceneGT] = []
    where: dict[str, tuple[int, int]] = {}
    for scene in idx["scene"].values():
        tokens = _follow_scene(tp, scene, idx["sample"])
        ts = np.array([idx["sample"][t]["timestamp"] for t in tokens], dtype=np.int64)
        if np.any(np.diff(ts) <= 0):
            bad = tokens[int(np.argmax(np.diff(ts) <= 0)) + 1]
            raise DataError(f"{tp('sample')}: scene {scene['name']!r}: timestamp of sample {bad!r} "
                            f"does not increase along the 'next' chain")
        ego = np.zeros((len(tokens), 3))
        for fi, t in enumerate(tokens):
            if t not in ego_of_sample:
                raise DataError(f"{tp('sample_data')}: sample {t!r} (scene {scene['name']!r}) has no "
                                f"{EGO_CHANNEL} keyframe sample_data, so no ego pose")
            where[t] = (len(scenes), fi)
        poses = [idx["ego_pose"][ego_of_sample[t]] for t in tokens]
        ego[:, :2] = vectors(tp("ego_pose"), poses, "translation", 3, DataError)[:, :2]
        ego[:, 2] = quaternion_to_yaw(vectors(tp("ego_pose"), poses, "rotation", 4, DataError))
        scenes.append(SceneGT(
            name=scene["name"], token=scene["token"], sample_tokens=tokens, timestamps_us=ts, ego=ego,
            instance_tokens=[], instance_cls=np.zeros(0, np.int64), ann_frame=np.zeros(0, np.int64),
            ann_inst=np.zeros(0, np.int64), ann_xyz=np.zeros((0, 3)), ann_wlh=np.zeros((0, 3), np.float32),
            ann_yaw=np.zeros(0), ann_pts=np.zeros(0, np.int64),
        ))

    cls_of_instance: dict[str, int | None] = {}
    for tok, inst in idx["instance"].items():
        cat = idx["category"].get(inst["category_token"])
        if cat is None:
            raise DataError(f"{tp('instance')}: record {tok!r} field 'category_token' points to unknown "
                            f"category {inst['category_token']!r}")
        name = category_to_tracking_name(cat["name"])
        cls_of_instance[tok] = None if name is None else TRACKING_CLASSES.index(name)

    anns = idx["sample_annotation"]
    cols = check_annotations(tp("sample_annotation"), anns, idx["sample"], cls_of_instance, DataError)
    per_scene: list[list[int]] = [[] for _ in scenes]
    counts: Counter[int] = Counter()
    other = 0
    for row, (tok, ann) in enumerate(anns.items()):
        loc = where.get(ann["sample_token"])
        if loc is None:
            raise DataError(f"{tp('sample_annotation')}: record {tok!r} field 'sample_token' points to "
                            f"{ann['sample_token']!r}, which is no keyframe of any scene in {tp('scene')}")
        cls = cls_of_instance[ann["instance_token"]]
        if cls is None:
            other += 1
            continue
        counts[cls] += 1
        per_scene[loc[0]].append(row)

    records = list(anns.values())
    for si, scene in enumerate(scenes):
        rows = np.asarray(per_scene[si], dtype=np.int64)
        _fill_annotations(tp("sample_annotation"), scene, [records[i] for i in rows.tolist()], rows, cols, where,
                          cls_of_instance)

    return Dataroot(
        path=root, version=version, scenes=scenes,
        annotations_per_class={c: counts.get(i, 0) for i, c in enumerate(TRACKING_CLASSES)},
        other_annotations=other,
    )


def _follow_scene(tp, scene: dict, samples: dict[str, dict]) -> list[str]:
    """The scene's keyframe tokens in temporal order, following first_sample_token and 'next'."""
    name = scene["name"]
    tokens: list[str] = []
    seen: set[str] = set()
    tok, prev = scene["first_sample_token"], ""
    if not tok:
        raise DataError(f"{tp('scene')}: scene {name!r} (token {scene['token']!r}) has an empty first_sample_token")
    while tok:
        rec = samples.get(tok)
        if rec is None:
            origin = f"'next' of sample {prev!r}" if prev else "its first_sample_token"
            raise DataError(f"{tp('sample')}: scene {name!r}: {origin} points to unknown sample {tok!r}")
        if tok in seen:
            raise DataError(f"{tp('sample')}: scene {name!r}: the 'next' chain loops at sample {tok!r}")
        if rec["scene_token"] != scene["token"]:
            raise DataError(f"{tp('sample')}: sample {tok!r} is in the chain of scene {name!r} but its "
                            f"scene_token is {rec['scene_token']!r}")
        if rec["prev"] != prev:
            raise DataError(f"{tp('sample')}: sample {tok!r} field 'prev' is {rec['prev']!r}, expected {prev!r}")
        seen.add(tok)
        tokens.append(tok)
        prev, tok = tok, rec["next"]
    if tokens[-1] != scene["last_sample_token"]:
        raise DataError(f"{tp('scene')}: scene {name!r}: last_sample_token {scene['last_sample_token']!r} is "
                        f"not the end of its 'next' chain ({tokens[-1]!r})")
    if len(tokens) != scene["nbr_samples"]:
        raise DataError(f"{tp('scene')}: scene {name!r}: nbr_samples is {scene['nbr_samples']} but its "
                        f"'next' chain has {len(tokens)} samples")
    if len(tokens) < 2:
        raise DataError(f"{tp('scene')}: scene {name!r} (token {scene['token']!r}) has {len(tokens)} keyframe; "
                        f"tracking and prediction need at least 2")
    return tokens


def _fill_annotations(path: Path, scene: SceneGT, anns: list[dict], rows: np.ndarray, cols: Annotations, where,
                      cls_of_instance) -> None:
    """The scene's annotations ``anns`` (checked: their fields are ``cols[rows]``) ordered by (frame, instance)."""
    frames = np.array([where[a["sample_token"]][1] for a in anns], dtype=np.int64)
    first: dict[str, int] = {}
    for a, f in zip(anns, frames):
        t = a["instance_token"]
        first[t] = min(first.get(t, f), f)
    inst_tokens = sorted(first, key=lambda t: (first[t], t))
    local = {t: i for i, t in enumerate(inst_tokens)}
    inst = np.array([local[a["instance_token"]] for a in anns], dtype=np.int64)
    if len(anns):
        key = inst * scene.num_frames + frames
        uniq, counts = np.unique(key, return_counts=True)
        if np.any(counts > 1):
            dup = int(uniq[np.argmax(counts > 1)])
            raise DataError(f"{path}: instance {inst_tokens[dup // scene.num_frames]!r} is annotated twice in "
                            f"sample {scene.sample_tokens[dup % scene.num_frames]!r}")
    order = np.lexsort((inst, frames))
    rows = rows[order]
    scene.ann_frame, scene.ann_inst = frames[order], inst[order]
    scene.instance_tokens = inst_tokens
    scene.instance_cls = np.array([cls_of_instance[t] for t in inst_tokens], dtype=np.int64)
    scene.ann_xyz = cols.xyz[rows].reshape(-1, 3)
    scene.ann_wlh = cols.wlh[rows].reshape(-1, 3).astype(np.float32)
    scene.ann_yaw = quaternion_to_yaw(cols.rotation[rows].reshape(-1, 4))
    scene.ann_pts = cols.points[rows]
    scene.ann_tokens = [anns[i]["token"] for i in order.tolist()]
