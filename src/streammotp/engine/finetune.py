"""``train.init_from``: fine-tuning starts a new run from another checkpoint's model weights only.

Optimizer, scheduler, step, epoch, sampler position, RNG and MLflow run are this run's own (a resume
continues a run; this starts one). The weights include the anchors (a model buffer), so the predictor
keeps the modes it was trained around. The model section of the config must equal the checkpoint's:
the weights only fit the model they were trained in.
"""

from __future__ import annotations

import json
from dataclasses import dataclass
from pathlib import Path
from typing import Any

from streammotp.engine import checkpoint as ckpt


@dataclass(frozen=True)
class InitWeights:
    model: dict  # the model state dict
    path: Path
    run_id: str | None
    epoch: int
    step: int

    def tag(self) -> str:
        return json.dumps({"checkpoint": str(self.path), "run_id": self.run_id, "epoch": self.epoch, "step": self.step})


def resolve_init(ref: str, client=None, root: str | Path | None = None) -> Path:
    """A checkpoint file, a run folder (``best.pt``, else ``last.pt``) or an MLflow run id -> the file."""
    try:
        return ckpt.resolve_checkpoint(ref, which="best", client=client, root=root)
    except ckpt.CheckpointError:
        return ckpt.resolve_checkpoint(ref, which="last", client=client, root=root)


def model_differences(saved: dict[str, Any], wanted: dict[str, Any], prefix: str = "model") -> list[str]:
    """``key: checkpoint value != this run's value`` for every differing leaf of two model configs."""
    out = []
    for key in sorted(set(saved) | set(wanted)):
        a, b = saved.get(key, "<absent>"), wanted.get(key, "<absent>")
        if isinstance(a, dict) and isinstance(b, dict):
            out += model_differences(a, b, f"{prefix}.{key}")
        elif a != b:
            out.append(f"{prefix}.{key}: checkpoint {a!r} != {b!r}")
    return out


def load_init_weights(path: str | Path, model_cfg: dict[str, Any]) -> InitWeights:
    """The model weights of checkpoint ``path`` (``torch.load(weights_only=True)`` via ``ckpt.load``),
    refused with a ``CheckpointError`` naming the keys when its model config differs from ``model_cfg``."""
    state = ckpt.load(path)
    diff = model_differences(dict(state["config"].get("model", {})), dict(model_cfg))
    if diff:
        shown = "; ".join(diff[:6]) + (f"; ... ({len(diff)} keys)" if len(diff) > 6 else "")
        raise ckpt.CheckpointError(f"train.init_from={path}: its model config differs from this run's ({shown}); "
                                   f"give the checkpoint's model settings (model=..., model.*=..., extensions=...)")
    return InitWeights(state["model"], Path(path), state.get("mlflow_run_id"), int(state["epoch"]), int(state["step"]))
