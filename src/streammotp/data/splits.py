"""Scene splits for the reader: ``streammotp.nusc.splits`` with its errors raised as ``DataError``."""

from __future__ import annotations

from pathlib import Path

from streammotp.nusc import splits as _splits
from streammotp.nusc.splits import custom_splits_path, predefined_splits  # noqa: F401 (re-exported)

from .errors import DataError


def scenes_of_split(split: str, dataroot: str | Path, version: str, splits_file: str | Path | None = None) -> list[str]:
    """Scene names of a split, predefined or custom; raises DataError naming an unknown split."""
    try:
        return list(_splits.scenes_of_split(split, dataroot, version, splits_file))
    except _splits.SplitError as e:
        raise DataError(str(e)) from None


def applicable_splits(dataroot: str | Path, version: str,
                      splits_file: str | Path | None = None) -> dict[str, list[str]]:
    """Every split usable with this version: predefined ones passing the version check, then custom."""
    try:
        return _splits.applicable_splits(dataroot, version, splits_file)
    except _splits.SplitError as e:
        raise DataError(str(e)) from None
