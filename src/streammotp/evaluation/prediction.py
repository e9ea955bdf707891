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
from dataclasses import dataclass

import numpy as np

from streammotp.evaluation.gt import GroundTruth
from streammotp.evaluation.submission import MAX_BOXES_PER_SAMPLE, SubmissionError, check_sample_tokens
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
    modes: np.ndarray  # [K, T, 2] global xy
    probs: np.ndarray  # [K]


@dataclass
class PredictionFile:
    dt: float
    horizon: int  # T steps
    k: int
    entries: list[PredEntry]
    modes: np.ndarray  # [N, K, T, 2] every entry's modes (entry.modes are views of it)
    probs: np.ndarray  # [N, K]


def parse_predictions(data: object, gt: GroundTruth, source: str = "predictions") -> PredictionFile:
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
    try:
        modes, probs, xy, cls, score, ids = _batch(flat, K, T)
    except (ValueError, TypeError, KeyError, AttributeError):
        _find_bad_entry(results, gt, K, T, source)
        raise SubmissionError(f"{source}: malformed entries") from None
    entries = []
    for n, (token, _) in enumerate(flat):
        si, fi = pos[token]
        entries.append(PredEntry(n, token, fi, si, ids[n], cls[n], score[n], (xy[n][0], xy[n][1]), modes[n], probs[n]))
    return PredictionFile(float(meta["dt"]), T, K, entries, modes, probs)


_FIELDS = frozenset(("tracking_id", "tracking_name", "tracking_score", "translation", "modes", "probs"))


def _batch(flat: list[tuple[str, dict]], K: int, T: int):
    """All entries converted at once; raises ValueError on anything :func:`_find_bad_entry` would name."""
    if not all(type(e) is dict and _FIELDS <= e.keys() for _, e in flat):
        raise ValueError
    n = len(flat)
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
        if len(e["modes"]) != K or len(e["probs"]) != K:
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
    in descending-score order, and the number of evaluated GT boxes.
    """
    wanted = {TRACKING_CLASSES.index(c) for c in classes}
    samples = gt.samples
    by_sample: dict[str, list[PredEntry]] = {}
    for e in pf.entries:
        if e.cls in wanted:
            by_sample.setdefault(e.sample, []).append(e)
    n_gt = 0
    for s in samples.values():
        n_gt += int(np.isin(s.cls, list(wanted)).sum())
    out: list[tuple[float, int, PredEntry, str | None]] = []
    order = 0
    for token, ents in by_sample.items():
        s = samples[token]
        for c in {e.cls for e in ents}:
            gidx = np.flatnonzero(s.cls == c)
            taken = np.zeros(len(gidx), dtype=bool)
            gxy = s.xyz[gidx, :2]
            for e in sorted((e for e in ents if e.cls == c), key=lambda e: -e.score):
                ann = None
                if len(gidx):
                    d = np.hypot(gxy[:, 0] - e.xy[0], gxy[:, 1] - e.xy[1])
                    d[taken] = np.inf
                    j = int(np.argmin(d))
                    if d[j] < MATCH_DIST_M:
                        taken[j] = True
                        ann = s.ann[gidx[j]]
                out.append((e.score, order, e, ann))
                order += 1
    out.sort(key=lambda t: (-t[0], t[1]))
    return [(e, ann) for _, _, e, ann in out], n_gt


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
    by_key = {(e.scene, e.frame, e.track_id): e.idx for e in entries}
    prev_idx, cur_idx = [], []
    for e in entries:
        p = by_key.get((e.scene, e.frame - 1, e.track_id))
        if p is not None:
            prev_idx.append(p)
            cur_idx.append(e.idx)
    if not cur_idx:
        return float("nan"), 0
    top = np.flip(pf.probs.argsort(axis=-1), axis=-1)[:, 0]
    rows = np.arange(len(top))
    a = pf.modes[rows, top][prev_idx, 1:steps]
    b = pf.modes[rows, top][cur_idx, : steps - 1]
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
    chains = {}
    if horizons_s:
        longest = max(horizons_s)
        chains = {ann: gt.future_chain(ann, longest) for _, ann in matched if ann is not None}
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
        pairs, futures, skipped = [], [], 0
        for e, ann in matched:
            if ann is None:
                continue
            xy, times = chains[ann]
            n_ok = sum(1 for t in times[:steps] if t < limit)
            if n_ok < steps:
                skipped += 1
                continue
            pairs.append((e, ann))
            futures.append(xy[:steps])
        pairs_by_h[h] = pairs
        out[f"pred_pairs_{h}s"] = float(len(pairs))
        out[f"pred_short_future_{h}s"] = float(skipped)
        if pairs:
            idx = [e.idx for e, _ in pairs]
            modes = pf.modes[idx][:, :, :steps]
            probs = pf.probs[idx]
            per_agent = topk_metrics(modes, probs, np.array(futures, dtype=np.float64), ks)
            for m in ("minade", "minfde", "mr", "mrfde"):
                for k in ks:
                    out[f"{m}_k{k}_{h}s"] = float(np.mean(per_agent[f"{m}_k{k}"]))
        else:
            for n in names:
                out[n] = float("nan")
        out[f"tc_{h}s"], n_tc = temporal_consistency(pf, kept_all, steps)
        out[f"tc_pairs_{h}s"] = float(n_tc)
    return out, pairs_by_h
