"""Read and validate a nuScenes tracking submission; every refusal names the first bad entry.

The devkit refuses the same inputs with bare AssertionErrors / KeyErrors; here they are
:class:`SubmissionError` with the file, sample token, box index and field.
"""

from __future__ import annotations

import json
import math
from dataclasses import dataclass
from itertools import chain
from pathlib import Path
from typing import Any

import numpy as np

from streammotp.cli_errors import InputError
from streammotp.evaluation.gt import GroundTruth
from streammotp.evaluation.jsonio import read_json
from streammotp.nusc.classes import TRACKING_CLASSES

MAX_BOXES_PER_SAMPLE = 500
_CLASS_INDEX = {c: i for i, c in enumerate(TRACKING_CLASSES)}


class SubmissionError(InputError, ValueError):
    """A submission the evaluation refuses."""


@dataclass
class SampleBoxes:
    """Predicted boxes of one sample, in file order."""

    xyz: np.ndarray  # [n, 3] float64
    cls: np.ndarray  # [n] int64
    score: list[float]  # [n]
    track_id: list[Any]  # [n] str or int, as in the file
    num_pts: np.ndarray  # [n] int64, -1 when absent


def _is_number_type(kind: type) -> bool:
    """A JSON number's Python type: int or float (or a subclass), not bool."""
    return issubclass(kind, (int, float)) and kind is not bool


def _is_number(v: Any) -> bool:
    return _is_number_type(type(v))


def _vector(box: dict, key: str, n: int, where: str, allow_nan: bool = False) -> list[float]:
    if key not in box:
        raise SubmissionError(f"{where}: missing field {key!r}")
    v = box[key]
    if not isinstance(v, (list, tuple)) or len(v) != n or not all(_is_number(x) for x in v):
        raise SubmissionError(f"{where}: field {key!r} must be a list of {n} numbers, got {v!r}")
    if not allow_nan and any(math.isnan(x) for x in v):
        raise SubmissionError(f"{where}: field {key!r} contains NaN: {v!r}")
    return v


def load_json(path: str | Path) -> dict:
    path = Path(path)
    if not path.is_file():
        raise SubmissionError(f"{path}: no such file")
    try:
        return read_json(path)
    except (json.JSONDecodeError, UnicodeDecodeError) as e:
        raise SubmissionError(f"{path}: not valid JSON ({e})") from None


def check_sample_tokens(results: dict, gt: GroundTruth, source: str) -> None:
    """The devkit's token rules: unknown tokens and (predefined splits) tokens outside the split are refused;
    every split sample must be present."""
    split_tokens = set(gt.sample_tokens)
    for token in results:
        if token not in gt.all_sample_tokens:
            raise SubmissionError(f"{source}: unknown sample token {token!r} (not in {gt.dataroot}/{gt.version})")
        if gt.predefined and token not in split_tokens:
            raise SubmissionError(f"{source}: sample token {token!r} is not in split {gt.split!r}")
    for token in gt.sample_tokens:
        if token not in results:
            raise SubmissionError(f"{source}: sample {token!r} of split {gt.split!r} is missing "
                                  "(give every sample an entry, an empty list if it has no box)")


def parse_tracking(data: Any, gt: GroundTruth, source: str = "results") -> dict[str, SampleBoxes]:
    """Validated boxes of the split's samples (extra samples of a custom split are ignored, as by the devkit)."""
    if not isinstance(data, dict) or "results" not in data:
        raise SubmissionError(f"{source}: no field 'results' (expected {{'meta': ..., 'results': ...}})")
    if "meta" not in data:
        raise SubmissionError(f"{source}: no field 'meta'")
    results = data["results"]
    if not isinstance(results, dict):
        raise SubmissionError(f"{source}: 'results' must map sample tokens to lists of boxes")
    check_sample_tokens(results, gt, source)
    out: dict[str, SampleBoxes] = {}
    for token in gt.sample_tokens:
        boxes = results[token]
        if not isinstance(boxes, list):
            raise SubmissionError(f"{source}: results[{token!r}] must be a list of boxes")
        if len(boxes) > MAX_BOXES_PER_SAMPLE:
            raise SubmissionError(f"{source}: sample {token!r} has {len(boxes)} boxes; at most "
                                  f"{MAX_BOXES_PER_SAMPLE} are allowed")
        out[token] = _parse_boxes(boxes, token, source)
    return out


_REQUIRED = frozenset(("sample_token", "translation", "size", "rotation", "velocity", "tracking_id", "tracking_name"))


def _parse_boxes(boxes: list, token: str, source: str) -> SampleBoxes:
    """Vectorised checks first; a failure re-scans box by box (:func:`_check_box`) to name the culprit."""
    try:
        if not all(type(b) is dict and _REQUIRED <= b.keys() for b in boxes):
            raise ValueError
        vectors = [[b[key] for b in boxes] for key in ("translation", "size", "rotation", "velocity")]
        if not all(map(_is_number_type, set(map(type, chain.from_iterable(chain.from_iterable(vectors)))))):
            raise ValueError  # np.array reads "1.5" and true as numbers; the devkit's box math does not
        xyz, size, rot, _ = (np.array(v, dtype=np.float64).reshape(len(boxes), width)
                             for v, width in zip(vectors, (3, 3, 4, 2)))
        if np.isnan(xyz).any() or np.isnan(size).any() or np.isnan(rot).any():
            raise ValueError
        ids = [b["tracking_id"] for b in boxes]
        if len(set(ids)) != len(ids) or not all(type(t) in (str, int) for t in ids):
            raise ValueError
        cls = [_CLASS_INDEX[b["tracking_name"]] for b in boxes]
        score = [float(b.get("tracking_score", -1.0)) for b in boxes]
        npts = [b.get("num_pts", -1) for b in boxes]
        if any(math.isnan(x) for x in score) or not all(type(n) is int for n in npts):
            raise ValueError
        if any(b["sample_token"] != token for b in boxes):
            raise ValueError
    except (ValueError, TypeError, KeyError, AttributeError):
        seen: set = set()
        for i, box in enumerate(boxes):
            _check_box(box, f"{source}: sample {token!r} box {i}", token, seen)
        raise SubmissionError(f"{source}: sample {token!r}: malformed boxes") from None
    return SampleBoxes(xyz=xyz, cls=np.array(cls, dtype=np.int64).reshape(-1), score=score, track_id=ids,
                       num_pts=np.array(npts, dtype=np.int64).reshape(-1))


def _check_box(box: Any, where: str, token: str, seen: set) -> None:
    """Raise a SubmissionError naming the problem of one box (the devkit's refusals, readable)."""
    if not isinstance(box, dict):
        raise SubmissionError(f"{where}: a box must be an object")
    if "sample_token" not in box:
        raise SubmissionError(f"{where}: missing field 'sample_token'")
    if box["sample_token"] != token:
        raise SubmissionError(f"{where}: sample_token {box['sample_token']!r} differs from its results key")
    _vector(box, "translation", 3, where)
    _vector(box, "size", 3, where)
    _vector(box, "rotation", 4, where)
    _vector(box, "velocity", 2, where, allow_nan=True)
    for key in ("tracking_id", "tracking_name"):
        if key not in box:
            raise SubmissionError(f"{where}: missing field {key!r}")
    tid = box["tracking_id"]
    if isinstance(tid, bool) or not isinstance(tid, (str, int)):
        raise SubmissionError(f"{where}: tracking_id must be a string or an integer, got {tid!r}")
    if tid in seen:
        raise SubmissionError(f"{where}: tracking_id {tid!r} appears twice in this sample (ids must be "
                              "unique per object; the devkit asserts or silently miscounts on this)")
    seen.add(tid)
    name = box["tracking_name"]
    if name not in _CLASS_INDEX:
        raise SubmissionError(f"{where}: unknown tracking_name {name!r}; expected one of {TRACKING_CLASSES}")
    s = box.get("tracking_score", -1.0)
    try:
        s = float(s)
    except (TypeError, ValueError):
        raise SubmissionError(f"{where}: tracking_score must be a number, got {s!r}") from None
    if math.isnan(s):
        raise SubmissionError(f"{where}: tracking_score is NaN")
    n = box.get("num_pts", -1)
    if isinstance(n, bool) or not isinstance(n, int):
        raise SubmissionError(f"{where}: num_pts must be an integer, got {n!r}")
