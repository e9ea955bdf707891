"""Track management around the model's transport plan: gating, the dustbin-aware one-to-one
assignment, the geometric second stage and birth suppression (numpy, one frame, unpadded rows).

The plan ``P [M+1, N+1]`` is a probability matrix with the dustbins last: ``P[i, N]`` is the mass
tracklet ``i`` gives to "no proposal" (it was lost), ``P[M, j]`` the mass proposal ``j`` gives to
"no tracklet" (a birth or a false positive).
"""

from __future__ import annotations

import numpy as np
from scipy.optimize import linear_sum_assignment

_BIG = 1e9
_TINY = 1e-12


def centre_gate(trk_xy: np.ndarray, det_xy: np.ndarray, gate_m: np.ndarray) -> np.ndarray:
    """``[M, N]`` bool: proposal ``j`` lies within ``gate_m[i]`` metres (xy) of where tracklet ``i`` is
    predicted now (``trk_xy [M, 2]``, ``det_xy [N, 2]``, ``gate_m [M]``)."""
    d = np.linalg.norm(trk_xy[:, None, :2] - det_xy[None, :, :2], axis=-1)
    return d < gate_m[:, None]


def dustbin_assignment(plan: np.ndarray, allowed: np.ndarray, min_prob: float) -> tuple[np.ndarray, np.ndarray]:
    """One-to-one matches from a plan with dustbins.

    A pair ``(i, j)`` is a candidate when ``allowed[i, j]``, ``P[i, j] >= min_prob`` and ``P[i, j]``
    exceeds both dustbin masses ``P[i, N]`` and ``P[M, j]`` (so a pair never wins where the plan itself
    prefers the tracklet lost or the proposal new). Among candidates the matching maximises the
    log-likelihood of the whole frame, each tracklet and proposal left over paying its dustbin's
    ``-log P`` (Hungarian on the usual augmented ``(M+N) x (N+M)`` cost matrix, restricted to the rows
    and columns that have a candidate). Returns ``(rows, cols)`` int64, rows ascending.
    """
    m, n = plan.shape[0] - 1, plan.shape[1] - 1
    empty = np.zeros(0, np.int64), np.zeros(0, np.int64)
    if m == 0 or n == 0:
        return empty
    p = plan[:m, :n]
    cand = allowed & (p >= min_prob) & (p > plan[:m, n:n + 1]) & (p > plan[m:m + 1, :n])
    rows = np.flatnonzero(cand.any(1))
    cols = np.flatnonzero(cand.any(0))
    if rows.size == 0:
        return empty
    r, c = rows.size, cols.size
    cost = np.full((r + c, c + r), _BIG)
    sub = cand[np.ix_(rows, cols)]
    cost[:r, :c] = np.where(sub, -np.log(np.maximum(p[np.ix_(rows, cols)], _TINY)), _BIG)
    cost[np.arange(r), c + np.arange(r)] = -np.log(np.maximum(plan[rows, n], _TINY))
    cost[r + np.arange(c), np.arange(c)] = -np.log(np.maximum(plan[m, cols], _TINY))
    cost[r:, c:] = 0.0
    ri, ci = linear_sum_assignment(cost)
    keep = (ri < r) & (ci < c)
    ri, ci = ri[keep], ci[keep]
    keep = sub[ri, ci]
    return rows[ri[keep]].astype(np.int64), cols[ci[keep]].astype(np.int64)


def gated_nearest(trk_xy: np.ndarray, det_xy: np.ndarray, trk_cls: np.ndarray, det_cls: np.ndarray,
                  gate_m: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """Second stage: same-class Hungarian on centre distance, pairs at or beyond ``gate_m[i]`` never
    matched (``trk_xy [M, 2]`` predicted positions now, ``gate_m [M]``). Returns ``(rows, cols)``."""
    if trk_xy.shape[0] == 0 or det_xy.shape[0] == 0:
        return np.zeros(0, np.int64), np.zeros(0, np.int64)
    d = np.linalg.norm(trk_xy[:, None, :2] - det_xy[None, :, :2], axis=-1)
    ok = (d < gate_m[:, None]) & (trk_cls[:, None] == det_cls[None, :])
    rows = np.flatnonzero(ok.any(1))
    cols = np.flatnonzero(ok.any(0))
    if rows.size == 0:
        return np.zeros(0, np.int64), np.zeros(0, np.int64)
    sub_ok = ok[np.ix_(rows, cols)]
    ri, ci = linear_sum_assignment(np.where(sub_ok, d[np.ix_(rows, cols)], _BIG))
    keep = sub_ok[ri, ci]
    return rows[ri[keep]].astype(np.int64), cols[ci[keep]].astype(np.int64)


def occupied(det_xy: np.ndarray, det_cls: np.ndarray, trk_xy: np.ndarray, trk_cls: np.ndarray,
             radius_m: np.ndarray) -> np.ndarray:
    """``[N]`` bool: a track of the proposal's class already stands within ``radius_m[j]`` of it (no
    birth there: it would be a duplicate of a live or coasted track)."""
    if trk_xy.shape[0] == 0 or det_xy.shape[0] == 0:
        return np.zeros(det_xy.shape[0], bool)
    d = np.linalg.norm(det_xy[:, None, :2] - trk_xy[None, :, :2], axis=-1)
    return ((d < radius_m[:, None]) & (det_cls[:, None] == trk_cls[None, :])).any(1)
