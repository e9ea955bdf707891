"""Frame records of one scene (the keys and shapes of docs/KEYS.md, 'Frame record').

Per keyframe t: the detections (top ``N`` by score), their GT association (same class, xy centre
distance < ``MATCH_DIST_M``, greedy in descending score, each GT box used once), GT past/future of the
associated instance, and the tracklets: the associated detections of t-1 (slot i of ``trk`` at t is
slot i of ``det`` at t-1) with their history of *detected* boxes of the same GT instance, plus (with
``data.tracklets.mode=tracker``) the lost, false-positive and duplicate tracks an online tracker holds.
All arrays are numpy with a leading time axis ``[T, ...]``; :mod:`.store` stacks scenes.
"""

from __future__ import annotations

import zlib
from dataclasses import dataclass

import numpy as np

from streammotp.nusc.geometry import MATCH_DIST_M

from .detections import FrameDetections
from .tables import SceneGT


@dataclass(frozen=True)
class FrameShape:
    max_objects: int  # N = M
    history_len: int  # Th
    future_len: int  # Tf (futures have Tf + 1 steps)


@dataclass(frozen=True)
class TrackletSim:
    """How training tracklets are built (``data.tracklets``): ``previous`` = the matched detections of
    t-1 (the paper's inputs); ``tracker`` = what an online tracker holds (see :func:`_tracklets`)."""

    mode: str = "previous"  # previous: the matched detections of t-1 (paper) | tracker: what an online tracker holds
    max_age: int = 3  # tracker: instances last seen up to this many frames before t-1 are (lost) tracklets
    drop_prob: float = 0.1  # tracker: a matched detection is hidden from the tracks with this probability (extra misses)
    fp_prob: float = 1.0  # tracker: false positives of t-1 scoring >= fp_score become tracklets (labelled dustbin) ...
    fp_score: float = 0.3
    dup_prob: float = 0.1  # tracker: a track seen at t-1 keeps a stale twin at its previous box (labelled dustbin)
    seed: int = 0

    def __post_init__(self) -> None:
        if self.mode not in ("previous", "tracker"):
            raise ValueError(f"data.tracklets.mode={self.mode!r}; expected previous or tracker")
        if self.max_age < 0:
            raise ValueError(f"data.tracklets.max_age must be >= 0, got {self.max_age}")
        for name in ("drop_prob", "fp_prob", "dup_prob"):
            if not 0.0 <= getattr(self, name) <= 1.0:
                raise ValueError(f"data.tracklets.{name} must be in [0, 1], got {getattr(self, name)}")

    def effective(self) -> "TrackletSim":
        """``previous`` as the tracker mode's special case (no age, drops, false positives or twins)."""
        if self.mode == "previous":
            return TrackletSim("tracker", 0, 0.0, 0.0, 0.0, 0.0, 0)
        return self


@dataclass
class SceneCounts:
    dropped_over_max: int = 0  # detections beyond max_objects (lowest scores)
    detections: int = 0  # kept detections
    matched: int = 0  # detections associated to a GT box
    gt_boxes: int = 0  # tracking-class GT boxes


def associate(det: FrameDetections, gt_xy: np.ndarray, gt_cls: np.ndarray) -> np.ndarray:
    """Greedy association; ``det`` sorted by descending score. Returns [n] index into the GT rows or -1."""
    n, g = len(det), len(gt_cls)
    out = np.full(n, -1, dtype=np.int64)
    if n == 0 or g == 0:
        return out
    dist = np.linalg.norm(det.xyz[:, None, :2] - gt_xy[None, :, :], axis=-1)
    dist[det.cls[:, None] != gt_cls[None, :]] = np.inf
    dist[dist >= MATCH_DIST_M] = np.inf
    for j in range(n):
        k = int(np.argmin(dist[j]))
        if np.isfinite(dist[j, k]):
            out[j] = k
            dist[:, k] = np.inf
    return out


def build_scene(scene: SceneGT, dets: list[FrameDetections], shape: FrameShape,
                sim: TrackletSim | None = None) -> tuple[dict, SceneCounts]:
    """Records of every keyframe of ``scene``: nested dict of arrays ``[T, ...]`` (keys as in KEYS.md).

    ``sim`` (default: the paper's inputs) says how the training tracklets are built; its random draws
    are seeded by ``sim.seed`` and the scene name, so a scene's records do not depend on which other
    scenes are loaded."""
    sim = sim or TrackletSim()
    rng = np.random.default_rng([sim.seed, zlib.crc32(scene.name.encode())])
    T, N, Th, Tf = scene.num_frames, shape.max_objects, shape.history_len, shape.future_len
    I = len(scene.instance_tokens)
    counts = SceneCounts(gt_boxes=len(scene.ann_frame))
    t_sec = (scene.timestamps_us - scene.timestamps_us[0]).astype(np.float64) / 1e6

    # GT grid with padding: row I is a dummy instance, time offset Th so t - Th + s >= 0.
    pad = Th + Tf + 2
    gt_xy = np.zeros((I + 1, T + pad, 2))
    gt_ok = np.zeros((I + 1, T + pad), dtype=bool)
    gt_xy[scene.ann_inst, scene.ann_frame + Th] = scene.ann_xyz[:, :2]
    gt_ok[scene.ann_inst, scene.ann_frame + Th] = True

    det = {
        "mask": np.zeros((T, N), bool), "xyz": np.zeros((T, N, 3)), "wlh": np.zeros((T, N, 3), np.float32),
        "yaw": np.zeros((T, N)), "vel": np.zeros((T, N, 2), np.float32), "cls": np.zeros((T, N), np.int64),
        "score": np.zeros((T, N), np.float32), "gt_inst": np.full((T, N), -1, np.int64),
    }
    for t in range(T):
        d = dets[t]
        if len(d) > N:
            counts.dropped_over_max += len(d) - N
            d = FrameDetections(d.xyz[:N], d.wlh[:N], d.yaw[:N], d.vel[:N], d.cls[:N], d.score[:N])
        n = len(d)
        counts.detections += n
        rows = np.flatnonzero(scene.ann_frame == t)
        match = associate(d, scene.ann_xyz[rows, :2], scene.instance_cls[scene.ann_inst[rows]])
        inst = np.where(match >= 0, scene.ann_inst[rows][np.maximum(match, 0)] if len(rows) else -1, -1)
        counts.matched += int((inst >= 0).sum())
        det["mask"][t, :n] = True
        det["xyz"][t, :n], det["wlh"][t, :n], det["yaw"][t, :n] = d.xyz, d.wlh, d.yaw
        det["vel"][t, :n], det["cls"][t, :n], det["score"][t, :n] = d.vel, d.cls, d.score
        det["gt_inst"][t, :n] = inst

    g = np.where(det["gt_inst"] >= 0, det["gt_inst"], I)  # [T, N], dummy row for unmatched
    tt = np.arange(T)[:, None, None]
    fut_idx = tt + Th + 1 + np.arange(Tf + 1)[None, None, :]  # t+1 .. t+Tf+1
    past_idx = tt + np.arange(Th)[None, None, :]  # t-Th .. t-1
    det["gt_future"] = gt_xy[g[..., None], fut_idx]
    det["gt_future_mask"] = gt_ok[g[..., None], fut_idx]
    det["gt_past"] = gt_xy[g[..., None], past_idx]
    det["gt_past_mask"] = gt_ok[g[..., None], past_idx]

    trk = _tracklets(det, gt_xy, gt_ok, t_sec, shape, sim.effective(), rng)
    frame = {
        "scene_id": np.zeros(T, np.int64),
        "frame_idx": np.arange(T, dtype=np.int64),
        "sample_idx": np.zeros(T, np.int64),
        "is_init": (np.arange(T) == 0)[:, None],
        "timestamp": t_sec,
        "ego": scene.ego.astype(np.float64),
        "det": det,
        "trk": trk,
    }
    return frame, counts


def _tracklets(det, gt_xy, gt_ok, t_sec, shape: FrameShape, sim: TrackletSim, rng: np.random.Generator) -> dict:
    """trk at t: the tracks a tracker holds after frame t-1 (zeros and mask False at t = 0).

    Every instance whose last *visible* detection (a matched detection not hidden by ``drop_prob``) is
    at most ``max_age`` frames before t-1 is a tracklet at that box and its real time (a lost track
    when older than t-1); its label ``gt_inst`` is the instance. With ``fp_prob``, false-positive
    detections of t-1 scoring at least ``fp_score`` are tracklets too, and with ``dup_prob`` a track
    seen at t-1 keeps a stale twin at its previous visible box: both labelled -1 (the dustbin). Slot i
    of a tracklet seen at t-1 is its detection's slot i at t-1; the rest fill the free slots, most
    recent first (what does not fit is left out). ``previous`` mode (the paper's inputs) is the
    special case with no age, no drops and no false positives.
    """
    T, N = det["mask"].shape
    Th, Tf = shape.history_len, shape.future_len
    I = gt_ok.shape[0] - 1
    inst = det["gt_inst"]
    tp = det["mask"] & (inst >= 0)
    visible = tp & (rng.random((T, N)) >= sim.drop_prob) if sim.drop_prob > 0 else tp
    vis_slot = np.full((I + 1, T), -1, np.int64)  # the visible detection of each instance per frame
    ft, fn = np.nonzero(visible)
    vis_slot[inst[ft, fn], ft] = fn
    seen_f = np.where(vis_slot[:I] >= 0, np.arange(T)[None], -1)
    last_upto = np.maximum.accumulate(seen_f, axis=1) if T else seen_f  # [I, T]: last visible frame <= f

    out = {
        "mask": np.zeros((T, N), bool), "id": np.full((T, N), -1, np.int64), "gt_inst": np.full((T, N), -1, np.int64),
        "xyz": np.zeros((T, N, 3)), "wlh": np.zeros((T, N, 3), np.float32), "yaw": np.zeros((T, N)),
        "vel": np.zeros((T, N, 2), np.float32), "cls": np.zeros((T, N), np.int64), "score": np.zeros((T, N), np.float32),
        "t": np.zeros((T, N)), "hist_xy": np.zeros((T, N, Th, 2)), "hist_yaw": np.zeros((T, N, Th)),
        "hist_t": np.zeros((T, N, Th)), "hist_mask": np.zeros((T, N, Th), bool),
        "gt_future": np.zeros((T, N, Tf + 1, 2)), "gt_future_mask": np.zeros((T, N, Tf + 1), bool),
    }
    for t in range(1, T):
        p = t - 1
        # (instance or -1, source frame, source slot, label, id) of every tracklet at t, in slot priority order
        fresh = np.flatnonzero(visible[p])
        rows = [(inst[p, fresh], np.full(fresh.size, p), fresh, inst[p, fresh], inst[p, fresh])]
        if sim.max_age > 0:
            last = last_upto[:, p]
            lost = np.flatnonzero((last >= 0) & (last < p) & (p - last <= sim.max_age))
            lost = lost[np.argsort(-last[lost], kind="stable")]
            rows.append((lost, last[lost], vis_slot[lost, last[lost]], lost, lost))
        if sim.fp_prob > 0:
            fp = np.flatnonzero(det["mask"][p] & (inst[p] < 0) & (det["score"][p] >= sim.fp_score))
            fp = fp[rng.random(fp.size) < sim.fp_prob]
            rows.append((np.full(fp.size, -1), np.full(fp.size, p), fp, np.full(fp.size, -1), I + p * N + fp))
        if sim.dup_prob > 0 and fresh.size and p > 0:
            i = inst[p, fresh]
            before = last_upto[i, p - 1]
            twin = (before >= 0) & (p - before <= sim.max_age + 1) & (rng.random(i.size) < sim.dup_prob)
            i, before = i[twin], before[twin]
            rows.append((i, before, vis_slot[i, before], np.full(i.size, -1), I + T * N + i))
        own = np.concatenate([r[1] for r in rows]) == p
        src_i, src_f, src_n, label, ids = (np.concatenate([r[k] for r in rows]) for k in range(5))
        slot = np.full(src_n.size, -1, np.int64)
        slot[own] = src_n[own]
        free = np.setdiff1d(np.arange(N), slot[own])
        rest = np.flatnonzero(~own)[: free.size]
        slot[rest] = free[: rest.size]
        k = slot >= 0
        src_i, src_f, src_n, label, ids, slot = src_i[k], src_f[k], src_n[k], label[k], ids[k], slot[k]
        o = {name: out[name][t] for name in out}
        o["mask"][slot] = True
        o["id"][slot], o["gt_inst"][slot] = ids, label
        for name in ("xyz", "wlh", "yaw", "vel", "cls", "score"):
            o[name][slot] = det[name][src_f, src_n]
        o["t"][slot] = t_sec[src_f]
        # history: the instance's visible detections at frames f-Th+1 .. f (a false positive: its own box)
        hf = src_f[:, None] - Th + 1 + np.arange(Th)[None]  # [n, Th]
        hs = np.where(hf >= 0, vis_slot[np.where(src_i >= 0, src_i, I)[:, None], np.maximum(hf, 0)], -1)
        hs[:, -1] = src_n
        ok = hs >= 0
        hf_safe, hs_safe = np.maximum(hf, 0), np.maximum(hs, 0)
        o["hist_xy"][slot] = np.where(ok[..., None], det["xyz"][hf_safe, hs_safe, :2], 0.0)
        o["hist_yaw"][slot] = np.where(ok, det["yaw"][hf_safe, hs_safe], 0.0)
        o["hist_t"][slot] = np.where(ok, t_sec[hf_safe], 0.0)
        o["hist_mask"][slot] = ok
        # the tracklet branch's targets: GT at f+1 ... f+Tf+1 (grid column f + Th + 1 ...)
        gi = np.where(src_i >= 0, src_i, I)
        fut = src_f[:, None] + Th + 1 + np.arange(Tf + 1)[None]
        o["gt_future"][slot] = gt_xy[gi[:, None], fut]
        o["gt_future_mask"][slot] = gt_ok[gi[:, None], fut]
    return out
