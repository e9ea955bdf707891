"""Prediction metrics (minADE, minFDE, miss rates, tc) on the detections matched to filtered GT.

Scoring rules (docs/design.md): GT boxes of the evaluated classes, filtered as the tracking evaluation
filters them; per sample and class, predicted boxes are visited in descending ``tracking_score``
(file order among ties) and each takes the nearest unmatched GT box closer than 2 m. A matched pair
is scored at horizon H when its GT instance has a full future of 2H keyframes (the devkit's
``get_future_for_agent(..., in_agent_frame=False)``); shorter futures are skipped and counted.
Modes are ranked by probability as the devkit ranks them (``np.flip(argsort(p))``: ties go to the
highest mode index). With ``tp_recall`` (the paper's ablation protocol) only detections scoring at
least the threshold where the matched-detection recall first reaches ``tp_recall`` are kept.
"""

from __future__ import annotations

import math
from array import array
from collections.abc import Sequence
from dataclasses import dataclass, field
from itertools import chain
from operator import itemgetter

import numpy as np

from streammotp.evaluation.gcpause import paused_gc
from streammotp.evaluation.gt import GroundTruth
from streammotp.evaluation.submission import MAX_BOXES_PER_SAMPLE, SubmissionError, check_sample_tokens, load_json
from streammotp.nusc.classes import TRACKING_CLASSES
from streammotp.nusc.geometry import MATCH_DIST_M

HORIZONS_S = (3, 6)
TOP_K = (1, 6)
MISS_TOLERANCE_M = 2.0
DT_S = 0.5
_FIELDS = ("tracking_id", "tracking_name", "tracking_score", "translation", "probs", "modes")
_COLUMNS = tuple(map(itemgetter, _FIELDS))
_CLASS_INDEX = {c: i for i, c in enumerate(TRACKING_CLASSES)}
_ID_TYPES = frozenset((str, int))


class PredEntry:
    """One entry of a :class:`PredictionFile`: a view whose fields are read from the file's arrays
    (files have ~10^4-10^5 entries; scoring works on the arrays and makes views only for what it returns)."""

    __slots__ = ("file", "idx")

    def __init__(self, file: "PredictionFile", idx: int):
        self.file, self.idx = file, idx  # idx: row in the file's arrays

    sample = property(lambda self: self.file.tokens[self.file.sample_pos[self.idx]])
    frame = property(lambda self: int(self.file.frame[self.idx]), doc="keyframe index in its scene")
    scene = property(lambda self: int(self.file.scene[self.idx]))
    track_id = property(lambda self: self.file.ids[self.idx], doc="tracking_id as in the file (str or int)")
    cls = property(lambda self: int(self.file.cls[self.idx]))
    score = property(lambda self: float(self.file.score[self.idx]))
    xy = property(lambda self: (float(self.file.xy[self.idx, 0]), float(self.file.xy[self.idx, 1])))
    probs = property(lambda self: self.file.probs[self.idx], doc="[K]")
    modes = property(lambda self: self.file.modes[self.idx], doc="[K, T, 2] global xy")

    def __eq__(self, other) -> bool:
        return isinstance(other, PredEntry) and other.file is self.file and other.idx == self.idx

    def __hash__(self) -> int:
        return hash((id(self.file), self.idx))

    def __repr__(self) -> str:
        return f"PredEntry(idx={self.idx}, sample={self.sample!r}, track_id={self.track_id!r}, score={self.score})"


class _Entries(Sequence):
    """``PredictionFile.entries``: the entry views, made on access."""

    def __init__(self, file: "PredictionFile"):
        self._file = file

    def __len__(self) -> int:
        return len(self._file.score)

    def __getitem__(self, i):
        if isinstance(i, slice):
            return [PredEntry(self._file, j) for j in range(*i.indices(len(self)))]
        n = len(self)
        if not -n <= i < n:
            raise IndexError(i)
        return PredEntry(self._file, int(i) % n)


@dataclass
class PredictionFile:
    """A validated prediction file as arrays, entries in split-sample order (file order within a sample)."""

    dt: float
    horizon: int  # T steps
    k: int
    modes: np.ndarray  # [N, K, T, 2] global xy
    probs: np.ndarray  # [N, K]
    score: np.ndarray  # [N] tracking_score
    cls: np.ndarray  # [N] int64 class index
    xy: np.ndarray  # [N, 2]
    sample_pos: np.ndarray  # [N] int64 index of the entry's sample in gt.sample_tokens (non-decreasing)
    scene: np.ndarray  # [N] int64 scene index in gt.scenes
    frame: np.ndarray  # [N] int64 keyframe index in its scene
    track: np.ndarray  # [N] int64 code of tracking_id (equal ids, equal codes; "1" and 1 differ)
    ids: list  # [N] tracking_id as in the file
    tokens: list[str]  # gt.sample_tokens (sample_pos indexes it)
    _top: np.ndarray | None = field(default=None, repr=False)  # [N] top_mode_index of every row, once asked

    @property
    def entries(self) -> Sequence[PredEntry]:
        """Every entry (views), in split-sample order, file order within a sample."""
        return _Entries(self)

    def top_mode_index(self, rows: np.ndarray) -> np.ndarray:
        """The devkit's top-1 mode of each row (``np.flip(argsort(p))``: ties go to the highest index); [n]."""
        if self._top is None:
            self._top = np.flip(self.probs.argsort(axis=-1), axis=-1)[:, 0]
        return self._top[rows]

    def modes_of(self, rows) -> np.ndarray:
        """[n, K, T, 2] modes of the given rows."""
        return self.modes[np.asarray(rows, dtype=np.int64).reshape(-1)]

    def top_mode_of(self, rows) -> np.ndarray:
        """[n, T, 2] the top-1 mode (:meth:`top_mode_index`) of the given rows."""
        rows = np.asarray(rows, dtype=np.int64).reshape(-1)
        return self.modes[rows, self.top_mode_index(rows)]


def load_predictions(path, gt: GroundTruth) -> PredictionFile:
    """:func:`parse_predictions` of the JSON file at ``path`` (parsed once, orjson when installed)."""
    with paused_gc():
        return parse_predictions(load_json(path), gt, str(path))


def parse_predictions(data: object, gt: GroundTruth, source: str = "predictions") -> PredictionFile:
    """Validated prediction file (docs/design.md, 'File formats'); the first bad entry is named."""
    dt, T, K = check_meta(data, source)
    results = data["results"]
    check_sample_tokens(results, gt, source)
    tokens = gt.sample_tokens
    groups = [results[t] for t in tokens]
    for token, items in zip(tokens, groups):
        if not isinstance(items, list):
            raise SubmissionError(f"{source}: results[{token!r}] must be a list")
        if len(items) > MAX_BOXES_PER_SAMPLE:
            raise SubmissionError(f"{source}: sample {token!r} has {len(items)} entries; at most {MAX_BOXES_PER_SAMPLE}")
    counts = np.fromiter(map(len, groups), dtype=np.int64, count=len(groups))
    flat = list(chain.from_iterable(groups))
    sample_pos = np.repeat(np.arange(len(tokens), dtype=np.int64), counts)
    try:
        modes, probs, xy, cls, score, ids = entry_arrays(flat, K, T)
        track = track_codes(ids, sample_pos)
    except (ValueError, TypeError, KeyError, AttributeError):
        _find_bad_entry(results, gt, K, T, source)
        raise SubmissionError(f"{source}: malformed entries") from None
    scene_of, frame_of = _positions(gt)
    return PredictionFile(dt, T, K, modes, probs, score, cls, xy, sample_pos, scene_of[sample_pos],
                          frame_of[sample_pos], track, ids, tokens)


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


def entry_arrays(flat: list, K: int, T: int):
    """The entries ``flat`` converted at once: (modes [n, K, T, 2], probs [n, K], xy [n, 2], class index [n] int64,
    tracking_score [n], tracking_id list). Raises ValueError (or TypeError, KeyError, AttributeError) on anything
    :func:`_find_bad_entry` names."""
    n = len(flat)
    # KeyError for a missing field, TypeError for an entry that is not an object
    ids, names, scores, trans, probs, modes = (list(map(get, flat)) for get in _COLUMNS)
    modes = _modes(modes, n, K, T)
    probs = _rows(probs, n, K)
    try:
        xyz = _rows(trans, n, 3)
        xy = xyz[:, :2]
    except ValueError:  # some translations have 2 numbers
        if any(len(t) not in (2, 3) for t in trans):
            raise
        xy = _rows([t[:2] for t in trans], n, 2)
        xyz = _numbers([t for t in trans if len(t) == 3])
    score = _numbers(scores)
    if score.shape != (n,):
        raise ValueError
    for arr in (modes, probs, xyz, xy, score):
        if not np.isfinite(arr).all():
            raise ValueError
    cls = np.fromiter(map(_CLASS_INDEX.__getitem__, names), dtype=np.int64, count=n)
    if not set(map(type, ids)) <= _ID_TYPES:
        raise ValueError
    return modes, probs, np.ascontiguousarray(xy), cls, score, ids


def _modes(modes: list, n: int, K: int, T: int) -> np.ndarray:
    """[n, K, T, 2] float64 of ``n`` nested ``[K][T][2]`` modes; ValueError (or TypeError) on any other shape or on
    a number that is not one (a string, null). Nested lists (what a JSON parse gives) are checked level by level
    and their numbers read flat by ``array('d')``, which refuses what is not a number (``np.array`` reads "1.5");
    other sequences take :func:`_numbers`."""
    level = modes
    for depth, width in enumerate((K, T, 2)):
        if depth < 2 and not set(map(type, level)) <= {list}:
            break
        if not set(map(len, level)) <= {width}:  # a pair that is no list fails len() or array('d') below
            break
        level = list(chain.from_iterable(level))
    else:
        return np.frombuffer(array("d", level), dtype=np.float64).reshape(n, K, T, 2)
    arr = _numbers(modes)
    if arr.shape != (n, K, T, 2):
        if n or arr.size:
            raise ValueError
        arr = arr.reshape(n, K, T, 2)
    return arr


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
    arr = _numbers(values)
    if arr.shape != (n, width) and not (n == 0 and arr.size == 0):
        raise ValueError
    return arr.reshape(n, width)


def _numbers(values) -> np.ndarray:
    """``values`` as float64; TypeError when they are not all numbers (bools pass, as in the devkit's arrays)."""
    arr = np.array(values)
    if arr.dtype.kind not in "biuf":
        raise TypeError
    return arr.astype(np.float64, copy=False)


def _positions(gt: GroundTruth) -> tuple[np.ndarray, np.ndarray]:
    """(scene index, keyframe index in its scene) of each split sample, [S] int64 each."""
    pos = {s.token: (si, fi) for si, sc in enumerate(gt.scenes) for fi, s in enumerate(sc.samples)}
    arr = np.array([pos[t] for t in gt.sample_tokens], dtype=np.int64).reshape(-1, 2)
    return arr[:, 0], arr[:, 1]


def _find_bad_entry(results: dict, gt: GroundTruth, K: int, T: int, source: str) -> None:
    """Entry-by-entry checks that raise a SubmissionError naming the first bad entry."""
    for token in gt.sample_tokens:
        seen: set = set()
        for i, e in enumerate(results[token]):
            where = f"{source}: sample {token!r} entry {i}"
            if not isinstance(e, dict):
                raise SubmissionError(f"{where}: an entry must be an object")
            for key in ("tracking_id", "tracking_name", "tracking_score", "translation", "modes", "probs"):
                if key not in e:
                    raise SubmissionError(f"{where}: missing field {key!r}")
            if e["tracking_name"] not in TRACKING_CLASSES:
                raise SubmissionError(f"{where}: unknown tracking_name {e['tracking_name']!r}")
            tid = e["tracking_id"]
            if isinstance(tid, bool) or not isinstance(tid, (str, int)):
                raise SubmissionError(f"{where}: tracking_id must be a string or an integer")
            if tid in seen:
                raise SubmissionError(f"{where}: tracking_id {tid!r} appears twice in this sample")
            seen.add(tid)
            try:
                score, xyz, modes, probs = (_numbers(e[k]) for k in ("tracking_score", "translation", "modes", "probs"))
                if score.shape != ():
                    raise TypeError
            except (TypeError, ValueError):
                raise SubmissionError(f"{where}: tracking_score, translation, modes and probs must be numeric") from None
            if xyz.shape not in ((2,), (3,)):
                raise SubmissionError(f"{where}: translation must have 2 or 3 numbers")
            if modes.shape != (K, T, 2):
                raise SubmissionError(f"{where}: modes must have shape [k={K}, horizon={T}, 2], got {list(modes.shape)}")
            if probs.shape != (K,):
                raise SubmissionError(f"{where}: probs must have k={K} numbers, got shape {list(probs.shape)}")
            for name, arr in (("tracking_score", score), ("translation", xyz), ("modes", modes),
                              ("probs", probs)):
                if not np.all(np.isfinite(arr)):
                    raise SubmissionError(f"{where}: {name} has NaN or infinite values")


def match_entries(pf: PredictionFile, gt: GroundTruth, classes: tuple[str, ...]) -> tuple[list[tuple[PredEntry, str | None]], int]:
    """Greedy matching (descending score, nearest unmatched GT of the class, < 2 m).

    Returns (entry, matched GT annotation token or None) for every entry of the evaluated classes,
    in descending-score order (ties: sample order, class index, file order), and the number of
    evaluated GT boxes (:func:`_match` with entry views)."""
    ranked, _, ann, n_gt = _match(pf, gt, classes)
    return [(PredEntry(pf, i), a) for i, a in zip(ranked.tolist(), ann)], n_gt


def _match(pf: PredictionFile, gt: GroundTruth,
           classes: tuple[str, ...]) -> tuple[np.ndarray, np.ndarray, list[str | None], int]:
    """:func:`match_entries` as rows: (ranked rows [M] int64, their GT box in :meth:`GroundTruth.split_boxes`
    or -1 [M], its annotation token or None [M], evaluated GT boxes).

    Candidates for all samples at once: every (entry, GT box) pair of one sample and class closer than
    2 m (``np.hypot``, as one [P, G] matrix per sample would give), sorted by the entry's rank in its
    sample (descending score, class, file order), then distance, then the GT box's index in its sample;
    only the greedy walk over these candidates (the first untaken GT box of each entry) is Python."""
    wanted = np.zeros(len(TRACKING_CLASSES), dtype=bool)
    wanted[[TRACKING_CLASSES.index(c) for c in classes]] = True
    g_pos, g_idx, g_cls, g_xy, g_ann = gt.split_boxes()
    g_keep = wanted[g_cls]
    n_gt = int(g_keep.sum())
    sel = np.flatnonzero(wanted[pf.cls])
    ranked = sel[np.lexsort((sel, pf.cls[sel], pf.sample_pos[sel], -pf.score[sel]))]
    box_of: dict[int, int] = {}
    if len(sel) and n_gt:
        n_cls = len(TRACKING_CLASSES)
        g_rows = np.flatnonzero(g_keep)
        g_key = g_pos[g_rows] * n_cls + g_cls[g_rows]
        g_order = g_rows[np.argsort(g_key, kind="stable")]  # by (sample, class), then index in the sample
        g_sorted = g_pos[g_order] * n_cls + g_cls[g_order]
        p_key = pf.sample_pos[sel] * n_cls + pf.cls[sel]
        lo = np.searchsorted(g_sorted, p_key, side="left")
        n_cand = np.searchsorted(g_sorted, p_key, side="right") - lo
        p = np.repeat(sel, n_cand)  # every (entry, GT box of its sample and class) pair
        start = np.cumsum(n_cand) - n_cand
        g = g_order[np.repeat(lo - start, n_cand) + np.arange(len(p))]
        d = np.hypot(g_xy[g, 0] - pf.xy[p, 0], g_xy[g, 1] - pf.xy[p, 1])
        near = d < MATCH_DIST_M
        p, g, d = p[near], g[near], d[near]
        if len(p):
            rank = np.empty(len(pf.score), dtype=np.int64)  # by sample, then as ranked (score, class, file order)
            rank[ranked[np.argsort(pf.sample_pos[ranked], kind="stable")]] = np.arange(len(sel))
            walk = np.lexsort((g_idx[g], d, rank[p]))
            last, taken = -1, set()
            for pi, gi in zip(p[walk].tolist(), g[walk].tolist()):
                if pi != last and gi not in taken:
                    taken.add(gi)
                    box_of[pi] = gi
                    last = pi
    box = np.full(len(pf.score), -1, dtype=np.int64)
    box[list(box_of)] = list(box_of.values())
    box = box[ranked]
    return ranked, box, [g_ann[b] if b >= 0 else None for b in box.tolist()], n_gt


def recall_threshold(matched: list[tuple[PredEntry, str | None]], n_gt: int, tp_recall: float) -> float | None:
    """Lowest score to keep so that the recall of the kept detections first reaches ``tp_recall``.

    None when that recall is never reached (then every detection is kept)."""
    return _recall_threshold(np.array([e.score for e, _ in matched], dtype=np.float64),
                             np.array([a is not None for _, a in matched], dtype=bool), n_gt, tp_recall)


def _recall_threshold(score: np.ndarray, hit: np.ndarray, n_gt: int, tp_recall: float) -> float | None:
    """:func:`recall_threshold` of the ranked detections' scores [M] and whether each is matched [M]."""
    if n_gt == 0:
        return None
    reached = np.flatnonzero(hit & (np.cumsum(hit) / n_gt >= tp_recall))
    return float(score[reached[0]]) if len(reached) else None


def _dist(a: np.ndarray, b: np.ndarray) -> np.ndarray:
    """Euclidean distance over the last axis (size 2), bit for bit ``np.linalg.norm(a - b, axis=-1)`` (which
    sums x*x + y*y in that order), without its temporaries; [...]."""
    d = a - b
    np.multiply(d, d, out=d)
    s = d[..., 0] + d[..., 1]
    return np.sqrt(s, out=s)


def topk_metrics(modes: np.ndarray, probs: np.ndarray, future: np.ndarray, ks: tuple[int, ...]) -> dict[str, np.ndarray]:
    """Per-agent minADE/minFDE/MR/MRFDE over the top-k modes. modes [P, K, S, 2], probs [P, K], future [P, S, 2]."""
    err = _dist(modes, future[:, None])  # [P, K, S]
    ade = np.mean(err, axis=-1)
    fde = err[..., -1]
    miss = (np.max(err, axis=-1) >= MISS_TOLERANCE_M).astype(np.float64)
    miss_fde = (fde > MISS_TOLERANCE_M).astype(np.float64)
    order = np.flip(probs.argsort(axis=-1), axis=-1)
    rows = np.arange(len(probs))[:, None]
    out = {}
    for name, v in (("minade", ade), ("minfde", fde), ("mr", miss), ("mrfde", miss_fde)):
        acc = np.minimum.accumulate(v[rows, order], axis=-1)
        for k in ks:
            out[f"{name}_k{k}"] = acc[:, min(k, v.shape[1]) - 1]
    return out


def mode_calibration(modes: np.ndarray, probs: np.ndarray, future: np.ndarray) -> dict[str, np.ndarray]:
    """How much the mode probabilities know, per agent: ``mode_nll`` = -log of the (normalised)
    probability given to the mode with the lowest ADE (0 when the model is sure of the right mode,
    log K for uniform probabilities, more when it is sure of a wrong one), and ``mode_acc`` = whether the
    most probable mode (the devkit's ranking: ties to the highest index) is that mode.
    modes [P, K, S, 2], probs [P, K], future [P, S, 2]."""
    ade = np.mean(_dist(modes, future[:, None]), axis=-1)  # [P, K]
    best = np.argmin(ade, axis=-1)
    total = probs.sum(axis=-1, keepdims=True)
    p = np.where(total > 0, probs / np.where(total > 0, total, 1.0), 1.0 / probs.shape[1])
    rows = np.arange(len(probs))
    top = np.flip(probs.argsort(axis=-1), axis=-1)[:, 0]
    return {"mode_nll": -np.log(np.maximum(p[rows, best], 1e-12)), "mode_acc": (top == best).astype(np.float64)}


def temporal_consistency(pf: PredictionFile, entries: list[PredEntry], steps: int) -> tuple[float, int]:
    """Mean ADE between the top-1 modes of one track in consecutive keyframes over their ``steps - 1``
    overlapping steps (frame t-1 predicts t..t+steps-1, frame t predicts t+1..t+steps); (value, pairs)."""
    return _temporal_consistency(pf, np.array([e.idx for e in entries], dtype=np.int64), steps)


def _temporal_consistency(pf: PredictionFile, idx: np.ndarray, steps: int) -> tuple[float, int]:
    """:func:`temporal_consistency` of the rows ``idx`` [n]."""
    return _tc_of(_tc_modes(pf, idx), steps)


def _tc_modes(pf: PredictionFile, idx: np.ndarray) -> tuple[np.ndarray, np.ndarray] | None:
    """The top-1 modes [M, T, 2] of each consecutive pair of one track among the rows ``idx`` (previous frame,
    current frame); None when there is no such pair."""
    if not len(idx):
        return None
    n_frames = int(pf.frame.max()) + 2
    n_tracks = int(pf.track.max()) + 1
    key = (pf.scene[idx] * n_frames + pf.frame[idx]) * n_tracks + pf.track[idx]
    order = np.argsort(key, kind="stable")
    sorted_key = key[order]
    want = key - n_tracks  # same scene and track, previous frame (frame 0 has none: -1 is never a key)
    at = np.minimum(np.searchsorted(sorted_key, want), len(key) - 1)
    has_prev = (sorted_key[at] == want) & (pf.frame[idx] > 0)
    if not has_prev.any():
        return None
    prev_idx = idx[order[at[has_prev]]]
    best = pf.top_mode_of(np.concatenate([prev_idx, idx[has_prev]]))  # [2M, T, 2]
    return best[: len(prev_idx)], best[len(prev_idx):]


def _tc_of(pairs: tuple[np.ndarray, np.ndarray] | None, steps: int) -> tuple[float, int]:
    """(tc over the first ``steps`` steps, number of pairs) of :func:`_tc_modes`' pairs."""
    if pairs is None:
        return float("nan"), 0
    prev, cur = pairs
    per_pair = np.mean(_dist(prev[:, 1:steps], cur[:, : steps - 1]), axis=-1)
    return float(np.mean(per_pair)), len(cur)


def check_tp_recall(value: float | None, name: str = "tp_recall") -> float | None:
    """``value`` if it is a recall the protocol can reach, in (0, 1] (or None: no threshold); else ValueError."""
    if value is None:
        return None
    if isinstance(value, bool) or not isinstance(value, (int, float)) or not 0.0 < float(value) <= 1.0:
        raise ValueError(f"{name} must be a recall in (0, 1] (the paper's protocol: 0.6), got {value!r}")
    return float(value)


def evaluate_prediction(pf: PredictionFile, gt: GroundTruth, classes: tuple[str, ...] = TRACKING_CLASSES,
                        tp_recall: float | None = None, horizons_s: tuple[int, ...] = HORIZONS_S,
                        ks: tuple[int, ...] = TOP_K) -> tuple[dict[str, float], dict[int, list[tuple[PredEntry, str]]]]:
    """Metric dict (docs/design.md keys) and, per horizon, the scored (entry, GT annotation) pairs."""
    tp_recall = check_tp_recall(tp_recall)
    with paused_gc():
        return _evaluate_prediction(pf, gt, classes, tp_recall, horizons_s, ks)


def _evaluate_prediction(pf: PredictionFile, gt: GroundTruth, classes: tuple[str, ...], tp_recall: float | None,
                         horizons_s: tuple[int, ...], ks: tuple[int, ...]):
    ranked, box, ann, n_gt = _match(pf, gt, classes)
    hit = box >= 0
    out: dict[str, float] = {"pred_gt_boxes": float(n_gt)}
    kept_all = ranked
    if tp_recall is not None:
        thr = _recall_threshold(pf.score[ranked], hit, n_gt, tp_recall)
        out["pred_score_threshold"] = float("nan") if thr is None else thr
        if thr is not None:
            keep = pf.score[ranked] >= thr
            ranked, hit, box = ranked[keep], hit[keep], box[keep]
            ann = [a for a, k in zip(ann, keep.tolist()) if k]
        kept_all = ranked[hit]
    scored_rows, scored_box = ranked[hit], box[hit]
    scored_ann = [a for a in ann if a is not None]
    pairs_by_h: dict[int, list[tuple[PredEntry, str]]] = {}
    fut_xy = fut_t = None
    tc_pairs = False  # not computed yet (None: there is no pair)
    if horizons_s and len(scored_rows):
        fut_xy, fut_t = _futures(scored_box, scored_ann, gt, max(horizons_s))
    for h in horizons_s:
        steps = int(round(h / DT_S))
        names = [f"{m}_k{k}_{h}s" for m in ("minade", "minfde", "mr", "mrfde") for k in ks]
        if pf.horizon < steps:
            for n in [*names, f"mode_nll_{h}s", f"mode_acc_{h}s"]:
                out[n] = float("nan")
            out[f"tc_{h}s"] = float("nan")
            out[f"pred_pairs_{h}s"] = 0.0
            out[f"pred_short_future_{h}s"] = 0.0
            continue
        limit = h + 0.15
        if len(scored_rows) and fut_t.shape[1] >= steps:
            full = np.flatnonzero((fut_t[:, :steps] < limit).all(axis=1))
        else:
            full = np.zeros(0, dtype=np.int64)
        idx = scored_rows[full]
        pairs_by_h[h] = _Pairs(pf, idx, [scored_ann[i] for i in full.tolist()])
        out[f"pred_pairs_{h}s"] = float(len(idx))
        out[f"pred_short_future_{h}s"] = float(len(scored_rows) - len(idx))
        if len(idx):
            modes = pf.modes_of(idx)[:, :, :steps]
            per_agent = topk_metrics(modes, pf.probs[idx], fut_xy[full, :steps], ks)
            for m in ("minade", "minfde", "mr", "mrfde"):
                for k in ks:
                    out[f"{m}_k{k}_{h}s"] = float(np.mean(per_agent[f"{m}_k{k}"]))
            for m, v in mode_calibration(modes, pf.probs[idx], fut_xy[full, :steps]).items():
                out[f"{m}_{h}s"] = float(np.mean(v))
        else:
            for n in [*names, f"mode_nll_{h}s", f"mode_acc_{h}s"]:
                out[n] = float("nan")
        if tc_pairs is False:
            tc_pairs = _tc_modes(pf, kept_all)
        out[f"tc_{h}s"], n_tc = _tc_of(tc_pairs, steps)
        out[f"tc_pairs_{h}s"] = float(n_tc)
    return out, pairs_by_h


class _Pairs(Sequence):
    """The scored (entry view, GT annotation token) pairs of one horizon, made on access."""

    def __init__(self, pf: PredictionFile, rows: np.ndarray, anns: list[str]):
        self._pf, self._rows, self._anns = pf, rows.tolist(), anns

    def __len__(self) -> int:
        return len(self._rows)

    def __getitem__(self, i):
        if isinstance(i, slice):
            return [(PredEntry(self._pf, r), a) for r, a in zip(self._rows[i], self._anns[i])]
        return PredEntry(self._pf, self._rows[i]), self._anns[i]


def _futures(boxes: np.ndarray, anns: list[str], gt: GroundTruth, seconds: int) -> tuple[np.ndarray, np.ndarray]:
    """``gt.future_chain(ann, seconds)`` of each split box [n] (annotation ``anns[i]``) as arrays (xy [n, S, 2],
    elapsed s [n, S]; +inf where the chain is shorter); from the GT's precomputed table when ``seconds`` is
    what it was built for."""
    if seconds == gt.FUTURE_SECONDS:
        xy, times = gt.box_futures()
        return xy[boxes], times[boxes]
    n = max(int(2 * seconds), 0)
    xy = np.full((len(anns), n, 2), np.inf)
    times = np.full((len(anns), n), np.inf)
    for i, a in enumerate(anns):
        cxy, ct = gt.future_chain(a, seconds)
        if ct:
            xy[i, : len(ct)] = cxy
            times[i, : len(ct)] = ct
    return xy, times
