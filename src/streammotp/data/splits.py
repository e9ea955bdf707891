"""Scene splits with the devkit's rules: predefined lists from ``nuscenes.utils.splits`` (with its
version checks) and custom splits from ``<dataroot>/<version>/splits.json`` (no version check)."""

from __future__ import annotations

import ast
import functools
import importlib.util
import json
from pathlib import Path

from .errors import DataError

_VERSION_SUFFIX = {
    "train": "trainval", "val": "trainval", "train_detect": "trainval", "train_track": "trainval",
    "mini_train": "mini", "mini_val": "mini", "test": "test",
}


@functools.lru_cache(maxsize=1)
def predefined_splits() -> dict[str, tuple[str, ...]]:
    """The devkit's hard-coded split -> scene names, read from ``nuscenes/utils/splits.py`` itself.

    The lists are parsed from the devkit's source (literal lists; ``train`` is its own
    ``sorted(set(train_detect + train_track))``) because importing that module imports the whole
    devkit (sklearn, matplotlib: seconds). A test checks equality with ``create_splits_scenes()``.
    """
    spec = importlib.util.find_spec("nuscenes")
    if spec is None or not spec.submodule_search_locations:
        raise DataError("nuscenes-devkit is not installed (needed for the predefined splits)")
    path = Path(list(spec.submodule_search_locations)[0]) / "utils" / "splits.py"
    lists: dict[str, list[str]] = {}
    for node in ast.parse(path.read_text(encoding="utf-8")).body:
        if isinstance(node, ast.Assign) and len(node.targets) == 1 and isinstance(node.targets[0], ast.Name):
            try:
                value = ast.literal_eval(node.value)
            except ValueError:
                continue
            if isinstance(value, list):
                lists[node.targets[0].id] = value
    lists["train"] = sorted(set(lists["train_detect"] + lists["train_track"]))
    return {k: tuple(lists[k]) for k in ("train", "val", "test", "mini_train", "mini_val", "train_detect", "train_track")}


def custom_splits_path(dataroot: str | Path, version: str) -> Path:
    return Path(dataroot) / version / "splits.json"


def read_custom_splits(dataroot: str | Path, version: str) -> dict[str, list[str]]:
    """Custom splits of the dataroot ({} when there is no splits.json)."""
    path = custom_splits_path(dataroot, version)
    if not path.is_file():
        return {}
    try:
        data = json.loads(path.read_text(encoding="utf-8"))
    except json.JSONDecodeError as e:
        raise DataError(f"{path}: not valid JSON ({e})") from None
    if not isinstance(data, dict):
        raise DataError(f"{path}: expected an object {{split name: [scene names]}}")
    for name, scenes in data.items():
        if not isinstance(scenes, list) or not all(isinstance(s, str) for s in scenes):
            raise DataError(f"{path}: split {name!r} must be a list of scene names")
    return data


def check_split_version(split: str, version: str) -> None:
    """The devkit's compatibility rule for predefined splits (it asserts; we raise DataError)."""
    suffix = _VERSION_SUFFIX.get(split)
    if suffix is not None and not version.endswith(suffix):
        raise DataError(f"split {split!r} needs a version ending in {suffix!r}, got version {version!r}")


def scenes_of_split(split: str, dataroot: str | Path, version: str) -> list[str]:
    """Scene names of a split, predefined or custom; raises DataError naming an unknown split."""
    if split in predefined_splits():
        check_split_version(split, version)
        return list(predefined_splits()[split])
    custom = read_custom_splits(dataroot, version)
    if split not in custom:
        raise DataError(
            f"unknown split {split!r}: not predefined ({sorted(predefined_splits())}) and not in "
            f"{custom_splits_path(dataroot, version)} ({sorted(custom) or 'absent or empty'})"
        )
    return list(custom[split])


def applicable_splits(dataroot: str | Path, version: str) -> dict[str, list[str]]:
    """Every split usable with this version: the predefined ones passing the version check, then custom."""
    out = {name: list(scenes) for name, scenes in predefined_splits().items()
           if version.endswith(_VERSION_SUFFIX.get(name, ""))}
    out.update(read_custom_splits(dataroot, version))
    return out
