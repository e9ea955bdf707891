"""Tuned tracker knobs saved beside a checkpoint (``tracker_knobs-<detector>.json``).

``python -m streammotp.tracking.tune --ckpt ...`` writes them after a grid search on the tuning
split; ``motp-eval ckpt=...`` reads them (``eval.knobs=auto``). They live next to the checkpoint, not
inside it: the checkpoint's sha-checked bytes never change after training. Precedence: an ``eval.*``
given on the command line > the saved knobs > conf/.
"""

from __future__ import annotations

from dataclasses import fields
from pathlib import Path
from typing import Any, Iterable, Mapping

from streammotp.atomic import write_json_atomic
from streammotp.nusc.jsonfile import parse_json

PREFIX = "tracker_knobs-"


def knobs_path(run_dir: str | Path, detector: str) -> Path:
    """The knob file of ``detector`` (a detector config name, e.g. ``centerpoint``) in a run folder."""
    safe = "".join(c if c.isalnum() or c in "-_." else "_" for c in detector) or "detector"
    return Path(run_dir) / f"{PREFIX}{safe}.json"


def known_knobs() -> set[str]:
    from streammotp.tracking.config import OnlineConfig

    return {f.name for f in fields(OnlineConfig)} - {"dt"}


def save_knobs(path: str | Path, knobs: Mapping[str, Any], meta: Mapping[str, Any]) -> Path:
    """Write ``{"knobs": ..., **meta}`` atomically; only the learned tracker's knobs are accepted."""
    unknown = sorted(set(knobs) - known_knobs())
    if unknown:
        raise ValueError(f"not tracker knobs: {unknown}; known: {sorted(known_knobs())}")
    path = Path(path)
    return write_json_atomic(path, {**meta, "knobs": dict(knobs)}, mode=0o600, indent=1)


def load_knobs(path: str | Path) -> dict[str, Any]:
    """The knobs of a knob file; a clear error naming the file when it is not one."""
    path = Path(path)
    try:
        data = parse_json(path.read_bytes())
    except (OSError, ValueError) as err:
        raise ValueError(f"{path}: not a readable tracker knob file ({err})") from None
    knobs = data.get("knobs") if isinstance(data, dict) else None
    if not isinstance(knobs, dict):
        raise ValueError(f"{path}: no 'knobs' object")
    unknown = sorted(set(knobs) - known_knobs())
    if unknown:
        raise ValueError(f"{path}: not tracker knobs: {unknown}")
    return knobs


def apply_knobs(eval_cfg: Mapping[str, Any], knobs: Mapping[str, Any], command_line: Iterable[str]) -> dict:
    """``eval_cfg`` (conf + command line) with the saved knobs, except those the command line set."""
    given = {item.split("=", 1)[0].lstrip("+~").removeprefix("eval.").split(".")[0]
             for item in command_line if item.lstrip("+~").startswith("eval.")}
    out = dict(eval_cfg)
    out.update({k: v for k, v in knobs.items() if k not in given})
    return out
