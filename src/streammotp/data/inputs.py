"""What the data stage reads, found before anything is built or imported (no torch): a command checks
these in seconds, before its run folder and caches exist (``store.load_frames`` checks them too)."""

from __future__ import annotations

from collections.abc import Mapping, Sequence
from pathlib import Path
from typing import Any

from .config import DataConfig, data_config
from .errors import DataError
from .splits import scenes_of_split


def check_inputs(cfg: DataConfig, detections: str | Path, splits: Sequence[str] | None = None,
                 make_hint: str | None = None) -> dict[str, list[str]]:
    """The scene names of each split ``store.load_frames`` reads, once the tables, the splits and the detection
    file are found: all a command checks before it builds anything. ``make_hint``: the command that writes
    this dataroot, named when it is absent."""
    folder = Path(cfg.dataroot) / cfg.version
    if not folder.is_dir():
        how = (f"run `{make_hint}`" if make_hint else "set data.dataroot and data.version to a nuScenes-format "
               "dataroot")
        raise DataError(f"no dataset at {cfg.dataroot} (no such table folder {folder}): {how}")
    default = [cfg.train_split, cfg.val_split, *([cfg.tune_split] if cfg.tune_split else [])]
    split_names = list(dict.fromkeys(splits if splits is not None else default))
    split_lists = {s: _split_scenes(s, cfg) for s in split_names}
    if not Path(detections).is_file():
        raise DataError(f"{detections}: detection file not found (detector.path)")
    return split_lists


def _split_scenes(split: str, cfg: DataConfig) -> list[str]:
    try:
        return scenes_of_split(split, cfg.dataroot, cfg.version, cfg.splits_file)
    except DataError as err:
        if split != cfg.tune_split:
            raise
        raise DataError(f"data.tune_split={split!r}: {err} (a synthetic dataroot written before synth_tune existed? "
                        f"re-run `motp-data synth`, or set data.tune_split=null to validate on data.val_split)") from None


def check_inputs_from_cfg(cfg: Mapping[str, Any], splits: Sequence[str] | None = None) -> dict[str, list[str]]:
    """:func:`check_inputs` from the root config, as ``load_frames_from_cfg`` reads it; composed with its
    ``hydra`` node (``data=synth`` chosen), an absent dataroot names the command that writes it."""
    data = data_config(cfg["data"])
    synth = ((cfg.get("hydra") or {}).get("runtime") or {}).get("choices", {}).get("data") == "synth"
    return check_inputs(data, detection_path(cfg), splits, f"motp-data synth out={data.dataroot}" if synth else None)


def detection_path(cfg: Mapping[str, Any]) -> str:
    try:
        det = cfg["detector"]["path"]
    except Exception:
        raise DataError("detector.path is not set (detector=gt|centerpoint|megvii, or detector=json "
                        "detector.path=/path/to/results.json)") from None
    if det in (None, "", "???"):
        raise DataError("detector.path is not set (detector=json needs detector.path=/path/to/results.json)")
    return str(det)
