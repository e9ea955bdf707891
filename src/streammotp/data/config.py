"""Typed view of the ``data`` config group (conf/data/*.yaml)."""

from __future__ import annotations

from collections.abc import Mapping
from dataclasses import asdict, dataclass, fields
from typing import Any

from streammotp.config_types import check_types

from .errors import DataError
from .frames import TrackletSim


@dataclass(frozen=True)
class DataConfig:
    dataroot: str
    version: str = "v1.0-trainval"
    train_split: str = "train"
    val_split: str = "val"
    tune_split: str | None = None  # model selection and tracker tuning (None: val_split)
    splits_file: str | None = None  # custom splits from this file instead of <dataroot>/<version>/splits.json
    slice_len: int = 3  # k: consecutive frames per training window
    window_stride: int = 1  # frames between window starts (1 = sliding window, as the paper)
    max_objects: int | None = None  # N; None = derived from the data (max kept count, rounded up to 8)
    history_len: int = 4  # Th keyframes (2 s)
    future_len: int = 12  # Tf keyframes (6 s); futures are stored with Tf + 1 steps
    min_score: float | None = None  # drop detections below this score before padding (None = keep all)
    num_workers: int = 0  # replay-buffer prefetch threads (0 = none)
    tracklets: TrackletSim = TrackletSim()  # how training tracklets are built (data.tracklets.*)

    def __post_init__(self) -> None:
        for name in ("slice_len", "window_stride", "history_len", "future_len"):
            if int(getattr(self, name)) < 1:
                raise DataError(f"data.{name} must be >= 1, got {getattr(self, name)!r}")
        if self.max_objects is not None and int(self.max_objects) < 1:
            raise DataError(f"data.max_objects must be >= 1 or null, got {self.max_objects!r}")
        if self.num_workers < 0:
            raise DataError(f"data.num_workers must be >= 0, got {self.num_workers!r}")

    @classmethod
    def from_mapping(cls, cfg: Mapping[str, Any]) -> DataConfig:
        """From ``cfg.data`` (a DictConfig or dict); keys this class does not know are ignored."""
        if "dataroot" not in cfg or cfg["dataroot"] in (None, "", "???"):
            raise DataError("data.dataroot is not set (pass data.dataroot=/path/to/nuscenes)")
        known = {f.name for f in fields(cls)}
        values = {k: cfg[k] for k in cfg if k in known}
        check_types(cls, values, "data", DataError)
        if values.get("tracklets") is not None and not isinstance(values["tracklets"], TrackletSim):
            sim = dict(values["tracklets"])
            unknown = sorted(set(sim) - {f.name for f in fields(TrackletSim)})
            if unknown:
                raise DataError(f"unknown data.tracklets key(s) {unknown}; known: "
                                f"{sorted(f.name for f in fields(TrackletSim))}")
            try:
                values["tracklets"] = TrackletSim(**sim)
            except ValueError as err:
                raise DataError(str(err)) from None
        elif values.get("tracklets") is None:
            values.pop("tracklets", None)
        return cls(**values)

    @property
    def selection_split(self) -> str:
        """The split that validation during training and tracker tuning run on: ``tune_split``, or
        ``val_split`` where the data has no separate tuning split."""
        return self.tune_split or self.val_split

    def frame_key(self) -> dict[str, Any]:
        """The fields that change the built frames (part of the cache key)."""
        return {"max_objects": self.max_objects, "history_len": self.history_len,
                "future_len": self.future_len, "min_score": self.min_score, "tracklets": asdict(self.tracklets.effective())}
