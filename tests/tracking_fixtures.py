"""Helpers of the tracking tests: a frame store of a synthetic dataroot, a briefly trained tiny model."""

from __future__ import annotations

from pathlib import Path

import torch
from tensordict import TensorDict

from streammotp.model.geometry import rotate

TINY = dict(dim=32, heads=4, num_layers=1, pred_layers=1, neighbours=8, num_modes=3, memory_len=2)


def synth_store(dataroot: Path, detector: str = "gt", cache: Path | None = None, splits=("synth_train", "synth_val")):
    from streammotp.data.store import load_frames

    return load_frames({"dataroot": str(dataroot), "version": "v1.0-trainval", "train_split": "synth_train",
                        "val_split": "synth_val"}, dataroot / "detections" / f"{detector}.json", cache_dir=cache,
                       splits=list(splits))


def train_tiny(store, split: str = "synth_train", steps: int = 150, k: int = 3, batch: int = 4, seed: int = 0,
               lr: float = 3e-3):
    """A tiny StreamMOTP trained with the model's own window loss on ``split`` (CPU, seeded)."""
    from streammotp.model import build_model, window_loss

    torch.manual_seed(seed)
    model = build_model(TINY)
    opt = torch.optim.AdamW(model.parameters(), lr=lr)
    starts = [s for sid in store.split_scene_ids(split)
              for s in range(store.scenes[sid].start, store.scenes[sid].stop - k + 1)]
    g = torch.Generator().manual_seed(seed)
    model.train()
    for _ in range(steps):
        pick = torch.randint(len(starts), (batch,), generator=g)
        window = torch.stack([store.frames[starts[i]:starts[i] + k] for i in pick.tolist()]).clone()
        window.set("is_init", torch.zeros(batch, k, 1, dtype=torch.bool))
        window["is_init"][:, 0] = True
        losses, _ = window_loss(model, window)
        opt.zero_grad()
        losses["loss"].backward()
        torch.nn.utils.clip_grad_norm_(model.parameters(), 5.0)
        opt.step()
    return model.eval()


class GeometricStep:
    """Association by centre distance to each tracklet moved at constant velocity to now, and
    constant-velocity futures (agent frame), written under the model step's keys."""

    def __init__(self, future_len: int = 12, modes: int = 2, gate_m: float = 2.0):
        self.future_len, self.modes, self.gate = future_len, modes, gate_m

    def associate(self, td: TensorDict) -> TensorDict:
        b, n = td["det", "mask"].shape
        m = td["trk", "mask"].shape[1]
        gap = (td["timestamp"].reshape(b, 1) - td["trk", "t"])[..., None]
        at_t = td["trk", "xyz"][..., :2] + td["trk", "vel"].double() * gap  # where each tracklet is now
        d = torch.cdist(at_t, td["det", "xyz"][..., :2])
        ok = td["trk", "mask"][..., :, None] & td["det", "mask"][..., None, :]
        ok &= td["trk", "cls"][..., :, None] == td["det", "cls"][..., None, :]
        d = torch.where(ok & (d < self.gate), d, torch.full_like(d, float("inf")))
        plan = torch.full((b, m + 1, n + 1), -30.0)
        for bi in range(b):
            dd = d[bi].clone()
            while torch.isfinite(dd).any():
                i, j = divmod(int(torch.argmin(dd)), n)
                plan[bi, i, j] = 0.0
                dd[i, :] = float("inf")
                dd[:, j] = float("inf")
        steps = 0.5 * torch.arange(self.future_len + 1, dtype=torch.float64)
        dt_trk = (td["timestamp"].reshape(b, 1) - td["trk", "t"])[..., None] + steps  # [b, m, Tf+1]
        v_trk = rotate(td["trk", "vel"].double(), -td["trk", "yaw"])  # agent frame
        mu_trk = v_trk[..., None, :] * dt_trk[..., None]
        v_det = rotate(td["det", "vel"].double(), -td["det", "yaw"])
        mu_det = v_det[..., None, :] * steps[1:, None]
        K = self.modes
        td.set(("out", "log_plan"), plan)
        td.set(("out", "pred_trk"), _gmm(mu_trk, K))
        td.set(("out", "prob_trk"), torch.full((b, m, K), 1.0 / K))
        td.set(("out", "pred_det"), _gmm(mu_det, K))
        td.set(("out", "prob_det"), torch.full((b, n, K), 1.0 / K))
        return td

    def commit(self, td: TensorDict) -> TensorDict:
        td.set(("next", "state"), TensorDict({}, batch_size=td.batch_size))
        return td


def _gmm(mu: torch.Tensor, k: int) -> torch.Tensor:
    out = torch.zeros(*mu.shape[:-2], k, mu.shape[-2], 5)
    out[..., :2] = mu.float()[..., None, :, :]
    return out
