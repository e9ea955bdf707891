"""K anchors = k-means of training-set future endpoints in the agent frame (paper III-D), cached."""

import hashlib
import json
import math
from pathlib import Path
from typing import Callable

import torch
from torch import Tensor

from streammotp.atomic import write_atomic


def compute_anchors(endpoints: Tensor, k: int, seed: int, iters: int = 50) -> Tensor:
    """k-means (k-means++ seeding, Lloyd iterations) of ``endpoints [n, 2]`` -> ``[k, 2]`` float32.

    Deterministic for a seed. Rows with non-finite values are dropped; fewer than ``k`` distinct
    points is an error (the anchors would coincide).
    """
    x = torch.as_tensor(endpoints, dtype=torch.float64)
    if x.dim() != 2 or x.shape[1] != 2:
        raise ValueError(f"endpoints must be [n, 2], got {tuple(x.shape)}")
    x = x[torch.isfinite(x).all(1)]
    if torch.unique(x, dim=0).shape[0] < k:
        raise ValueError(f"need at least {k} distinct future endpoints for {k} anchors, got {x.shape[0]} points")
    g = torch.Generator().manual_seed(seed)
    centres = x[torch.randint(x.shape[0], (1,), generator=g)]
    for _ in range(1, k):
        d2 = torch.cdist(x, centres).min(1).values.square()
        centres = torch.cat([centres, x[torch.multinomial(d2 / d2.sum(), 1, generator=g)]])
    for _ in range(iters):
        assign = torch.cdist(x, centres).argmin(1)
        new = torch.stack([x[assign == j].mean(0) if (assign == j).any() else centres[j] for j in range(k)])
        if torch.allclose(new, centres):
            break
        centres = new
    order = torch.argsort(torch.atan2(centres[:, 1], centres[:, 0]) + 10.0 * (centres.norm(dim=1) < 1.0))
    return centres[order].float()


def default_anchors(k: int, horizon_s: float) -> Tensor:
    """A fan of plausible endpoints ``[k, 2]`` used until the engine sets k-means anchors."""
    angles = torch.linspace(-math.pi / 4, math.pi / 4, k)
    speeds = torch.linspace(2.0, 10.0, k).roll(k // 2)
    r = speeds * horizon_s
    return torch.stack([r * torch.cos(angles), r * torch.sin(angles)], 1)


def load_or_compute_anchors(cache: str | Path, key: dict, endpoints_fn: Callable[[], Tensor], k: int,
                            seed: int) -> Tensor:
    """Anchors from ``cache`` if it was computed for the same ``key`` (e.g. data hash, split, horizon),
    else computed from ``endpoints_fn()`` and written atomically. Loaded with ``weights_only=True``."""
    cache = Path(cache)
    tag = hashlib.sha256(json.dumps({**key, "k": k, "seed": seed}, sort_keys=True, default=str).encode()).hexdigest()
    if cache.exists():
        blob = torch.load(cache, weights_only=True)
        if blob.get("tag") == tag:
            return blob["anchors"]
    anchors = compute_anchors(endpoints_fn(), k, seed)
    cache.parent.mkdir(parents=True, exist_ok=True)
    write_atomic(cache, lambda f: torch.save({"tag": tag, "anchors": anchors}, f), mode=0o600)
    return anchors
