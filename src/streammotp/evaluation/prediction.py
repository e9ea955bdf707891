"""Prediction metrics (minADE, minFDE, miss rates, tc) on the detections matched to filtered GT.

Scoring rules (DESIGN.md): GT boxes of the evaluated classes, filtered as the tracking evaluation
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
from dataclasses import dataclass, field

import numpy as np

from streammotp.evaluation.gt import GroundTruth
from streammotp.evaluation.prediction_json import ModeTexts, is_ref, read_prediction_json, ref_index
from streammotp.evaluation.prediction_sidecar import ModeArray, read_sidecar
from streammotp.evaluation.submission import MAX_BOXES_PER_SAMPLE, SubmissionError, check_sample_tokens, load_json
from streammotp.nusc.classes import TRACKING_CLASSES

HORIZONS_S = (3, 6)
TOP_K = (1, 6)
MISS_TOLERANCE_M = 2.0
MATCH_DIST_M = 2.0
DT_S = 0.5


@dataclass
class PredEntry:
    idx: int  # row in PredictionFile.modes / .probs
    sample: str
    frame: int  # keyframe index in its scene
    scene: int
    track_id: object
    cls: int
    score: float
    xy: tuple[float, float]
    probs: np.ndarray  # [K]
    file: "PredictionFile" = field(repr=False, compare=False)

    @property
    def modes(self) -> np.ndarray:
        """[K, T, 2] global xy (parses every entry's modes of a lazily read file)."""
        return self.file.modes[self.idx]


@dataclass
class PredictionFile:
    """A validated prediction file. Modes are parsed on demand when read by :func:`load_predictions`:
    :meth:`modes_of` / :meth:`top_mode_of` parse just the rows asked for; :attr:`modes` all of them."""

    dt: float
    horizon: int  # T steps
    k: int
    entries: list[PredEntry]
    _modes: np.ndarray | None  # [N, K, T, 2] once every row is parsed
    probs: np.ndarray  # [N, K]
    score: np.ndarray  # [N] tracking_score
    cls: np.ndarray  # [N] int64 class index
    xy: np.ndarray  # [N, 2]
    sample_pos: np.ndarray  # [N] int64 index of the entry's sample in gt.sample_tokens (non-decreasing)
    scene: np.ndarray  # [N] int64 scene index in gt.scenes
    frame: np.ndarray  # [N] int64 keyframe index in its scene
    track: np.ndarray  # [N] int64 code of tracking_id (equal ids, equal codes; "1" and 1 differ)
    _texts: ModeTexts | ModeArray | None = field(default=None, repr=False)
    _refs: np.ndarray | None = field(default=None, repr=False)  # [N] row -> reference into _texts
    _buf: np.ndarray | None = field(default=None, repr=False)  # [N, K, T, 2] rows parsed so far
    _have: np.ndarray | None = field(default=None, repr=False)  # [N] bool
    _top_buf: np.ndarray | None = field(default=None, repr=False)  # [N, T, 2] top modes parsed so far
    _have_top: np.ndarray | None = field(default=None, repr=False)  # [N] bool

    @property
    def modes(self) -> np.ndarray:
        """[N, K, T, 2] every entry's modes."""
        if self._modes is None:
            self._modes = self.modes_of(np.arange(len(self.entries)))
            self._texts = self._buf = self._top_buf = None
        return self._modes

    def top_mode_index(self, rows: np.ndarray) -> np.ndarray:
        """The devkit's top-1 mode of each row (``np.flip(argsort(p))``: ties go to the highest index); [n]."""
        return np.flip(self.probs[rows].argsort(axis=-1), axis=-1)[:, 0]

    def _lazy(self) -> None:
        if self._buf is None:
            n = len(self.entries)
            self._buf = np.empty((n, self.k, self.horizon, 2))
            self._top_buf = np.empty((n, self.horizon, 2))
            self._have = np.zeros(n, dtype=bool)
            self._have_top = np.zeros(n, dtype=bool)

    def modes_of(self, rows) -> np.ndarray:
        """[n, K, T, 2] modes of the given rows."""
        rows = np.asarray(rows, dtype=np.int64).reshape(-1)
        if self._modes is not None:
            return self._modes[rows]
        self._lazy()
        todo = np.unique(rows[~self._have[rows]])
        if len(todo):
            self._buf[todo] = self._texts.parse(self._refs[todo].tolist())
            self._have[todo] = True
        return self._buf[rows]

    def top_mode_of(self, rows) -> np.ndarray:
        """[n, T, 2] the top-1 mode (:meth:`top_mode_index`) of the given rows."""
        rows = np.asarray(rows, dtype=np.int64).reshape(-1)
        top = self.top_mode_index(rows)
        if self._modes is not None:
            return self._modes[rows, top]
        self._lazy()
        todo = np.unique(rows[~(self._have[rows] | self._have_top[rows])])
        if len(todo):
            best = self.top_mode_index(todo)
            self._top_buf[todo] = self._texts.parse_mode(self._refs[todo].tolist(), best.tolist())
            self._have_top[todo] = True
        full = self._have[rows]
        out = self._top_buf[rows]
        out[full] = self._buf[rows[full], top[full]]
        return out


def load_predictions(path, gt: GroundTruth, *, use_sidecar: bool = True) -> PredictionFile:
    """:func:`parse_predictions` of the file at ``path``: its modes from its binary companion when that is
    valid (:mod:`.prediction_sidecar`; ``use_sidecar``), else read with the fast ``modes`` reader
    (:mod:`.prediction_json`: modes parsed on demand). Same values and errors either way."""
    side = read_sidecar(path) if use_sidecar else None
    if side is not None:
        try:
            return parse_predictions(side[0], gt, str(path), _texts=side[1])
        except SubmissionError:
            return parse_predictions(load_json(path), gt, str(path))  # the plain parse names the first bad entry
    data, texts = read_prediction_json(path)
    if texts is not None:
        try:
            return parse_predictions(data, gt, str(path), _texts=texts)
        except SubmissionError:
            data = load_json(path)  # the plain parse names the first bad entry
    return parse_predictions(data, gt, str(path))


def parse_predictions(data: object, gt: GroundTruth, source: str = "predictions", *,
                      _texts: ModeTexts | ModeArray | None = None) -> PredictionFile:
    """Validated prediction file (DESIGN.md 'Formats'); the first bad entry is named."""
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
    results = data["results"]
    check_sample_tokens(results, gt, source)
    pos = {s.token: (si, fi) for si, sc in enumerate(gt.scenes) for fi, s in enumerate(sc.samples)}
    flat: list[tuple[str, dict]] = []
    for token in gt.sample_tokens:
        items = results[token]
        if not isinstance(items, list):
            raise SubmissionError(f"{source}: results[{token!r}] must be a list")
        if len(items) > MAX_BOXES_PER_SAMPLE:
            raise SubmissionError(f"{source}: sample {token!r} has {len(items)} entries; at most {MAX_BOXES_PER_SAMPLE}")
        flat.extend((token, e) for e in items)
    if _texts is not None and (_texts.k, _texts.horizon) != (K, T):
        _texts = None
    try:
        modes, probs, xy, cls, score, ids = _batch(flat, K, T, _texts is not None)
    except (ValueError, TypeError, KeyError, AttributeError):
        if _texts is not None:  # load_predictions re-reads the file plainly to name the bad entry
            raise SubmissionError(f"{source}: malformed entries")
        _find_bad_entry(results, gt, K, T, source)
        raise SubmissionError(f"{source}: malformed entries") from None
    entries = []
    sample_pos, scene, frame = [], [], []
    for p, token in enumerate(gt.sample_tokens):
        si, fi = pos[token]
        k = len(results[token])
        sample_pos += [p] * k
        scene += [si] * k
        frame += [fi] * k
    codes: dict = {}
    track = [codes.setdefault((type(t), t), len(codes)) for t in ids]
    as_int = lambda v: np.array(v, dtype=np.int64).reshape(len(flat))  # noqa: E731
    pf = PredictionFile(float(meta["dt"]), T, K, entries, None if _texts is not None else modes, probs,
                        np.array(score, dtype=np.float64).reshape(-1), as_int(cls),
                        np.array(xy, dtype=np.float64).reshape(-1, 2), as_int(sample_pos), as_int(scene),
                        as_int(frame), as_int(track), _texts=_texts, _refs=modes if _texts is not None else None)
    for n, (token, _) in enumerate(flat):
        entries.append(PredEntry(n, token, frame[n], scene[n], ids[n], cls[n], score[n], (xy[n][0], xy[n][1]), probs[n], pf))
    return pf


_FIELDS = frozenset(("tracking_id", "tracking_name", "tracking_score", "translation", "modes", "probs"))


def _batch(flat: list[tuple[str, dict]], K: int, T: int, refs: bool):
    """All entries converted at once; raises ValueError on anything :func:`_find_bad_entry` would name.
    With ``refs`` every ``modes`` is a :mod:`.prediction_json` reference and "modes" here is their [N] indices."""
    if not all(type(e) is dict and _FIELDS <= e.keys() for _, e in flat):
        raise ValueError
    n = len(flat)
    if refs:
        if not all(is_ref(e["modes"]) for _, e in flat):
            raise ValueError
        modes = np.array([ref_index(e["modes"]) for _, e in flat], dtype=np.int64).reshape(n)
    else:
        modes = np.array([e["modes"] for _, e in flat], dtype=np.float64).reshape(n, K, T, 2)
    probs = np.array([e["probs"] for _, e in flat], dtype=np.float64).reshape(n, K)
    if any(len(e["translation"]) not in (2, 3) for _, e in flat):
        raise ValueError
    xy = np.array([e["translation"][:2] for _, e in flat], dtype=np.float64).reshape(n, 2)
    np.array([e["translation"] for _, e in flat if len(e["translation"]) == 3], dtype=np.float64)
    score = np.array([e["tracking_score"] for _, e in flat], dtype=np.float64).reshape(n)
    for arr in (modes, probs, xy, score):
        if not np.isfinite(arr).all():
            raise ValueError
    cls = [TRACKING_CLASSES.index(e["tracking_name"]) for _, e in flat]
    ids = [e["tracking_id"] for _, e in flat]
    if not all(type(t) in (str, int) for t in ids):
        raise ValueError
    seen: set = set()
    for (token, _), t in zip(flat, ids):
        if (token, t) in seen:
            raise ValueError
        seen.add((token, t))
    for (_, e) in flat:  # nested lists of the right total size but wrong nesting
        if (not refs and len(e["modes"]) != K) or len(e["probs"]) != K:
            raise ValueError
    return modes, probs, xy.tolist(), cls, score.tolist(), ids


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
                score = float(e["tracking_score"])
                xyz = np.asarray(e["translation"], dtype=np.float64)
                modes = np.asarray(e["modes"], dtype=np.float64)
                probs = np.asarray(e["probs"], dtype=np.float64)
            except (TypeError, ValueError):
                raise SubmissionError(f"{where}: tracking_score, translation, modes and probs must be numeric") from None
            if xyz.shape not in ((2,), (3,)):
                raise SubmissionError(f"{where}: translation must have 2 or 3 numbers")
            if modes.shape != (K, T, 2):
                raise SubmissionError(f"{where}: modes must have shape [k={K}, horizon={T}, 2], got {list(modes.shape)}")
            if probs.shape != (K,):
                raise SubmissionError(f"{where}: probs must have k={K} numbers, got shape {list(probs.shape)}")
            for name, arr in (("tracking_score", np.array([score])), ("translation", xyz), ("modes", modes),
                              ("probs", probs)):
                if not np.all(np.isfinite(arr)):
                    raise SubmissionError(f"{where}: {name} has NaN or infinite values")


def match_entries(pf: PredictionFile, gt: GroundTruth, classes: tuple[str, ...]) -> tuple[list[tuple[PredEntry, str | None]], int]:
    """Greedy matching (descending score, nearest unmatched GT of the class, < 2 m).

    Returns (entry, matched GT annotation token or None) for every entry of the evaluated classes,
    in descending-score order (ties: sample order, class index, file order), and the number of
    evaluated GT boxes. Per sample, one [P, G] distance matrix; only the greedy walk over the
    candidate GT boxes within 2 m (nearest first, lower GT index among equal distances) is Python.
    """
    wanted = np.zeros(len(TRACKING_CLASSES), dtype=bool)
    wanted[[TRACKING_CLASSES.index(c) for c in classes]] = True
    samples = gt.samples
    split_samples = [samples[t] for t in gt.sample_tokens]
    n_gt = sum(int(wanted[s.cls].sum()) for s in split_samples)
    sel = np.flatnonzero(wanted[pf.cls])
    ann_of: dict[int, str] = {}
    if len(sel):
        pos = pf.sample_pos[sel]
        bounds = np.flatnonzero(np.diff(pos)) + 1
        for rows in np.split(sel, bounds):
            s = split_samples[int(pf.sample_pos[rows[0]])]
            if not len(s.cls):
                continue
            d = np.hypot(s.xyz[None, :, 0] - pf.xy[rows, None, 0], s.xyz[None, :, 1] - pf.xy[rows, None, 1])
            d[pf.cls[rows, None] != s.cls[None, :]] = np.inf
            near = d < MATCH_DIST_M
            has = near.any(axis=1)
            if not has.any():
                continue
            rank = np.lexsort((rows, pf.cls[rows], -pf.score[rows]))
            rank = rank[has[rank]]
            order = np.argsort(np.where(near, d, np.inf), axis=1, kind="stable")
            n_near = near.sum(axis=1)
            taken: set[int] = set()
            for r in rank.tolist():
                for j in order[r, : n_near[r]].tolist():
                    if j not in taken:
                        taken.add(j)
                        ann_of[int(rows[r])] = s.ann[j]
                        break
    ranked = sel[np.lexsort((sel, pf.cls[sel], pf.sample_pos[sel], -pf.score[sel]))]
    entries = pf.entries
    return [(entries[i], ann_of.get(i)) for i in ranked.tolist()], n_gt


def recall_threshold(matched: list[tuple[PredEntry, str | None]], n_gt: int, tp_recall: float) -> float | None:
    """Lowest score to keep so that the recall of the kept detections first reaches ``tp_recall``.

    None when that recall is never reached (then every detection is kept)."""
    if n_gt == 0:
        return None
    tp = 0
    for e, ann in matched:
        if ann is not None:
            tp += 1
            if tp / n_gt >= tp_recall:
                return e.score
    return None


def topk_metrics(modes: np.ndarray, probs: np.ndarray, future: np.ndarray, ks: tuple[int, ...]) -> dict[str, np.ndarray]:
    """Per-agent minADE/minFDE/MR/MRFDE over the top-k modes. modes [P, K, S, 2], probs [P, K], future [P, S, 2]."""
    err = np.linalg.norm(modes - future[:, None], axis=-1)  # [P, K, S]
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


def temporal_consistency(pf: PredictionFile, entries: list[PredEntry], steps: int) -> tuple[float, int]:
    """Mean ADE between the top-1 modes of one track in consecutive keyframes over their ``steps - 1``
    overlapping steps (frame t-1 predicts t..t+steps-1, frame t predicts t+1..t+steps); (value, pairs)."""
    idx = np.array([e.idx for e in entries], dtype=np.int64)
    if not len(idx):
        return float("nan"), 0
    n_frames = int(pf.frame.max()) + 2
    n_tracks = int(pf.track.max()) + 1
    key = (pf.scene[idx] * n_frames + pf.frame[idx]) * n_tracks + pf.track[idx]
    order = np.argsort(key, kind="stable")
    sorted_key = key[order]
    want = key - n_tracks  # same scene and track, previous frame (frame 0 has none: -1 is never a key)
    at = np.minimum(np.searchsorted(sorted_key, want), len(key) - 1)
    has_prev = (sorted_key[at] == want) & (pf.frame[idx] > 0)
    if not has_prev.any():
        return float("nan"), 0
    prev_idx = idx[order[at[has_prev]]]
    cur_idx = idx[has_prev]
    best = pf.top_mode_of(np.concatenate([prev_idx, cur_idx]))  # [2M, T, 2]
    a = best[: len(prev_idx), 1:steps]
    b = best[len(prev_idx):, : steps - 1]
    per_pair = np.mean(np.linalg.norm(a - b, axis=-1), axis=-1)
    return float(np.mean(per_pair)), len(cur_idx)


def evaluate_prediction(pf: PredictionFile, gt: GroundTruth, classes: tuple[str, ...] = TRACKING_CLASSES,
                        tp_recall: float | None = None, horizons_s: tuple[int, ...] = HORIZONS_S,
                        ks: tuple[int, ...] = TOP_K) -> tuple[dict[str, float], dict[int, list[tuple[PredEntry, str]]]]:
    """Metric dict (DESIGN.md keys) and, per horizon, the scored (entry, GT annotation) pairs."""
    matched, n_gt = match_entries(pf, gt, classes)
    out: dict[str, float] = {"pred_gt_boxes": float(n_gt)}
    kept_all = [e for e, _ in matched]
    if tp_recall is not None:
        thr = recall_threshold(matched, n_gt, tp_recall)
        out["pred_score_threshold"] = float("nan") if thr is None else thr
        if thr is not None:
            matched = [(e, a) for e, a in matched if e.score >= thr]
        kept_all = [e for e, a in matched if a is not None]
    pairs_by_h: dict[int, list[tuple[PredEntry, str]]] = {}
    scored = [(e, ann) for e, ann in matched if ann is not None]
    fut_xy = fut_t = None
    if horizons_s and scored:
        fut_xy, fut_t = _futures([ann for _, ann in scored], gt, max(horizons_s))
    for h in horizons_s:
        steps = int(round(h / DT_S))
        names = [f"{m}_k{k}_{h}s" for m in ("minade", "minfde", "mr", "mrfde") for k in ks]
        if pf.horizon < steps:
            for n in names:
                out[n] = float("nan")
            out[f"tc_{h}s"] = float("nan")
            out[f"pred_pairs_{h}s"] = 0.0
            out[f"pred_short_future_{h}s"] = 0.0
            continue
        limit = h + 0.15
        if scored and fut_t.shape[1] >= steps:
            full = np.flatnonzero((fut_t[:, :steps] < limit).all(axis=1))
        else:
            full = np.zeros(0, dtype=np.int64)
        pairs = [scored[i] for i in full.tolist()]
        skipped = len(scored) - len(pairs)
        pairs_by_h[h] = pairs
        out[f"pred_pairs_{h}s"] = float(len(pairs))
        out[f"pred_short_future_{h}s"] = float(skipped)
        if pairs:
            idx = [e.idx for e, _ in pairs]
            modes = pf.modes_of(idx)[:, :, :steps]
            probs = pf.probs[idx]
            per_agent = topk_metrics(modes, probs, fut_xy[full, :steps], ks)
            for m in ("minade", "minfde", "mr", "mrfde"):
                for k in ks:
                    out[f"{m}_k{k}_{h}s"] = float(np.mean(per_agent[f"{m}_k{k}"]))
        else:
            for n in names:
                out[n] = float("nan")
        out[f"tc_{h}s"], n_tc = temporal_consistency(pf, kept_all, steps)
        out[f"tc_pairs_{h}s"] = float(n_tc)
    return out, pairs_by_h


def _futures(anns: list[str], gt: GroundTruth, seconds: int) -> tuple[np.ndarray, np.ndarray]:
    """``gt.future_chain(ann, seconds)`` of each annotation as arrays (xy [n, S, 2], elapsed s [n, S]; +inf
    where the chain is shorter); from the GT's precomputed table when ``seconds`` is what it was built for."""
    if seconds == gt.FUTURE_SECONDS:
        row_of, xy, times = gt.future_table()
        rows = [row_of[a] for a in anns]
        return xy[rows], times[rows]
    n = max(int(2 * seconds), 0)
    xy = np.full((len(anns), n, 2), np.inf)
    times = np.full((len(anns), n), np.inf)
    for i, a in enumerate(anns):
        cxy, ct = gt.future_chain(a, seconds)
        if ct:
            xy[i, : len(ct)] = cxy
            times[i, : len(ct)] = ct
    return xy, times
