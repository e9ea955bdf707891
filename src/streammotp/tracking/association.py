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


def bev_corners(xy: np.ndarray, wl: np.ndarray, yaw: np.ndarray) -> np.ndarray:
    """Corners [n, 4, 2] of rotated boxes (centre xy, width w across and length l along the heading)."""
    half_l, half_w = wl[:, 1] / 2.0, wl[:, 0] / 2.0
    local = np.stack([np.stack([half_l, half_w], -1), np.stack([-half_l, half_w], -1),
                      np.stack([-half_l, -half_w], -1), np.stack([half_l, -half_w], -1)], axis=1)
    c, s = np.cos(yaw)[:, None], np.sin(yaw)[:, None]
    return np.stack([c * local[..., 0] - s * local[..., 1], s * local[..., 0] + c * local[..., 1]], -1) + xy[:, None, :2]


def giou(a_xy: np.ndarray, a_wl: np.ndarray, a_yaw: np.ndarray, b_xy: np.ndarray, b_wl: np.ndarray,
         b_yaw: np.ndarray, pairs: np.ndarray | None = None) -> np.ndarray:
    """Generalized IoU of rotated footprints (bird's-eye view), [n] x [m] -> [n, m]: intersection over
    union minus the share of the pair's convex hull that neither covers; -1 where ``pairs [n, m]`` is False."""
    import shapely

    n, m = len(a_xy), len(b_xy)
    out = np.full((n, m), -1.0)
    ii, jj = np.nonzero(np.ones((n, m), bool) if pairs is None else pairs)
    if ii.size == 0:
        return out
    ca, cb = bev_corners(a_xy, a_wl, a_yaw), bev_corners(b_xy, b_wl, b_yaw)
    inter = shapely.area(shapely.intersection(shapely.polygons(ca)[ii], shapely.polygons(cb)[jj]))
    hull = shapely.area(shapely.convex_hull(shapely.multipoints(np.concatenate([ca[ii], cb[jj]], axis=1))))
    union = (a_wl[ii, 0] * a_wl[ii, 1]).astype(np.float64) + b_wl[jj, 0] * b_wl[jj, 1] - inter
    out[ii, jj] = inter / np.maximum(union, 1e-9) - (hull - union) / np.maximum(hull, 1e-9)
    return out


def giou_candidates(a_xy: np.ndarray, a_wl: np.ndarray, b_xy: np.ndarray, b_wl: np.ndarray,
                    giou_min: np.ndarray) -> np.ndarray:
    """[n, m] bool: pairs whose GIoU can exceed ``giou_min [n]`` (> -1), so the others need no polygons.

    Disjoint footprints have GIoU = U / C - 1, and their hull holds the trapezoid between the inscribed
    discs' diameters across the centre line, so C >= d (r_a + r_b): beyond d = (A_a + A_b) / ((1 + g)
    (r_a + r_b)) a pair cannot reach g."""
    d = center_distance(a_xy, b_xy)
    ra, rb = a_wl.min(axis=1) / 2.0, b_wl.min(axis=1) / 2.0
    area = (a_wl[:, 0] * a_wl[:, 1])[:, None] + (b_wl[:, 0] * b_wl[:, 1])[None, :]
    reach = area / ((1.0 + giou_min)[:, None] * np.maximum(ra[:, None] + rb[None, :], 1e-3))
    overlap = (np.hypot(a_wl[:, 0], a_wl[:, 1])[:, None] + np.hypot(b_wl[:, 0], b_wl[:, 1])[None, :]) / 2.0
    return d < np.maximum(reach, overlap)


def mahalanobis(pred_xy: np.ndarray, cov_xy: np.ndarray, b_xy: np.ndarray) -> np.ndarray:
    """Mahalanobis distance of detections from each track's predicted centre, [n] x [m] -> [n, m];
    ``cov_xy [n, 2, 2]`` the innovation covariance (the track's predicted covariance + measurement noise)."""
    diff = b_xy[None, :, :2] - pred_xy[:, None, :2]
    inv = np.linalg.inv(cov_xy)
    return np.sqrt(np.maximum(np.einsum("nmi,nij,nmj->nm", diff, inv, diff), 0.0))
