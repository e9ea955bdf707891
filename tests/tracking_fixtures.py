"""Helpers of the tracking tests: a frame store of a synthetic dataroot, a briefly trained tiny model."""

from __future__ import annotations

from pathlib import Path

import torch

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
