"""Typed view of the ``data`` config group: its schema (conf/data/ holds what each dataset changes)."""

from __future__ import annotations

from dataclasses import asdict, dataclass, field
from typing import Any

from streammotp.config_types import build

from .errors import DataError
from .frames import TrackletSim


@dataclass(frozen=True)
class DataConfig:
    """``data.*``: the ``data`` config group's schema and defaults (those of a real nuScenes download;
    conf/data/ holds what each dataset option changes)."""

    dataroot: str  # required: data.dataroot=/path/to/nuscenes
    version: str = "v1.0-trainval"
    train_split: str = "train"
    val_split: str = "val"  # what motp-eval reports
    tune_split: str | None = None  # model selection and tracker tuning (None: val_split)
    splits_file: str | None = None  # custom splits {name: [scene names]} instead of <dataroot>/<version>/splits.json
    # train on several dataroots: [{dataroot, version, split, detections, splits_file, weight}, ...] (fields
    # default to this config's; data/sources.py checks them); validation stays on this dataroot
    sources: list[Any] = field(default_factory=list)
    slice_len: int = 3  # k: consecutive keyframes per training window
    window_stride: int = 1  # frames between window starts (1 = sliding window, as the paper)
    # N detection slots per frame; None = derived from the data (max kept count, rounded up to 8). Real
    # detectors emit up to 500 boxes per sample: set it, or min_score
    max_objects: int | None = None
    history_len: int = 4  # Th keyframes of tracklet history (2 s)
    future_len: int = 12  # Tf keyframes (6 s); futures are stored with Tf + 1 steps
    min_score: float | None = None  # drop detections below this score before padding (None = keep all)
    # make_window_buffer(prefetch=...): batches sampled ahead in threads; 0 = none (with >0 the sampler state
    # runs ahead of the consumed batches, so resume is exact only with 0)
    num_workers: int = 0
    # training tracklets (data/frames.py; the conf/data/ options tie their seed to the run's); extensions=full
    # switches to mode=tracker
    tracklets: TrackletSim = TrackletSim()

    def __post_init__(self) -> None:
        for name in ("slice_len", "window_stride", "history_len", "future_len"):
            if int(getattr(self, name)) < 1:
                raise DataError(f"data.{name} must be >= 1, got {getattr(self, name)!r}")
        if self.max_objects is not None and int(self.max_objects) < 1:
            raise DataError(f"data.max_objects must be >= 1 or null, got {self.max_objects!r}")
        if self.num_workers < 0:
            raise DataError(f"data.num_workers must be >= 0, got {self.num_workers!r}")

    @property
    def selection_split(self) -> str:
        """The split that validation during training and tracker tuning run on: ``tune_split``, or
        ``val_split`` where the data has no separate tuning split."""
        return self.tune_split or self.val_split

    def frame_key(self) -> dict[str, Any]:
        """The fields that change the built frames (part of the cache key)."""
        return {"max_objects": self.max_objects, "history_len": self.history_len,
                "future_len": self.future_len, "min_score": self.min_score, "tracklets": asdict(self.tracklets.effective())}


def data_config(values: Any) -> DataConfig:
    """``cfg.data`` (a mapping or an OmegaConf node) as a DataConfig, through the group's schema; a value
    it cannot use is a DataError naming the key."""
    from omegaconf import OmegaConf

    if OmegaConf.is_config(values):
        if OmegaConf.is_missing(values, "dataroot"):
            values = {}
        else:
            values = OmegaConf.to_container(values, resolve=True)
    if values.get("dataroot") in (None, "", "???"):
        raise DataError("data.dataroot is not set (pass data.dataroot=/path/to/nuscenes)")
    try:
        return build(DataConfig, values, "data", DataError)
    except DataError:
        raise
    except ValueError as err:  # a field's own check (data.tracklets.*)
        raise DataError(str(err)) from None
