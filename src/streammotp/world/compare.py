"""Compare two detection files on the same GT, figure by figure, with a pass / fail rule per figure.

Matching is the devkit's (``nuscenes.eval.detection.algo.accumulate``): GT boxes of the 7 tracking
classes and detections are kept inside the class's evaluation range (50 m for vehicles, 40 m for
pedestrians and cycles, xy distance to the LIDAR_TOP ego pose) and GT with lidar + radar points > 0;
per sample and class, detections in descending score each take the nearest unmatched GT box closer
than 2 m. A detection that takes one is a true positive (TP), any other in range a false positive (FP).
An FP is a *duplicate* when a GT box of its own class lies within 2 m (that box was necessarily taken
by a higher-scoring detection), else a *confusion* of the nearest GT box of another tracking class
within 2 m, else clutter.

Figures (range bins are the GT box's distance to the ego): boxes per sample (every tracking-class box
of the file, any range; also per class); recall per class and range bin; FPs per sample by score bin;
the KS distance between the two files' TP scores (also per range bin) and FP scores; centre, size
(1 - IoU of the aligned boxes, the devkit's scale error) and yaw errors of TPs per range bin, mean and
p90 (centre errors only on samples whose frame correction was fitted, when the caller names them);
the share of TPs whose heading is flipped (|wrapped difference| > pi/2); duplicates per TP;
confusions per GT box of each class.

The yaw error is folded, ``min(e, pi - e)`` of the devkit's orientation error ``e``: flips are their
own figure. Unfolded, a p90 falls in the gap between heading noise (< 0.5 rad) and flips (~pi) where
the real files' error distribution is nearly empty, so it jumps by radians with a change of half a
percent in the flip share, and no file could be judged on it.

Judging: a figure computed over fewer than ``MIN_POPULATION`` items is reported, not judged (for a
count the larger side's items, for a rate or an error statistic the smaller side's); a rate whose
reference is below ``SMALL_RATE`` passes within ``SMALL_RATE_TOL`` absolute; a KS distance passes at
``<= KS_TOL``; every other judged figure passes within ``REL_TOL`` of the reference.
"""

from __future__ import annotations

from dataclasses import dataclass, field

import numpy as np

from streammotp.data.detections import FrameDetections
from streammotp.data.tables import Dataroot
from streammotp.nusc.classes import TRACKING_CLASS_RANGE_M, TRACKING_CLASSES
from streammotp.nusc.geometry import MATCH_DIST_M, wrap_angle

RANGE_BINS_M: tuple[tuple[float, float], ...] = ((0.0, 20.0), (20.0, 30.0), (30.0, 50.0))
SCORE_BINS: tuple[tuple[float, float], ...] = ((0.0, 0.1), (0.1, 0.2), (0.2, 0.3), (0.3, 0.5), (0.5, 0.7),
                                               (0.7, 1.01))
MIN_POPULATION = 30
SMALL_RATE = 0.05
SMALL_RATE_TOL = 0.01
REL_TOL = 0.20
KS_TOL = 0.15
_CLASS_RANGE = np.asarray([TRACKING_CLASS_RANGE_M[c] for c in TRACKING_CLASSES])


def range_bin_name(b: tuple[float, float]) -> str:
    return f"{b[0]:g}-{b[1]:g}m"


def score_bin_name(b: tuple[float, float]) -> str:
    return f"{b[0]:.1f}-{min(b[1], 1.0):.1f}"


@dataclass
class Matched:
    """Per-box outcome of matching one detection file against the GT, flattened over samples."""

    samples: int = 0
    draws: int = 1                                    # files pooled into this record
    boxes_per_class: np.ndarray = field(default_factory=lambda: np.zeros(len(TRACKING_CLASSES), np.int64))
    gt_cls: list = field(default_factory=list)        # per GT box in range
    gt_dist: list = field(default_factory=list)
    gt_hit: list = field(default_factory=list)
    gt_confused: list = field(default_factory=list)   # an FP of another class is nearest within 2 m
    tp_dist: list = field(default_factory=list)       # per TP (GT box's distance)
    tp_score: list = field(default_factory=list)
    tp_centre: list = field(default_factory=list)     # NaN on samples whose centre errors are not used
    tp_size: list = field(default_factory=list)
    tp_yaw: list = field(default_factory=list)       # |wrapped difference| in [0, pi]
    fp_score: list = field(default_factory=list)      # per FP in range
    fp_kind: list = field(default_factory=list)       # 0 clutter, 1 duplicate, 2 confusion
    fp_cls: list = field(default_factory=list)
    fp_dist: list = field(default_factory=list)
    fp_gt_cls: list = field(default_factory=list)     # class of the confused GT box (-1 unless a confusion)
    tp_cls: list = field(default_factory=list)

    def merged(self, other: "Matched") -> "Matched":
        """Both files' boxes together (e.g. several draws of one profile on the same GT)."""
        out = Matched(samples=self.samples + other.samples, draws=self.draws + other.draws,
                      boxes_per_class=self.boxes_per_class + other.boxes_per_class)
        for k, v in self.__dict__.items():
            if isinstance(v, list):
                setattr(out, k, v + getattr(other, k))
        return out

    def arrays(self) -> dict[str, np.ndarray]:
        return {k: np.asarray(v) for k, v in self.__dict__.items() if isinstance(v, list)}


def _scale_error(a: np.ndarray, b: np.ndarray) -> np.ndarray:
    """1 - IoU of boxes of sizes a, b [n, 3] sharing centre and heading (the devkit's scale_iou)."""
    inter = np.prod(np.minimum(a, b), axis=1)
    return 1.0 - inter / (np.prod(a, axis=1) + np.prod(b, axis=1) - inter)


def match(dataroot: Dataroot, detections: dict[str, FrameDetections], samples: list[str],
          centre_samples: set[str] | None = None) -> Matched:
    """Match ``detections`` against the dataroot's GT on ``samples``; centre errors only on
    ``centre_samples`` (all samples when None)."""
    where = dataroot.sample_index()
    out = Matched()
    for token in samples:
        si, fi = where[token]
        sc = dataroot.scenes[si]
        ego = sc.ego[fi]
        a = np.flatnonzero((sc.ann_frame == fi) & (sc.ann_pts > 0))
        g_cls = sc.instance_cls[sc.ann_inst[a]]
        g_xy = sc.ann_xyz[a, :2]
        g_dist = np.hypot(g_xy[:, 0] - ego[0], g_xy[:, 1] - ego[1])
        keep = g_dist < _CLASS_RANGE[g_cls]
        g_cls, g_xy, g_dist = g_cls[keep], g_xy[keep], g_dist[keep]
        g_wlh, g_yaw = sc.ann_wlh[a[keep]].astype(np.float64), sc.ann_yaw[a[keep]]
        det = detections.get(token) or FrameDetections.empty()
        out.samples += 1
        out.boxes_per_class += np.bincount(det.cls, minlength=len(TRACKING_CLASSES))
        d_xy = det.xyz[:, :2]
        d_dist = np.hypot(d_xy[:, 0] - ego[0], d_xy[:, 1] - ego[1])
        d_in = np.flatnonzero(d_dist < _CLASS_RANGE[det.cls])     # already sorted by descending score
        dist = np.hypot(d_xy[d_in, None, 0] - g_xy[None, :, 0], d_xy[d_in, None, 1] - g_xy[None, :, 1])
        same = det.cls[d_in, None] == g_cls[None, :]
        near = dist < MATCH_DIST_M
        free = np.ones(len(g_cls), bool)
        taken = np.full(len(d_in), -1)
        for k in np.flatnonzero((near & same).any(axis=1)):  # greedy, in descending score
            cand = np.where(same[k] & free, dist[k], np.inf)
            if cand.min() < MATCH_DIST_M:
                taken[k] = j = int(np.argmin(cand))
                free[j] = False
        tp, fp = np.flatnonzero(taken >= 0), np.flatnonzero(taken < 0)
        j, i = taken[tp], d_in[tp]
        out.tp_dist.extend(g_dist[j].tolist())
        out.tp_cls.extend(g_cls[j].tolist())
        out.tp_score.extend(det.score[i].astype(np.float64).tolist())
        use_centre = centre_samples is None or token in centre_samples
        out.tp_centre.extend((dist[tp, j] if use_centre else np.full(len(tp), np.nan)).tolist())
        out.tp_size.extend(_scale_error(det.wlh[i].astype(np.float64), g_wlh[j]).tolist())
        out.tp_yaw.extend(np.abs(wrap_angle(det.yaw[i] - g_yaw[j])).tolist())
        i = d_in[fp]
        out.fp_score.extend(det.score[i].astype(np.float64).tolist())
        out.fp_cls.extend(det.cls[i].tolist())
        out.fp_dist.extend(d_dist[i].tolist())
        dup = (near[fp] & same[fp]).any(axis=1)
        other = near[fp] & ~same[fp]
        conf = ~dup & other.any(axis=1)
        nearest = np.argmin(np.where(other, dist[fp], np.inf), axis=1) if len(g_cls) else np.zeros(len(fp), np.int64)
        out.fp_kind.extend(np.where(dup, 1, np.where(conf, 2, 0)).tolist())
        out.fp_gt_cls.extend(np.where(conf, g_cls[nearest] if len(g_cls) else -1, -1).tolist())
        confused = np.zeros(len(g_cls), bool)
        confused[nearest[conf]] = True
        out.gt_cls.extend(g_cls.tolist())
        out.gt_dist.extend(g_dist.tolist())
        out.gt_hit.extend((~free).tolist())
        out.gt_confused.extend(confused.tolist())
    return out


@dataclass(frozen=True)
class Figure:
    """One measured quantity of one file; ``n`` is the population it is computed over."""

    name: str
    kind: str      # count | rate | value | ks (ks: a sample of values, compared by KS distance)
    value: float
    n: int
    sample: np.ndarray | None = None


def _stat(name: str, x: np.ndarray, how: str) -> Figure:
    x = x[np.isfinite(x)]
    v = float("nan") if x.size == 0 else float(x.mean() if how == "mean" else np.percentile(x, 90))
    return Figure(name, "value", v, int(x.size))


def figures(m: Matched) -> list[Figure]:
    """Every figure of one matched file, in report order."""
    a = m.arrays()
    ns = max(m.samples, 1)
    per_draw = lambda k: int(round(k / m.draws))  # noqa: E731  (a count's population is one file's)
    box = m.boxes_per_class
    figs = [Figure("boxes_per_sample", "count", float(box.sum()) / ns, per_draw(box.sum()))]
    figs += [Figure(f"boxes_per_sample/{c}", "count", float(box[i]) / ns, per_draw(box[i]))
             for i, c in enumerate(TRACKING_CLASSES)]
    gt_cls, gt_dist, hit = a["gt_cls"].astype(np.int64), a["gt_dist"], a["gt_hit"].astype(bool)
    for ci, c in [(-1, "all"), *enumerate(TRACKING_CLASSES)]:
        for b in RANGE_BINS_M:
            sel = (gt_dist >= b[0]) & (gt_dist < b[1]) & ((gt_cls == ci) if ci >= 0 else True)
            n = int(sel.sum())
            value = float(hit[sel].mean()) if n else float("nan")
            figs.append(Figure(f"recall/{c}/{range_bin_name(b)}", "rate", value, n))
    fp_score = a["fp_score"]
    for b in SCORE_BINS:
        k = int(((fp_score >= b[0]) & (fp_score < b[1])).sum())
        figs.append(Figure(f"fp_per_sample/score_{score_bin_name(b)}", "count", k / ns, per_draw(k)))
    tp_dist, tp_score = a["tp_dist"], a["tp_score"]
    figs.append(Figure("score_ks/tp", "ks", float("nan"), len(tp_score), tp_score))
    for b in RANGE_BINS_M:
        s = tp_score[(tp_dist >= b[0]) & (tp_dist < b[1])]
        figs.append(Figure(f"score_ks/tp/{range_bin_name(b)}", "ks", float("nan"), len(s), s))
    figs.append(Figure("score_ks/fp", "ks", float("nan"), len(fp_score), fp_score))
    yaw = a["tp_yaw"]
    errors = {"centre": a["tp_centre"], "size": a["tp_size"], "yaw": np.minimum(yaw, np.pi - yaw)}
    for err, e in errors.items():
        for b in RANGE_BINS_M:
            sel = (tp_dist >= b[0]) & (tp_dist < b[1])
            for how in ("mean", "p90"):
                figs.append(_stat(f"{err}_err_{how}/{range_bin_name(b)}", e[sel], how))
    for b in RANGE_BINS_M:
        flips = yaw[(tp_dist >= b[0]) & (tp_dist < b[1])] > np.pi / 2
        figs.append(Figure(f"yaw_flip_rate/{range_bin_name(b)}", "rate",
                           float(flips.mean()) if flips.size else float("nan"), int(flips.size)))
    kind = a["fp_kind"]
    n_tp = len(tp_score)
    figs.append(Figure("duplicates_per_tp", "rate", float((kind == 1).sum()) / n_tp if n_tp else float("nan"), n_tp))
    conf = a["gt_confused"].astype(bool)
    for ci, c in enumerate(TRACKING_CLASSES):
        sel = gt_cls == ci
        n = int(sel.sum())
        figs.append(Figure(f"confusion/{c}", "rate", float(conf[sel].mean()) if n else float("nan"), n))
    return figs


def ks_distance(x: np.ndarray, y: np.ndarray) -> float:
    """Two-sample Kolmogorov-Smirnov statistic: the largest gap between the empirical CDFs."""
    x, y = np.sort(x), np.sort(y)
    grid = np.concatenate([x, y])
    return float(np.max(np.abs(np.searchsorted(x, grid, side="right") / len(x)
                               - np.searchsorted(y, grid, side="right") / len(y))))


@dataclass(frozen=True)
class Verdict:
    name: str
    reference: float
    candidate: float
    n_reference: int
    n_candidate: int
    judged: bool
    passed: bool | None   # None when not judged
    rule: str

    def as_dict(self) -> dict:
        return dict(self.__dict__)


def judge(ref: Figure, cand: Figure) -> Verdict:
    """Pass / fail of one figure of a candidate file against the reference file's."""
    if ref.kind == "ks":
        ok = ref.n >= MIN_POPULATION and cand.n >= MIN_POPULATION
        ks = ks_distance(ref.sample, cand.sample) if ref.n and cand.n else float("nan")
        return Verdict(ref.name, float("nan"), ks, ref.n, cand.n, ok, (ks <= KS_TOL) if ok else None,
                       f"KS <= {KS_TOL}")
    pop = max(ref.n, cand.n) if ref.kind == "count" else min(ref.n, cand.n)
    ok = pop >= MIN_POPULATION and np.isfinite(ref.value) and np.isfinite(cand.value)
    diff = abs(cand.value - ref.value)
    if ref.kind == "rate" and ref.value < SMALL_RATE:
        rule, passed = f"abs diff <= {SMALL_RATE_TOL}", diff <= SMALL_RATE_TOL + 1e-12
    else:
        rule, passed = f"within {REL_TOL:.0%}", diff <= REL_TOL * abs(ref.value) + 1e-12
    return Verdict(ref.name, ref.value, cand.value, ref.n, cand.n, bool(ok), bool(passed) if ok else None, rule)


def compare(ref: Matched, cand: Matched) -> list[Verdict]:
    return [judge(r, c) for r, c in zip(figures(ref), figures(cand), strict=True)]
