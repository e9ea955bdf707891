"""Test-made scenes for the model tests: random but plausible windows ``[B, k]`` following docs/KEYS.md.

Objects move as unicycles with random speed and turn rate; the detector misses some, adds noise and a
few false positives; tracklets are built the way KEYS.md says training tracklets are (slot i of trk at
t = slot i of det at t-1, masked to true positives, with the instance's last Th detected boxes).
"""

import math

import numpy as np
import torch
from tensordict import TensorDict

SIZES = {0: (1.9, 4.6, 1.7), 1: (2.5, 7.0, 3.0), 6: (0.7, 0.7, 1.8), 5: (0.6, 1.8, 1.3)}


def _scene(rng: np.random.Generator, k: int, n_inst: int, n_slots: int, th: int, tf: int, p_det: float,
           n_fp: int, origin: tuple[float, float], spread: float) -> list[dict]:
    total = th + 1 + k + tf + 2
    times = np.concatenate([[0.0], np.cumsum(0.5 + rng.uniform(-0.03, 0.03, total - 1))])
    cls = rng.choice(list(SIZES), n_inst)
    pos = np.asarray(origin) + rng.uniform(-spread, spread, (n_inst, 2))
    yaw = rng.uniform(-math.pi, math.pi, n_inst)
    speed = np.where(cls == 6, rng.uniform(0.5, 1.5, n_inst), rng.uniform(0.0, 10.0, n_inst))
    turn = rng.uniform(-0.15, 0.15, n_inst)
    xy = np.zeros((total, n_inst, 2))
    yy = np.zeros((total, n_inst))
    vel = np.zeros((total, n_inst, 2))
    p, h = pos.copy(), yaw.copy()
    for f in range(total):
        if f:
            dt = times[f] - times[f - 1]
            h = h + turn * dt
            p = p + dt * speed[:, None] * np.stack([np.cos(h), np.sin(h)], 1)
        xy[f], yy[f] = p, h
        vel[f] = speed[:, None] * np.stack([np.cos(h), np.sin(h)], 1)
    ego_yaw = rng.uniform(-math.pi, math.pi)
    ego = [np.array([origin[0] + 5.0 * t * math.cos(ego_yaw), origin[1] + 5.0 * t * math.sin(ego_yaw), ego_yaw])
           for t in times]

    dets = []
    for f in range(total):
        seen = np.flatnonzero(rng.random(n_inst) < p_det)
        n = len(seen) + n_fp
        slots = rng.permutation(n_slots)[:n]
        d = {
            "mask": np.zeros(n_slots, bool), "xyz": np.zeros((n_slots, 3)), "wlh": np.ones((n_slots, 3), np.float32),
            "yaw": np.zeros(n_slots), "vel": np.zeros((n_slots, 2), np.float32), "cls": np.zeros(n_slots, np.int64),
            "score": np.zeros(n_slots, np.float32), "gt_inst": np.full(n_slots, -1, np.int64),
        }
        for s, i in zip(slots[: len(seen)], seen):
            d["mask"][s] = True
            d["xyz"][s, :2] = xy[f, i] + rng.normal(0, 0.1, 2)
            d["yaw"][s] = yy[f, i] + rng.normal(0, 0.02)
            d["vel"][s] = vel[f, i] + rng.normal(0, 0.2, 2)
            d["wlh"][s] = SIZES[int(cls[i])]
            d["cls"][s] = cls[i]
            d["score"][s] = rng.uniform(0.5, 1.0)
            d["gt_inst"][s] = i
        for s in slots[len(seen):]:
            d["mask"][s] = True
            d["xyz"][s, :2] = np.asarray(origin) + rng.uniform(-spread, spread, 2)
            d["yaw"][s] = rng.uniform(-math.pi, math.pi)
            d["wlh"][s] = SIZES[0]
            d["score"][s] = rng.uniform(0.1, 0.5)
        dets.append(d)

    frames = []
    for f in range(th + 1, th + 1 + k):
        d, prev = dets[f], dets[f - 1]
        fut = np.zeros((n_slots, tf + 1, 2))
        fmask = np.zeros((n_slots, tf + 1), bool)
        past = np.zeros((n_slots, th, 2))
        for s in np.flatnonzero(d["gt_inst"] >= 0):
            i = d["gt_inst"][s]
            fut[s] = xy[f + 1: f + tf + 2, i]
            fmask[s] = True
            past[s] = xy[f - th: f, i]
        trk_mask = prev["gt_inst"] >= 0
        hist_xy = np.zeros((n_slots, th, 2))
        hist_yaw = np.zeros((n_slots, th))
        hist_t = np.zeros((n_slots, th))
        hist_mask = np.zeros((n_slots, th), bool)
        trk_fut = np.zeros((n_slots, tf + 1, 2))
        for s in np.flatnonzero(trk_mask):
            i = prev["gt_inst"][s]
            found = []
            for g in range(f - 1, -1, -1):
                hit = np.flatnonzero(dets[g]["gt_inst"] == i)
                if len(hit):
                    found.append((g, hit[0]))
                if len(found) == th:
                    break
            for j, (g, hs) in enumerate(found):
                hist_xy[s, th - 1 - j] = dets[g]["xyz"][hs, :2]
                hist_yaw[s, th - 1 - j] = dets[g]["yaw"][hs]
                hist_t[s, th - 1 - j] = times[g]
                hist_mask[s, th - 1 - j] = True
            trk_fut[s] = xy[f: f + tf + 1, i]
        m = trk_mask
        frames.append({
            "scene_id": 0, "frame_idx": f, "sample_idx": f, "is_init": [f == th + 1], "timestamp": times[f],
            "ego": ego[f],
            "det": {**d, "gt_future": fut, "gt_future_mask": fmask, "gt_past": past,
                    "gt_past_mask": np.ones((n_slots, th), bool) & d["mask"][:, None]},
            "trk": {
                "mask": m, "id": np.where(m, prev["gt_inst"], -1), "xyz": prev["xyz"] * m[:, None],
                "wlh": prev["wlh"], "yaw": prev["yaw"] * m, "vel": prev["vel"] * m[:, None], "cls": prev["cls"],
                "score": prev["score"] * m, "t": np.full(n_slots, times[f - 1]) * m,
                "hist_xy": hist_xy, "hist_yaw": hist_yaw, "hist_t": hist_t, "hist_mask": hist_mask,
                "gt_future": trk_fut, "gt_future_mask": m[:, None] & np.ones((1, tf + 1), bool),
            },
        })
    return frames


_DTYPES = {"scene_id": torch.int64, "frame_idx": torch.int64, "sample_idx": torch.int64, "is_init": torch.bool,
           "timestamp": torch.float64, "ego": torch.float64}
_F32 = {"wlh", "vel", "score"}


def _to_td(frames: list[dict]) -> TensorDict:
    def conv(key: str, v, group: str | None):
        if group is None:
            return torch.as_tensor(np.asarray(v), dtype=_DTYPES[key])
        a = np.asarray(v)
        if a.dtype == bool:
            return torch.as_tensor(a)
        if a.dtype == np.int64:
            return torch.as_tensor(a, dtype=torch.int64)
        return torch.as_tensor(a, dtype=torch.float32 if key in _F32 else torch.float64)

    tds = []
    for fr in frames:
        d = {}
        for key, v in fr.items():
            d[key] = {kk: conv(kk, vv, key) for kk, vv in v.items()} if isinstance(v, dict) else conv(key, v, None)
        tds.append(TensorDict(d, batch_size=[]))
    return torch.stack(tds)


def make_window(batch: int = 2, k: int = 4, n_inst: int = 8, n_slots: int = 12, th: int = 4, tf: int = 12,
                seed: int = 0, p_det: float = 0.9, n_fp: int = 1, origin: tuple[float, float] = (1200.0, 800.0),
                spread: float = 30.0) -> TensorDict:
    """A ``[batch, k]`` window of consecutive frames (one simulated scene per row)."""
    rng = np.random.default_rng(seed)
    if n_slots < n_inst + n_fp:
        raise ValueError("n_slots must hold every instance and false positive")
    rows = [_to_td(_scene(rng, k, n_inst, n_slots, th, tf, p_det, n_fp, origin, spread)) for _ in range(batch)]
    return torch.stack(rows)


def _rot(xy: torch.Tensor, theta: float) -> torch.Tensor:
    c, s = math.cos(theta), math.sin(theta)
    return torch.stack([c * xy[..., 0] - s * xy[..., 1], s * xy[..., 0] + c * xy[..., 1]], -1)


def transform_window(td: TensorDict, theta: float, shift: tuple[float, float]) -> TensorDict:
    """The same window with the whole scene (ego included) rotated by ``theta`` and moved by ``shift``."""
    out = td.clone()
    sh = torch.tensor(shift, dtype=torch.float64)

    def pose(key_xy, key_yaw=None, vel=None, xyz=False):
        v = out.get(key_xy)
        if xyz:
            v = v.clone()
            v[..., :2] = _rot(v[..., :2], theta) + sh
        else:
            v = _rot(v, theta) + sh
        out.set(key_xy, v)
        if key_yaw is not None:
            out.set(key_yaw, out.get(key_yaw) + theta)
        if vel is not None:
            out.set(vel, _rot(out.get(vel).double(), theta).float())

    for g in ("det", "trk"):
        pose((g, "xyz"), (g, "yaw"), (g, "vel"), xyz=True)
        pose((g, "gt_future"))
    pose(("det", "gt_past"))
    pose(("trk", "hist_xy"), ("trk", "hist_yaw"))
    ego = out.get("ego").clone()
    ego[..., :2] = _rot(ego[..., :2], theta) + sh
    ego[..., 2] += theta
    out.set("ego", ego)
    return out


def pad_window(td: TensorDict, extra: int, seed: int = 1) -> TensorDict:
    """The same window with ``extra`` masked det and trk slots appended, filled with random garbage."""
    g = torch.Generator().manual_seed(seed)
    out = td.clone()
    for grp in ("det", "trk"):
        sub = out.get(grp)
        new = {}
        for key, v in sub.items():
            shape = (*v.shape[:2], extra, *v.shape[3:])
            if v.dtype == torch.bool:
                pad = torch.zeros(shape, dtype=torch.bool) if key == "mask" else torch.rand(shape, generator=g) > 0.5
            elif v.dtype == torch.int64:
                pad = torch.randint(0, 5, shape, generator=g)
            else:
                pad = (torch.randn(shape, generator=g, dtype=torch.float64) * 20 + 1000).to(v.dtype)
            new[key] = torch.cat([v, pad], dim=2)
        out.set(grp, TensorDict(new, batch_size=out.batch_size))
    return out
