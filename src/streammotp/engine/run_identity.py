"""What tells runs apart: identity tags, and a run name built from them and the user's overrides.

Every train and eval run carries its method, dataset, split and detector and, where it scores
prediction, the eval setting, the prediction class set and ``tp_recall`` as tags (``motp-runs``
shows them as columns and refuses to rank or average runs scored on different things). Its name
says the same, plus the overrides that made it, so two runs differ by name where they differ.
"""

from __future__ import annotations

from collections.abc import Iterable, Mapping, Sequence
from dataclasses import dataclass
from pathlib import Path

from streammotp.engine import mlflow_store as ms

NAME_OVERRIDES_MAX = 120
"""Characters of a run name given to the overrides (the rest of the name is the identity)."""

# Overrides the name leaves out: where and how a run logs and reports, and what the identity already says.
_NOT_NAMED_GROUPS = ("hydra", "paths", "logger", "sweep", "eval.figures")
_NOT_NAMED_KEYS = frozenset({"resume", "ckpt", "baseline", "detector", "data", "data.dataroot", "data.version",
                             "data.train_split", "data.val_split", "data.tune_split", "eval.setting", "eval.split",
                             "eval.out_dir", "eval.export_devkit", "train.progress", "train.threads"})


@dataclass(frozen=True)
class RunIdentity:
    """What a run computed on. ``setting`` / ``pred_classes`` / ``tp_recall`` are None where no prediction
    metric is scored (a training run without online evaluation, an eval with ``eval.predictions=false``)."""

    kind: str
    method: str
    dataset: str
    split: str
    detector: str
    setting: str | None = None
    pred_classes: str | None = None
    tp_recall: float | None = None

    def tags(self) -> dict[str, str]:
        out = {ms.TAG_METHOD: self.method, ms.TAG_DATASET: self.dataset, ms.TAG_SPLIT: self.split,
               ms.TAG_DETECTOR: self.detector}
        if self.setting:
            out[ms.TAG_SETTING] = self.setting
        if self.pred_classes:
            out[ms.TAG_PRED_CLASSES] = self.pred_classes
            out[ms.TAG_TP_RECALL] = "none" if self.tp_recall is None else f"{self.tp_recall:g}"
        return out

    def name(self, overrides: Sequence[str] = (), *, label: str | None = None, origin: str | None = None) -> str:
        """``[label ]eval kalman synth/synth_val centerpoint multi_step [origin] [overrides]``; training runs
        leave out method and setting (always the model; its validation setting is a tag)."""
        parts = [label] if label else []
        parts.append(self.kind)
        if self.kind != "train":
            parts.append(self.method)
        parts += [f"{self.dataset}/{self.split}", self.detector]
        if self.kind != "train" and self.setting:
            parts.append(self.setting)
        if origin:
            parts.append(origin)
        named = " ".join(named_overrides(overrides))
        if len(named) > NAME_OVERRIDES_MAX:
            named = named[:NAME_OVERRIDES_MAX - 3] + "..."
        return " ".join(p for p in [*parts, named] if p)


def named_overrides(overrides: Iterable[str]) -> list[str]:
    """The ``key=value`` overrides worth a place in a run name (``+``/``~`` marks dropped)."""
    out = []
    for item in overrides:
        text = item.lstrip("+~")
        key = text.split("=", 1)[0]
        if key in _NOT_NAMED_KEYS or any(key == g or key.startswith(g + ".") for g in _NOT_NAMED_GROUPS):
            continue
        out.append(text)
    return out


def dataset_label(dataroot: str | Path, sources: Sequence[Mapping] = ()) -> str:
    """The dataroot's folder name; for training on several sources their names joined by ``+``."""
    roots = [str(s["dataroot"]) for s in sources] or [str(dataroot)]
    names = list(dict.fromkeys(Path(r).name or str(r) for r in roots))
    return "+".join(names)


def checkpoint_origin(train_run_id: str | None, ckpt_path: Path | None) -> str | None:
    """Which checkpoint an eval scored, short: ``ckpt=<first 8 of its training run id>`` or its last two path parts."""
    if train_run_id:
        return f"ckpt={train_run_id[:8]}"
    if ckpt_path is not None:
        return f"ckpt={'/'.join(Path(ckpt_path).parts[-2:])}"
    return None
