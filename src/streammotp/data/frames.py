"""Frame records of one scene (the keys and shapes of docs/KEYS.md, 'Frame record').

Per keyframe t: the detections (top ``N`` by score), their GT association (same class, xy centre
distance < ``MATCH_DIST_M``, greedy in descending score, each GT box used once), GT past/future of the
associated instance, and the tracklets = the associated detections of t-1 (slot i of ``trk`` at t is
slot i of ``det`` at t-1) with their history of *detected* boxes of the same GT instance.
All arrays are numpy with a leading time axis ``[T, ...]``; :mod:`.store` stacks scenes.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from .detections import FrameDetections
from .tables import SceneGT

MATCH_DIST_M = 2.0
"""Association gate of the paper's inputs and of the nuScenes evaluation (centre distance, metres)."""


@dataclass(frozen=True)
class FrameShape:
    max_objects: int  # N = M
    history_len: int  # Th
    future_len: int  # Tf (futures have Tf + 1 steps)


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


def build_scene(scene: SceneGT, dets: list[FrameDetections], shape: FrameShape) -> tuple[dict, SceneCounts]:
    """Records of every keyframe of ``scene``: nested dict of arrays ``[T, ...]`` (keys as in KEYS.md)."""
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
    slot_of_inst = np.full((I + 1, T + pad), -1, dtype=np.int64)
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
        slot_of_inst[inst[inst >= 0], t + Th] = np.flatnonzero(inst >= 0)

    g = np.where(det["gt_inst"] >= 0, det["gt_inst"], I)  # [T, N], dummy row for unmatched
    tt = np.arange(T)[:, None, None]
    fut_idx = tt + Th + 1 + np.arange(Tf + 1)[None, None, :]  # t+1 .. t+Tf+1
    past_idx = tt + np.arange(Th)[None, None, :]  # t-Th .. t-1
    det["gt_future"] = gt_xy[g[..., None], fut_idx]
    det["gt_future_mask"] = gt_ok[g[..., None], fut_idx]
    det["gt_past"] = gt_xy[g[..., None], past_idx]
    det["gt_past_mask"] = gt_ok[g[..., None], past_idx]

    trk = _tracklets(det, g, gt_xy, gt_ok, slot_of_inst, t_sec, shape)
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


def _tracklets(det, g, gt_xy, gt_ok, slot_of_inst, t_sec, shape: FrameShape) -> dict:
    """trk at t = associated det slots of t-1 (zeros and mask False at t = 0)."""
    T, N = det["mask"].shape
    Th, Tf = shape.history_len, shape.future_len
    prev = lambda a: np.concatenate([np.zeros_like(a[:1]), a[:-1]], axis=0)  # noqa: E731
    mask = prev(det["mask"] & (det["gt_inst"] >= 0))
    g_prev = np.where(mask, prev(g), gt_ok.shape[0] - 1)  # dummy GT row when no tracklet
    trk = {
        "mask": mask,
        "id": np.where(mask, prev(det["gt_inst"]), -1),
        **{k: np.where(_bcast(mask, det[k]), prev(det[k]), 0).astype(det[k].dtype)
           for k in ("xyz", "wlh", "yaw", "vel", "cls", "score")},
        "t": np.where(mask, np.concatenate([[0.0], t_sec[:-1]])[:, None], 0.0),
    }
    tt = np.arange(T)[:, None, None]
    hist_f = tt - Th + np.arange(Th)[None, None, :]  # frames t-Th .. t-1, shape [T, 1, Th]
    slot = slot_of_inst[g_prev[..., None], hist_f + Th]  # [T, N, Th]
    ok = (slot >= 0) & (hist_f >= 0) & mask[..., None]
    f_safe = np.clip(hist_f, 0, T - 1) * np.ones_like(slot)
    s_safe = np.maximum(slot, 0)
    trk["hist_xy"] = np.where(ok[..., None], det["xyz"][f_safe, s_safe, :2], 0.0)
    trk["hist_yaw"] = np.where(ok, det["yaw"][f_safe, s_safe], 0.0)
    trk["hist_t"] = np.where(ok, t_sec[f_safe], 0.0)
    trk["hist_mask"] = ok
    fut_idx = tt + Th + np.arange(Tf + 1)[None, None, :]  # t .. t+Tf
    trk["gt_future"] = np.where(mask[..., None, None], gt_xy[g_prev[..., None], fut_idx], 0.0)
    trk["gt_future_mask"] = gt_ok[g_prev[..., None], fut_idx] & mask[..., None]
    return trk


def _bcast(mask: np.ndarray, a: np.ndarray) -> np.ndarray:
    return mask.reshape(mask.shape + (1,) * (a.ndim - mask.ndim))
