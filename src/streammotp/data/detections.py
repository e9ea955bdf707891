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
- a file in which no kept box has a finite, non-zero velocity has no velocities
  (``DetectionCounters.velocity_known``; frames then carry ``vel_known = False``);
- a sample absent from ``results`` (or with an empty list) is an empty frame (``empty_samples``).
"""

from __future__ import annotations

import hashlib
from dataclasses import asdict, dataclass
from pathlib import Path
from typing import Any

import numpy as np

from streammotp.nusc.classes import DETECTION_CLASSES, NON_TRACKING_DETECTION_CLASSES, TRACKING_CLASSES
from streammotp.nusc.geometry import quaternion_to_yaw
from streammotp.nusc.jsonfile import load_json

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
    with_velocity: int = 0  # kept boxes whose velocity is finite and not [0, 0]

    def as_dict(self) -> dict[str, int]:
        return asdict(self)

    @property
    def velocity_known(self) -> bool:
        """Whether the file has velocities at all: one where every box says [0, 0] (or NaN) is a
        detector without them (e.g. the real files in ../shared), not a scene of parked cars."""
        return self.with_velocity > 0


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
    """Parse and validate; returns sample token -> kept boxes (every token of ``sample_tokens``).

    Boxes are gathered into flat arrays and validated vectorized; on any malformed entry the slow
    per-box check runs to name it."""
    path = Path(path)
    data = load_json(path, DataError, "detection file not found")
    if not isinstance(data, dict) or not isinstance(data.get("results"), dict):
        raise DataError(f"{path}: expected an object with a 'results' object (nuScenes submission format)")
    results = data["results"]
    known = {t: i for i, t in enumerate(sample_tokens)}
    for token, boxes in results.items():
        if token not in known:
            raise DataError(f"{path}: results[{token!r}]: unknown sample token (not a keyframe of the dataroot)")
        if not isinstance(boxes, list):
            raise DataError(f"{path}: results[{token!r}] must be a list of boxes")
    try:
        arrays = _gather(results, known)
    except (KeyError, TypeError, ValueError, AttributeError):
        for token, boxes in results.items():
            for i, box in enumerate(boxes):
                _check_box(path, f"results[{token!r}][{i}]", token, box)
        raise
    sample, names, t, s, r, v, score = arrays
    bad_name = ~np.isin(names, DETECTION_CLASSES) | (sample < 0)
    if bad_name.any():  # an unknown class or a sample_token field that disagrees with its key
        for token, boxes in results.items():
            for i, box in enumerate(boxes):
                _check_box(path, f"results[{token!r}][{i}]", token, box)
    counters = DetectionCounters(boxes=len(names))
    non_tracking = np.isin(names, sorted(NON_TRACKING_DETECTION_CLASSES))
    finite = np.isfinite(t).all(1) & np.isfinite(s).all(1) & np.isfinite(r).all(1) & np.isfinite(score)
    vel_ok = np.isfinite(v).all(1)
    counters.non_tracking = int(non_tracking.sum())
    counters.non_finite = int((~non_tracking & ~finite).sum())
    keep = ~non_tracking & finite
    counters.non_finite_velocity = int((keep & ~vel_ok).sum())
    v = np.where(vel_ok[:, None], v, 0.0)
    if min_score is not None:
        low = keep & (score < min_score)
        counters.below_min_score = int(low.sum())
        keep &= ~low
    idx = np.flatnonzero(keep)
    cls_of = {c: i for i, c in enumerate(TRACKING_CLASSES)}
    cls = np.array([cls_of[n] for n in names[idx]], dtype=np.int64)
    sample, t, s, r, v, score = sample[idx], t[idx], s[idx], r[idx], v[idx], score[idx].astype(np.float32)
    order = np.lexsort((-score, sample))  # by sample, then descending score (stable for ties)
    sample, t, s, r, v, score, cls = (a[order] for a in (sample, t, s, r, v, score, cls))
    yaw = quaternion_to_yaw(r)
    bounds = np.searchsorted(sample, np.arange(len(sample_tokens) + 1))
    out: dict[str, FrameDetections] = {}
    for i, token in enumerate(sample_tokens):
        a, b = bounds[i], bounds[i + 1]
        if a == b:
            counters.empty_samples += 1
            out[token] = FrameDetections.empty()
        else:
            out[token] = FrameDetections(t[a:b], s[a:b].astype(np.float32), yaw[a:b], v[a:b].astype(np.float32),
                                         cls[a:b], score[a:b])
    counters.kept = int(len(idx))
    counters.with_velocity = int((np.abs(v) > 0).any(1).sum())
    return out, counters


def _gather(results: dict, known: dict[str, int]):
    """Flat arrays over every box: sample index (-1 if the box's sample_token disagrees), names, fields."""
    sample, names, t, s, r, v, sc = [], [], [], [], [], [], []
    for token, boxes in results.items():
        si = known[token]
        for box in boxes:
            sample.append(si if box.get("sample_token", token) == token else -1)
            if "detection_name" in box:
                names.append(box["detection_name"])
                sc.append(box["detection_score"])
            else:
                names.append(box["tracking_name"])
                sc.append(box["tracking_score"])
            t.append(box["translation"])
            s.append(box["size"])
            r.append(box["rotation"])
            v.append(box["velocity"])
    n = len(names)
    arrays = (np.asarray(sample, dtype=np.int64), np.asarray(names, dtype=object),
              np.asarray(t, dtype=np.float64).reshape(n, -1), np.asarray(s, dtype=np.float64).reshape(n, -1),
              np.asarray(r, dtype=np.float64).reshape(n, -1), np.asarray(v, dtype=np.float64).reshape(n, -1),
              np.asarray(sc, dtype=np.float64).reshape(n))
    if n and [a.shape[1] for a in arrays[2:6]] != [3, 3, 4, 2]:
        raise ValueError("wrong vector length")
    if n == 0:
        arrays = arrays[:2] + (np.zeros((0, 3)), np.zeros((0, 3)), np.zeros((0, 4)), np.zeros((0, 2)), np.zeros(0))
    return arrays


def _check_box(path: Path, where: str, token: str, box: Any) -> None:
    """The per-box validation that names what is wrong (run only when the fast path failed)."""
    if not isinstance(box, dict):
        raise DataError(f"{path}: {where} is not an object")
    if box.get("sample_token", token) != token:
        raise DataError(f"{path}: {where} field 'sample_token' is {box['sample_token']!r}, "
                        f"not the results key {token!r}")
    name_key = "detection_name" if "detection_name" in box else "tracking_name"
    score_key = "detection_score" if "detection_score" in box else "tracking_score"
    if name_key not in box:
        raise DataError(f"{path}: {where} is missing field 'detection_name'")
    if box[name_key] not in DETECTION_CLASSES:
        raise DataError(f"{path}: {where} field {name_key!r}: unknown class {box[name_key]!r}; "
                        f"expected one of the 10 detection classes {DETECTION_CLASSES}")
    for key, n in (("translation", 3), ("size", 3), ("rotation", 4), ("velocity", 2)):
        _numbers(path, where, box, key, n)
    if score_key not in box:
        raise DataError(f"{path}: {where} is missing field 'detection_score'")
    try:
        float(box[score_key])
    except (TypeError, ValueError):
        raise DataError(f"{path}: {where} field {score_key!r} is not a number: {box[score_key]!r}") from None
