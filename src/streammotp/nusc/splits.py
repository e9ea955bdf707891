"""Which scenes a split names, by nuscenes-devkit 1.2.0's rules: its predefined lists (with its
split/version check) and custom splits from ``<dataroot>/<version>/splits.json`` (no version check).

``splits_file``: custom splits from a file of one's own instead of the dataroot's ``splits.json``
(same format, ``{split name: [scene names]}``), for a dataroot one cannot write into (a shared,
read-only download). A predefined split name keeps its devkit meaning, so such a file may not define one.

The devkit's lists are read from its source by parsing literals (``ast``), not by importing it:
importing ``nuscenes`` pulls in scikit-learn, matplotlib and cv2 (seconds), and ``motp-score`` must
start fast. One source of truth for the reader, the metrics and the synthetic writer.
"""

from __future__ import annotations

import ast
import functools
import importlib.util
from pathlib import Path

from streammotp.cli_errors import InputError
from streammotp.nusc.jsonfile import load_json

PREDEFINED_SPLITS = ("train", "val", "test", "mini_train", "mini_val", "train_detect", "train_track")
_VERSION_SUFFIX = {
    "train": "trainval", "val": "trainval", "train_detect": "trainval", "train_track": "trainval",
    "mini_train": "mini", "mini_val": "mini", "test": "test",
}


class SplitError(InputError, ValueError):
    """A split that cannot be resolved for this dataroot / version (the message names it and the file)."""


def devkit_source(module: str) -> Path:
    """Path of a devkit module's source file, e.g. ``nuscenes.utils.splits``, without importing it."""
    spec = importlib.util.find_spec("nuscenes")
    if spec is None or not spec.submodule_search_locations:
        raise SplitError("nuscenes-devkit is not installed: the predefined split lists are read from it")
    return Path(list(spec.submodule_search_locations)[0], *module.split(".")[1:]).with_suffix(".py")


def devkit_literals(module: str, names: tuple[str, ...]) -> dict[str, object]:
    """Top-level literal assignments ``names`` of a devkit module, parsed from its source."""
    path = devkit_source(module)
    found: dict[str, object] = {}
    for node in ast.parse(path.read_text(encoding="utf-8"), filename=str(path)).body:
        if (isinstance(node, ast.Assign) and len(node.targets) == 1 and isinstance(node.targets[0], ast.Name)
                and node.targets[0].id in names):
            found[node.targets[0].id] = ast.literal_eval(node.value)
    missing = set(names) - set(found)
    if missing:
        raise SplitError(f"{path}: no literal {sorted(missing)}")
    return found


@functools.lru_cache(maxsize=1)
def predefined_splits() -> dict[str, tuple[str, ...]]:
    """Scene names of every predefined split, equal to the devkit's ``create_splits_scenes()``."""
    names = tuple(n for n in PREDEFINED_SPLITS if n != "train")
    lists = devkit_literals("nuscenes.utils.splits", names)
    out = {n: tuple(lists[n]) for n in names}
    out["train"] = tuple(sorted(set(out["train_detect"]) | set(out["train_track"])))  # as the devkit defines it
    return {n: out[n] for n in PREDEFINED_SPLITS}


def is_predefined(split: str) -> bool:
    return split in PREDEFINED_SPLITS


def check_split_version(split: str, version: str) -> None:
    """The devkit's compatibility rule for predefined splits (it asserts; we raise SplitError)."""
    suffix = _VERSION_SUFFIX.get(split)
    if suffix is not None and not version.endswith(suffix):
        raise SplitError(f"split {split!r} needs a version ending in {suffix!r}, got version {version!r}")


def custom_splits_path(dataroot: str | Path, version: str, splits_file: str | Path | None = None) -> Path:
    """Where custom splits are read from: ``splits_file`` when given, else ``<dataroot>/<version>/splits.json``."""
    return Path(splits_file) if splits_file else Path(dataroot) / version / "splits.json"


def read_custom_splits(dataroot: str | Path, version: str, splits_file: str | Path | None = None) -> dict[str, list[str]]:
    """Custom splits ({} when the dataroot has no splits.json; a ``splits_file`` must exist)."""
    path = custom_splits_path(dataroot, version, splits_file)
    if not path.is_file():
        if splits_file:
            raise SplitError(f"{path}: splits file not found")
        return {}
    data = load_json(path, SplitError, "no such file")
    if not isinstance(data, dict):
        raise SplitError(f"{path}: expected an object {{split name: [scene names]}}")
    for name, scenes in data.items():
        if not isinstance(scenes, list) or not all(isinstance(s, str) for s in scenes):
            raise SplitError(f"{path}: split {name!r} must be a list of scene names")
        if splits_file and is_predefined(name):
            raise SplitError(f"{path}: split {name!r} is a predefined nuScenes split, which keeps the devkit's "
                             f"scene list; give yours another name")
    return data


def scenes_of_split(split: str, dataroot: str | Path, version: str,
                    splits_file: str | Path | None = None) -> tuple[str, ...]:
    """Scene names of a split, predefined (version-checked) or custom; SplitError naming an unknown one."""
    if is_predefined(split):
        check_split_version(split, version)
        return predefined_splits()[split]
    custom = read_custom_splits(dataroot, version, splits_file)
    if split not in custom:
        raise SplitError(
            f"unknown split {split!r}: not predefined ({sorted(PREDEFINED_SPLITS)}) and not in "
            f"{custom_splits_path(dataroot, version, splits_file)} ({sorted(custom) or 'absent or empty'})"
        )
    return tuple(custom[split])


def applicable_splits(dataroot: str | Path, version: str,
                      splits_file: str | Path | None = None) -> dict[str, list[str]]:
    """Every split usable with this version: the predefined ones passing the version check, then custom."""
    out = {name: list(scenes) for name, scenes in predefined_splits().items()
           if version.endswith(_VERSION_SUFFIX[name])}
    out.update(read_custom_splits(dataroot, version, splits_file))
    return out
