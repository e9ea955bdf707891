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
    pos: dict[int, int]  # hypothesis id -> column
    edges: list[tuple[int, int, float]]  # every admissible (row, column, distance), row-major
    simple: bool  # no row and no column has two admissible partners: matching needs no solver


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
        return FrameData(gt_ids, pr_ids, pr_scores, None, [{} for _ in range(n)], {h: j for j, h in enumerate(pr_ids)},
                         [], True)
    d = pairwise_distances(gt_xy, pr_xy)
    d[d >= dist_th] = np.nan
    nbr: list[dict[int, float]] = [{} for _ in range(n)]
    ii, jj = np.nonzero(np.isfinite(d))
    edges = list(zip(ii.tolist(), jj.tolist(), d[ii, jj].tolist()))
    for i, j, v in edges:
        nbr[i][j] = v
    simple = len(set(ii.tolist())) == len(edges) and len(set(jj.tolist())) == len(edges)
    return FrameData(gt_ids, pr_ids, pr_scores, d, nbr, {h: j for j, h in enumerate(pr_ids)}, edges, simple)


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
    present: list[int] = field(default_factory=list)  # per object: frames present
    tracked: list[int] = field(default_factory=list)  # per object: frames matched or switched
    fragmentations: int = 0
    match_scores: list[float] = field(default_factory=list)  # scores of MATCHed hypotheses (first pass)


def run_pass(scenes: list[list[FrameData]], threshold: float | None, num_objects: int,
             collect_scores: bool = False) -> PassCounts:
    """Accumulate events for one class at one score threshold (None = keep every prediction).

    Objects are ``0 .. num_objects-1``."""
    out = PassCounts()
    present = [0] * num_objects
    tracked = [0] * num_objects
    last_tracked = [False] * num_objects
    pending = [False] * num_objects
    matches = switches = fps = misses = frag = n_frames = 0
    dist_sum = 0.0
    scores_out = out.match_scores
    for frames in scenes:
        pairing: dict[int, int] = {}  # object -> hypothesis of its last match (motmetrics' `m`)
        for fr in frames:
            scores = fr.pr_scores
            if threshold is None:
                taken = [False] * len(scores)
                n_act = len(scores)
            else:
                taken = [s < threshold for s in scores]  # True = not available (inactive or claimed)
                n_act = taken.count(False)
            gt_ids = fr.gt_ids
            n = len(gt_ids)
            if not n and not n_act:
                continue
            n_frames += 1
            status = [False] * n
            claimed = 0
            if n and n_act and fr.simple:
                # Disjoint admissible pairs: steps 1 and 2 both pair each active one (unique optimum).
                pr_ids = fr.pr_ids
                for i, j, d in fr.edges:
                    if taken[j]:
                        continue
                    o = gt_ids[i]
                    h = pr_ids[j]
                    prev = pairing.get(o)
                    if prev is not None and prev != h:
                        switches += 1
                    else:
                        matches += 1
                        if collect_scores:
                            scores_out.append(scores[j])
                    dist_sum += d
                    pairing[o] = h
                    status[i] = True
                    claimed += 1
            elif n and n_act:
                pos = fr.pos
                nbr = fr.nbr
                # 1. keep previous pairings that are still admissible
                if pairing:
                    for i, o in enumerate(gt_ids):
                        h = pairing.get(o)
                        if h is None:
                            continue
                        j = pos.get(h)
                        if j is None or taken[j]:
                            continue
                        d = nbr[i].get(j)
                        if d is not None:
                            taken[j] = True
                            status[i] = True
                            claimed += 1
                            matches += 1
                            dist_sum += d
                            if collect_scores:
                                scores_out.append(scores[j])
                # 2. minimum-distance assignment of the rest
                edges = [(i, j, d) for i in range(n) if not status[i]
                         for j, d in nbr[i].items() if not taken[j]]
                if edges:
                    rows = {e[0] for e in edges}
                    cols = {e[1] for e in edges}
                    if len(rows) == len(edges) and len(cols) == len(edges):
                        assigned = edges
                    else:
                        act = [j for j, s in enumerate(scores) if threshold is None or s >= threshold]
                        sub = fr.dist[:, act].copy()
                        sub[[i for i in range(n) if status[i]], :] = np.nan
                        sub[:, [k for k, j in enumerate(act) if taken[j]]] = np.nan
                        assigned = [(i, act[k], float(sub[i, k])) for i, k in _lsa_like_motmetrics(sub)]
                    pr_ids = fr.pr_ids
                    for i, j, d in assigned:
                        o = gt_ids[i]
                        h = pr_ids[j]
                        prev = pairing.get(o)
                        if prev is not None and prev != h:
                            switches += 1
                        else:
                            matches += 1
                            if collect_scores:
                                scores_out.append(scores[j])
                        dist_sum += d
                        pairing[o] = h
                        taken[j] = True
                        status[i] = True
                        claimed += 1
            # 3./4. misses and false positives; per-object bookkeeping for MT/ML/FRAG
            fps += n_act - claimed
            for i, o in enumerate(gt_ids):
                present[o] += 1
                if status[i]:
                    tracked[o] += 1
                    if pending[o]:
                        frag += 1
                        pending[o] = False
                    last_tracked[o] = True
                else:
                    misses += 1
                    if last_tracked[o]:
                        pending[o] = True
                    last_tracked[o] = False
    out.num_frames, out.matches, out.switches = n_frames, matches, switches
    out.false_positives, out.misses, out.dist_sum, out.fragmentations = fps, misses, dist_sum, frag
    out.present, out.tracked = present, tracked
    return out
