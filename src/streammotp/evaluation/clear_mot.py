"""CLEAR-MOT event counting with motmetrics 1.4.0's per-frame matching rules, without pandas.

Per frame (``MOTAccumulator.update``): (1) every GT object, in order, keeps the hypothesis it was
last matched to if that one is present, unclaimed and within the threshold (MATCH); (2) the rest
is assigned by minimum total distance (scipy's ``linear_sum_assignment`` on the same matrix, with
the same large finite cost for forbidden pairs), a pair whose object was last matched to another
hypothesis is a SWITCH, else a MATCH; (3) unassigned objects are MISSes, (4) unassigned hypotheses
FPs. Step 2 is solved directly when every remaining object and hypothesis has at most one
admissible partner (then the optimum is unique); otherwise scipy solves the very matrix
motmetrics would build, so tie-breaking is the same.
"""

from __future__ import annotations

import importlib.machinery
import importlib.util
from dataclasses import dataclass, field
from functools import lru_cache
from pathlib import Path

import numpy as np


@dataclass
class FrameData:
    """One class's boxes in one keyframe, independent of the score threshold."""

    gt_ids: list[int]  # [n] object ids (unique across scenes)
    pr_ids: list[int]  # [m] hypothesis ids (unique within the scene)
    pr_scores: list[float]  # [m] track-averaged scores
    dist: np.ndarray | None  # [n, m] centre distances, NaN where >= threshold; None if n*m == 0
    nbr: list[dict[int, float]]  # [n] admissible partners of each object: column -> distance


def pairwise_distances(a: np.ndarray, b: np.ndarray) -> np.ndarray:
    """Euclidean distances [n, m] computed as scikit-learn's float64 ``euclidean_distances`` does
    (|a|^2 - 2ab + |b|^2, clipped at 0), which is what the devkit calls: same rounding."""
    aa = np.einsum("ij,ij->i", a, a)[:, None]
    bb = np.einsum("ij,ij->i", b, b)[None, :]
    d = -2 * (a @ b.T)
    d += aa
    d += bb
    np.maximum(d, 0, out=d)
    return np.sqrt(d)


def make_frame(gt_ids: list[int], gt_xy: np.ndarray, pr_ids: list[int], pr_xy: np.ndarray,
               pr_scores: list[float], dist_th: float) -> FrameData:
    n, m = len(gt_ids), len(pr_ids)
    if n == 0 or m == 0:
        return FrameData(gt_ids, pr_ids, pr_scores, None, [{} for _ in range(n)])
    d = pairwise_distances(gt_xy, pr_xy)
    d[d >= dist_th] = np.nan
    nbr: list[dict[int, float]] = [{} for _ in range(n)]
    ii, jj = np.nonzero(np.isfinite(d))
    for i, j, v in zip(ii.tolist(), jj.tolist(), d[ii, jj].tolist()):
        nbr[i][j] = v
    return FrameData(gt_ids, pr_ids, pr_scores, d, nbr)


@lru_cache(maxsize=1)
def _scipy_lsa():
    """scipy's compiled ``linear_sum_assignment`` (the very function ``scipy.optimize`` exports).

    Loaded from its extension file so that ``scipy.optimize``'s slow package import (~0.5 s) is
    skipped; falls back to the ordinary import.
    """
    try:
        spec = importlib.util.find_spec("scipy")
        folder = Path(list(spec.submodule_search_locations)[0]) / "optimize"
        for suffix in importlib.machinery.EXTENSION_SUFFIXES:
            path = folder / f"_lsap{suffix}"
            if path.is_file():
                loader = importlib.machinery.ExtensionFileLoader("scipy.optimize._lsap", str(path))
                mod_spec = importlib.util.spec_from_file_location("scipy.optimize._lsap", str(path), loader=loader)
                module = importlib.util.module_from_spec(mod_spec)
                loader.exec_module(module)
                return module.linear_sum_assignment
    except Exception:  # noqa: BLE001 - any failure: use the public import below
        pass
    from scipy.optimize import linear_sum_assignment

    return linear_sum_assignment


def _lsa_like_motmetrics(costs: np.ndarray) -> list[tuple[int, int]]:
    """motmetrics.lap.linear_sum_assignment with the scipy solver: admissible pairs of the optimum."""
    linear_sum_assignment = _scipy_lsa()
    valid = np.isfinite(costs)
    if valid.all():
        finite = costs.copy()
    elif not valid.any():
        return []
    else:
        r = min(costs.shape)
        c = np.abs(costs[valid]).max() + 1
        finite = np.where(valid, costs, 2 * r * c + 1)
    rows, cols = linear_sum_assignment(finite)
    return [(i, j) for i, j in zip(rows.tolist(), cols.tolist()) if valid[i, j]]


@dataclass
class PassCounts:
    """Event counts of one pass (one class, one score threshold) over all scenes."""

    num_frames: int = 0
    matches: int = 0
    switches: int = 0
    false_positives: int = 0
    misses: int = 0
    dist_sum: float = 0.0
    present: dict[int, int] = field(default_factory=dict)  # object -> frames present
    tracked: dict[int, int] = field(default_factory=dict)  # object -> frames matched or switched
    fragmentations: int = 0
    match_scores: list[float] = field(default_factory=list)  # scores of MATCHed hypotheses (first pass)


def run_pass(scenes: list[list[FrameData]], threshold: float | None, collect_scores: bool = False) -> PassCounts:
    """Accumulate events for one class at one score threshold (None = keep every prediction)."""
    out = PassCounts()
    present, tracked = out.present, out.tracked
    last_tracked: dict[int, bool] = {}
    pending: dict[int, bool] = {}
    for frames in scenes:
        pairing: dict[int, int] = {}  # object -> hypothesis of its last match (motmetrics' `m`)
        for fr in frames:
            if threshold is None:
                act = list(range(len(fr.pr_ids)))
            else:
                act = [j for j, s in enumerate(fr.pr_scores) if s >= threshold]
            gt_ids = fr.gt_ids
            if not gt_ids and not act:
                continue
            out.num_frames += 1
            n = len(gt_ids)
            omask = [False] * n
            hmask = {j: False for j in act}
            status = [False] * n  # tracked in this frame
            matched_h: list[int] = []  # columns matched with type MATCH
            if n and act:
                pos = {fr.pr_ids[j]: j for j in act}
                nbr = fr.nbr
                # 1. keep previous pairings that are still admissible
                for i, o in enumerate(gt_ids):
                    h = pairing.get(o)
                    if h is None:
                        continue
                    j = pos.get(h)
                    if j is None or hmask[j]:
                        continue
                    d = nbr[i].get(j)
                    if d is not None:
                        omask[i] = True
                        hmask[j] = True
                        status[i] = True
                        out.matches += 1
                        out.dist_sum += d
                        matched_h.append(j)
                # 2. minimum-distance assignment of the rest
                edges = [(i, j, d) for i in range(n) if not omask[i]
                         for j, d in nbr[i].items() if j in hmask and not hmask[j]]
                if edges:
                    rows = [e[0] for e in edges]
                    cols = [e[1] for e in edges]
                    if len(set(rows)) == len(rows) and len(set(cols)) == len(cols):
                        assigned = edges
                    else:
                        sub = fr.dist[:, act].copy()
                        col_of = {j: k for k, j in enumerate(act)}
                        sub[[i for i in range(n) if omask[i]], :] = np.nan
                        sub[:, [col_of[j] for j in act if hmask[j]]] = np.nan
                        assigned = [(i, act[k], float(sub[i, k])) for i, k in _lsa_like_motmetrics(sub)]
                    for i, j, d in assigned:
                        o = gt_ids[i]
                        h = fr.pr_ids[j]
                        prev = pairing.get(o)
                        if prev is not None and prev != h:
                            out.switches += 1
                        else:
                            out.matches += 1
                            matched_h.append(j)
                        out.dist_sum += d
                        pairing[o] = h
                        omask[i] = True
                        hmask[j] = True
                        status[i] = True
            # 3./4. misses and false positives; per-object bookkeeping for MT/ML/FRAG
            out.false_positives += sum(1 for j in act if not hmask[j])
            for i, o in enumerate(gt_ids):
                present[o] = present.get(o, 0) + 1
                if status[i]:
                    tracked[o] = tracked.get(o, 0) + 1
                    if pending.get(o):
                        out.fragmentations += 1
                        pending[o] = False
                    last_tracked[o] = True
                else:
                    out.misses += 1
                    if last_tracked.get(o):
                        pending[o] = True
                    last_tracked[o] = False
            if collect_scores:
                out.match_scores.extend(fr.pr_scores[j] for j in matched_h)
    return out
