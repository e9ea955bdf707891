"""Which scenes a split names (the devkit's rules): ``streammotp.nusc.splits``, in the metrics' argument order."""

from __future__ import annotations

from pathlib import Path

from streammotp.nusc.splits import (  # noqa: F401 (re-exported)
    PREDEFINED_SPLITS,
    SplitError,
    devkit_source,
    is_predefined,
    predefined_splits,
)
from streammotp.nusc import splits as _splits


def scenes_of_split(dataroot: str | Path, version: str, split: str,
                    splits_file: str | Path | None = None) -> tuple[str, ...]:
    """Scene names of ``split``: predefined (with the version check) or from ``splits_file``, else
    ``<dataroot>/<version>/splits.json``."""
    return _splits.scenes_of_split(split, dataroot, version, splits_file)
