"""Prediction file entries (docs/design.md, 'File formats') as checked arrays: the conversion the JSON reader and the
companion writer share, so a file has the same values whichever of them read it.

Nothing here needs the GT: the split decides only which samples' entries are scored
(:func:`~streammotp.evaluation.prediction.parse_predictions`).
"""

from __future__ import annotations

import math
from operator import itemgetter

import numpy as np

from streammotp.evaluation.submission import SubmissionError
from streammotp.nusc.classes import TRACKING_CLASSES

DT_S = 0.5
_FIELDS = ("tracking_id", "tracking_name", "tracking_score", "translation", "probs", "modes")
_COLUMNS = tuple(map(itemgetter, _FIELDS))
_CLASS_INDEX = {c: i for i, c in enumerate(TRACKING_CLASSES)}
_ID_TYPES = frozenset((str, int))


def check_meta(data: object, source: str) -> tuple[float, int, int]:
    """``(dt, horizon T, k K)`` of a prediction document; a :class:`SubmissionError` for a bad shape or meta."""
    if not isinstance(data, dict) or not isinstance(data.get("meta"), dict) or not isinstance(data.get("results"), dict):
        raise SubmissionError(f"{source}: expected {{'meta': {{'dt', 'horizon', 'k'}}, 'results': {{sample_token: [...]}}}}")
    meta = data["meta"]
    for key in ("dt", "horizon", "k"):
        if key not in meta:
            raise SubmissionError(f"{source}: meta has no {key!r}")
    if not math.isclose(float(meta["dt"]), DT_S):
        raise SubmissionError(f"{source}: meta.dt must be {DT_S} (keyframe spacing), got {meta['dt']!r}")
    T, K = meta["horizon"], meta["k"]
    if not isinstance(T, int) or T < 1 or not isinstance(K, int) or K < 1:
        raise SubmissionError(f"{source}: meta.horizon and meta.k must be positive integers, got {T!r}, {K!r}")
    return float(meta["dt"]), T, K


def entry_arrays(flat: list, K: int, T: int, read_modes: bool = True):
    """The entries ``flat`` converted at once: (modes [n, K, T, 2] or None without ``read_modes``, probs [n, K],
    xy [n, 2], class index [n] int64, tracking_score [n], tracking_id list). Raises ValueError (or TypeError,
    KeyError, AttributeError) on anything :func:`~streammotp.evaluation.prediction._find_bad_entry` names;
    without ``read_modes`` every entry still needs its ``modes`` field."""
    n = len(flat)
    # KeyError for a missing field, TypeError for an entry that is not an object
    ids, names, scores, trans, probs, modes = (list(map(get, flat)) for get in _COLUMNS)
    if not read_modes:
        modes = None
    else:
        modes = np.array(modes, dtype=np.float64)
        if modes.shape != (n, K, T, 2):
            if n or modes.size:
                raise ValueError
            modes = modes.reshape(n, K, T, 2)
    probs = _rows(probs, n, K)
    try:
        xyz = _rows(trans, n, 3)
        xy = xyz[:, :2]
    except ValueError:  # some translations have 2 numbers
        if any(len(t) not in (2, 3) for t in trans):
            raise
        xy = _rows([t[:2] for t in trans], n, 2)
        xyz = np.array([t for t in trans if len(t) == 3], dtype=np.float64)
    score = np.array(scores, dtype=np.float64)
    if score.shape != (n,):
        raise ValueError
    for arr in (modes, probs, xyz, xy, score):
        if arr is not None and not np.isfinite(arr).all():
            raise ValueError
    cls = np.fromiter(map(_CLASS_INDEX.__getitem__, names), dtype=np.int64, count=n)
    if not set(map(type, ids)) <= _ID_TYPES:
        raise ValueError
    return modes, probs, np.ascontiguousarray(xy), cls, score, ids


def track_codes(ids: list, sample_pos: np.ndarray) -> np.ndarray:
    """[n] int64 code of each tracking_id, numbered by first appearance (equal ids, equal codes; "1" and 1
    differ); ValueError when an id appears twice in one sample (``sample_pos`` [n])."""
    code = {t: i for i, t in enumerate(dict.fromkeys(ids))}
    track = np.fromiter(map(code.__getitem__, ids), dtype=np.int64, count=len(ids))
    if len(np.unique(sample_pos * max(len(code), 1) + track)) != len(ids):
        raise ValueError
    return track


def _rows(values: list, n: int, width: int) -> np.ndarray:
    """[n, width] float64 of ``n`` lists of ``width`` numbers; ValueError on any other shape."""
    arr = np.array(values, dtype=np.float64)
    if arr.shape != (n, width) and not (n == 0 and arr.size == 0):
        raise ValueError
    return arr.reshape(n, width)
