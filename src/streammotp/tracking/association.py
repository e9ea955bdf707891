"""Per-class one-to-one assignment of tracks to detections (Hungarian, gated)."""

from __future__ import annotations

import numpy as np
from scipy.optimize import linear_sum_assignment


def center_distance(a_xy: np.ndarray, b_xy: np.ndarray) -> np.ndarray:
    """Pairwise 2D centre distance, [n,2] x [m,2] -> [n,m]."""
    return np.linalg.norm(a_xy[:, None, :2] - b_xy[None, :, :2], axis=-1)


def hungarian_per_class(cost: np.ndarray, track_cls: np.ndarray, det_cls: np.ndarray,
                        gate: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """Minimum-cost matching inside each class, pairs with cost >= gate[class] never matched.

    cost [n,m]; gate [num_classes] (per class threshold). Returns (track_idx, det_idx) int arrays.
    """
    rows, cols = [], []
    if cost.size == 0:
        return np.zeros(0, np.int64), np.zeros(0, np.int64)
    for c in np.intersect1d(np.unique(track_cls), np.unique(det_cls)):
        ti = np.nonzero(track_cls == c)[0]
        di = np.nonzero(det_cls == c)[0]
        sub = cost[np.ix_(ti, di)]
        g = float(gate[c])
        big = g * 10.0 + 1e6
        r, k = linear_sum_assignment(np.where(sub < g, sub, big))
        ok = sub[r, k] < g
        rows.append(ti[r[ok]])
        cols.append(di[k[ok]])
    if not rows:
        return np.zeros(0, np.int64), np.zeros(0, np.int64)
    return np.concatenate(rows).astype(np.int64), np.concatenate(cols).astype(np.int64)


def greedy_above(score: np.ndarray, threshold: float) -> tuple[np.ndarray, np.ndarray]:
    """One-to-one matches by descending score among entries >= threshold; score [n,m]."""
    n, m = score.shape
    if n == 0 or m == 0:
        return np.zeros(0, np.int64), np.zeros(0, np.int64)
    # Only entries above the threshold can match: sort those (row-major order, so a stable sort keeps
    # ties in flat-index order, as a stable sort of the whole matrix would).
    cand_r, cand_c = np.nonzero(score >= threshold)
    order = np.argsort(-score[cand_r, cand_c], kind="stable")
    used_r = np.zeros(n, bool)
    used_c = np.zeros(m, bool)
    rows, cols = [], []
    for r, c in zip(cand_r[order].tolist(), cand_c[order].tolist()):
        if used_r[r] or used_c[c]:
            continue
        used_r[r] = used_c[c] = True
        rows.append(r)
        cols.append(c)
    return np.asarray(rows, np.int64), np.asarray(cols, np.int64)
