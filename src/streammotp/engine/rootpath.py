"""Paths a project records about itself, kept relative to ``paths.root`` so a copied or moved project
folder finds its own files, never the original's.

The ``streammotp.checkpoint`` tag holds a run folder relative to the root (``runs/<date>/<time>``);
a checkpoint's config holds absolute paths as resolved when it was written, re-rooted on resume.
"""

from __future__ import annotations

from pathlib import Path
from typing import Any


def relative_to_root(path: str | Path, root: str | Path) -> str:
    """``path`` as recorded: relative to ``root`` (POSIX form) when inside it, else absolute."""
    path = Path(path).expanduser().resolve()
    root = Path(root).expanduser().resolve()
    return path.relative_to(root).as_posix() if path.is_relative_to(root) else str(path)


def from_root(recorded: str | Path, root: str | Path | None) -> Path:
    """A recorded path resolved against ``root`` (None: the current folder); an absolute one stays as it is."""
    return Path(root or ".").expanduser().resolve() / Path(recorded).expanduser()


def reroot(tree: Any, old_root: str, new_root: str) -> Any:
    """A copy of a plain config tree in which every string that is ``old_root`` or lies under it
    now lies under ``new_root`` instead (a project folder's own paths follow the folder)."""
    old, new = str(old_root).rstrip("/"), str(new_root).rstrip("/")
    if not old or old == new:
        return tree
    if isinstance(tree, dict):
        return {k: reroot(v, old, new) for k, v in tree.items()}
    if isinstance(tree, list):
        return [reroot(v, old, new) for v in tree]
    if isinstance(tree, str) and (tree == old or tree.startswith(old + "/")):
        return new + tree[len(old):]
    return tree
