"""The identity of a sweep cell: a hash of its resolved config.

Two cells with the same hash train and evaluate the same thing, so a re-run of a sweep skips a
finished one and resumes an interrupted one. Keys that say *how* or *where* a cell runs, not *what*
it computes, are left out: where it logs (``logger``), the project folder (``paths``: a moved
checkout keeps its cells), the sweep it belongs to (``sweep``: the parent run, the DDP processes), the
resume/ckpt pointers and the eval output folder.
"""

from __future__ import annotations

import hashlib
import json
from typing import Any

NOT_HASHED: tuple[str, ...] = ("hydra", "logger", "paths", "sweep", "resume", "ckpt", "eval.out_dir", "train.progress",
                             "train.progress_every")


def _drop(tree: dict[str, Any], dotted: str) -> None:
    head, _, rest = dotted.partition(".")
    if head not in tree:
        return
    if rest:
        if isinstance(tree[head], dict):
            _drop(tree[head], rest)
    else:
        del tree[head]


def hashed_view(config: dict[str, Any], not_hashed: tuple[str, ...] = NOT_HASHED) -> dict[str, Any]:
    """A copy of the resolved config without the keys that do not change what a cell computes."""
    tree = json.loads(json.dumps(config, default=str))
    for key in not_hashed:
        _drop(tree, key)
    return tree


def cell_hash(config: dict[str, Any], not_hashed: tuple[str, ...] = NOT_HASHED) -> str:
    """sha256 (first 16 hex digits) of the canonical JSON of ``hashed_view(config)``."""
    text = json.dumps(hashed_view(config, not_hashed), sort_keys=True, separators=(",", ":"))
    return hashlib.sha256(text.encode()).hexdigest()[:16]
