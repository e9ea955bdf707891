"""Reader of a detection-results JSON in the nuScenes detection submission format.

``{"meta": {...}, "results": {sample_token: [box, ...]}}``, a box having ``translation`` (3),
``size`` (3, w l h), ``rotation`` (4, w x y z), ``velocity`` (2), ``detection_name`` and
``detection_score``. Tracking-format boxes (``tracking_name`` / ``tracking_score``) are accepted too.

Policy (every drop is counted in :class:`DetectionCounters`, which ``index.json`` records):
- an unknown sample token, a class outside the 10 detection classes, a missing field or a field of
  the wrong length is an error naming the entry (``results[<token>][<i>]``);
- ``barrier``, ``traffic_cone`` and ``construction_vehicle`` boxes are dropped (``non_tracking``);
- boxes with a non-finite translation, size, rotation or score are dropped (``non_finite``);
  a non-finite velocity is set to 0 and counted (``non_finite_velocity``), as the devkit accepts NaN velocity;
- boxes below ``min_score`` are dropped (``below_min_score``);
- a sample absent from ``results`` (or with an empty list) is an empty frame (``empty_samples``).
"""

from __future__ import annotations

import hashlib
import json
import math
from dataclasses import asdict, dataclass
from pathlib import Path
from typing import Any

import numpy as np

from streammotp.nusc.classes import DETECTION_CLASSES, NON_TRACKING_DETECTION_CLASSES, TRACKING_CLASSES
from streammotp.nusc.geometry import quaternion_to_yaw

from .errors import DataError


@dataclass
class DetectionCounters:
    boxes: int = 0  # boxes in the file
    kept: int = 0
    non_tracking: int = 0
    non_finite: int = 0
    non_finite_velocity: int = 0
    below_min_score: int = 0
    empty_samples: int = 0  # samples of the dataroot with no kept box

    def as_dict(self) -> dict[str, int]:
        return asdict(self)


@dataclass
class FrameDetections:
    """Kept boxes of one sample, sorted by descending score. ``n`` boxes."""

    xyz: np.ndarray  # float64 [n, 3]
    wlh: np.ndarray  # float32 [n, 3]
    yaw: np.ndarray  # float64 [n]
    vel: np.ndarray  # float32 [n, 2]
    cls: np.ndarray  # int64 [n], tracking class index
    score: np.ndarray  # float32 [n]

    def __len__(self) -> int:
        return len(self.score)

    @staticmethod
    def empty() -> FrameDetections:
        return FrameDetections(np.zeros((0, 3)), np.zeros((0, 3), np.float32), np.zeros(0),
                               np.zeros((0, 2), np.float32), np.zeros(0, np.int64), np.zeros(0, np.float32))


def file_sha256(path: str | Path) -> str:
    h = hashlib.sha256()
    with open(path, "rb") as f:
        for chunk in iter(lambda: f.read(1 << 22), b""):
            h.update(chunk)
    return h.hexdigest()


def _numbers(path: Path, where: str, box: dict, key: str, n: int) -> list[float]:
    if key not in box:
        raise DataError(f"{path}: {where} is missing field {key!r}")
    v = box[key]
    if not isinstance(v, (list, tuple)) or len(v) != n:
        raise DataError(f"{path}: {where} field {key!r} must be a list of {n} numbers, got {v!r}")
    try:
        return [float(x) for x in v]
    except (TypeError, ValueError):
        raise DataError(f"{path}: {where} field {key!r} must be a list of {n} numbers, got {v!r}") from None


def read_detections(
    path: str | Path, sample_tokens: list[str], min_score: float | None = None
) -> tuple[dict[str, FrameDetections], DetectionCounters]:
    """Parse and validate; returns sample token -> kept boxes (every token of ``sample_tokens``)."""
    path = Path(path)
    try:
        with open(path, encoding="utf-8") as f:
            data = json.load(f)
    except FileNotFoundError:
        raise DataError(f"{path}: detection file not found") from None
    except json.JSONDecodeError as e:
        raise DataError(f"{path}: not valid JSON ({e})") from None
    if not isinstance(data, dict) or not isinstance(data.get("results"), dict):
        raise DataError(f"{path}: expected an object with a 'results' object (nuScenes submission format)")
    known = set(sample_tokens)
    counters = DetectionCounters()
    out: dict[str, FrameDetections] = {}
    for token, boxes in data["results"].items():
        if token not in known:
            raise DataError(f"{path}: results[{token!r}]: unknown sample token (not a keyframe of the dataroot)")
        if not isinstance(boxes, list):
            raise DataError(f"{path}: results[{token!r}] must be a list of boxes")
        rows: list[tuple] = []
        for i, box in enumerate(boxes):
            where = f"results[{token!r}][{i}]"
            if not isinstance(box, dict):
                raise DataError(f"{path}: {where} is not an object")
            counters.boxes += 1
            if box.get("sample_token", token) != token:
                raise DataError(f"{path}: {where} field 'sample_token' is {box['sample_token']!r}, "
                                f"not the results key {token!r}")
            name_key = "detection_name" if "detection_name" in box else "tracking_name"
            score_key = "detection_score" if "detection_score" in box else "tracking_score"
            if name_key not in box:
                raise DataError(f"{path}: {where} is missing field 'detection_name'")
            name = box[name_key]
            if name not in DETECTION_CLASSES:
                raise DataError(f"{path}: {where} field {name_key!r}: unknown class {name!r}; "
                                f"expected one of the 10 detection classes {DETECTION_CLASSES}")
            t = _numbers(path, where, box, "translation", 3)
            s = _numbers(path, where, box, "size", 3)
            r = _numbers(path, where, box, "rotation", 4)
            v = _numbers(path, where, box, "velocity", 2)
            if score_key not in box:
                raise DataError(f"{path}: {where} is missing field 'detection_score'")
            try:
                score = float(box[score_key])
            except (TypeError, ValueError):
                raise DataError(f"{path}: {where} field {score_key!r} is not a number: {box[score_key]!r}") from None
            if name in NON_TRACKING_DETECTION_CLASSES:
                counters.non_tracking += 1
                continue
            if not all(math.isfinite(x) for x in (*t, *s, *r, score)):
                counters.non_finite += 1
                continue
            if not all(math.isfinite(x) for x in v):
                counters.non_finite_velocity += 1
                v = [0.0, 0.0]
            if min_score is not None and score < min_score:
                counters.below_min_score += 1
                continue
            rows.append((t, s, r, v, TRACKING_CLASSES.index(name), score))
        if rows:
            out[token] = _frame(rows)
    for token in sample_tokens:
        if token not in out:
            counters.empty_samples += 1
            out[token] = FrameDetections.empty()
    counters.kept = sum(len(d) for d in out.values())
    return out, counters


def _frame(rows: list[tuple[Any, ...]]) -> FrameDetections:
    t, s, r, v, c, sc = zip(*rows)
    score = np.asarray(sc, dtype=np.float32)
    order = np.argsort(-score, kind="stable")
    return FrameDetections(
        xyz=np.asarray(t, dtype=np.float64)[order],
        wlh=np.asarray(s, dtype=np.float32)[order],
        yaw=quaternion_to_yaw(np.asarray(r, dtype=np.float64))[order],
        vel=np.asarray(v, dtype=np.float32)[order],
        cls=np.asarray(c, dtype=np.int64)[order],
        score=score[order],
    )
