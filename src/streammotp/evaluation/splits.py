"""Which scenes a split names: nuscenes-devkit 1.2.0's predefined splits and custom ``splits.json``.

The predefined scene lists are read from the installed devkit's ``nuscenes/utils/splits.py`` by
parsing its literals (``ast``), not by importing it: importing it imports the whole devkit
(matplotlib, cv2, ...), and ``motp-score`` must start fast. So there is one source of truth.
"""

from __future__ import annotations

import ast
import importlib.util
import json
from functools import lru_cache
from pathlib import Path

PREDEFINED_SPLITS = ("train", "val", "test", "mini_train", "mini_val", "train_detect", "train_track")


class SplitError(ValueError):
    """A split that cannot be resolved for this dataroot / version."""


def _devkit_splits_file() -> Path:
    spec = importlib.util.find_spec("nuscenes")
    if spec is None or not spec.submodule_search_locations:
        raise SplitError("nuscenes-devkit is not installed: predefined split lists are read from it")
    return Path(list(spec.submodule_search_locations)[0]) / "utils" / "splits.py"


@lru_cache(maxsize=1)
def predefined_splits() -> dict[str, tuple[str, ...]]:
    """Scene names of every predefined split, as the devkit's ``create_splits_scenes()`` returns them."""
    path = _devkit_splits_file()
    tree = ast.parse(path.read_text(), filename=str(path))
    lists: dict[str, list[str]] = {}
    for node in tree.body:
        if isinstance(node, ast.Assign) and len(node.targets) == 1 and isinstance(node.targets[0], ast.Name):
            try:
                value = ast.literal_eval(node.value)
            except ValueError:
                continue
            if isinstance(value, list):
                lists[node.targets[0].id] = value
    try:
        lists["train"] = sorted(set(lists["train_detect"] + lists["train_track"]))
        out = {name: tuple(lists[name]) for name in PREDEFINED_SPLITS}
    except KeyError as e:
        raise SplitError(f"could not read split list {e} from {path}") from None
    return out


def is_predefined(split: str) -> bool:
    return split in PREDEFINED_SPLITS


def check_version(split: str, version: str) -> None:
    """The devkit's split/version compatibility rule (an AssertionError there, a SplitError here)."""
    need = None
    if split in {"train", "val", "train_detect", "train_track"}:
        need = "trainval"
    elif split in {"mini_train", "mini_val"}:
        need = "mini"
    elif split == "test":
        need = "test"
    if need is not None and not version.endswith(need):
        raise SplitError(f"split {split!r} needs a version ending in {need!r}, got version {version!r}")


def scenes_of_split(dataroot: str | Path, version: str, split: str) -> tuple[str, ...]:
    """Scene names of ``split``: predefined (with the version check) or from ``<dataroot>/<version>/splits.json``."""
    if is_predefined(split):
        check_version(split, version)
        return predefined_splits()[split]
    path = Path(dataroot) / version / "splits.json"
    if not path.is_file():
        raise SplitError(f"split {split!r} is not predefined and {path} does not exist")
    with open(path) as f:
        data = json.load(f)
    if not isinstance(data, dict) or split not in data:
        raise SplitError(f"split {split!r} not found in {path} (has {sorted(data) if isinstance(data, dict) else '?'})")
    names = data[split]
    if not isinstance(names, list) or not all(isinstance(n, str) for n in names):
        raise SplitError(f"split {split!r} in {path} must be a list of scene names")
    return tuple(names)
