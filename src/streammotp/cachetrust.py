"""Whether a cache on disk may be read: the one rule of the GT score cache and the frame cache.

A cache is read only when it is owned by this user and nobody else can write it: a file that another
user (or a world-writable folder) could have planted or replaced is rebuilt, never loaded, with one line
on stderr. The caches hold arrays and JSON only (no pickle), so even a file that passes this rule runs no
code when read; the rule keeps planted *values* out. Stdlib only (``motp-score`` imports it).
"""

from __future__ import annotations

import os
import stat
import sys
from pathlib import Path


def distrust(path: str | Path, st: os.stat_result | None = None) -> str | None:
    """Why the file or folder ``path`` (its ``lstat``, or ``st``) must not be read as a cache; None if it may."""
    st = os.lstat(path) if st is None else st
    if stat.S_ISLNK(st.st_mode):
        return "is a symbolic link"
    if st.st_uid != os.getuid():
        return f"is owned by uid {st.st_uid}, not by this user (uid {os.getuid()})"
    if st.st_mode & stat.S_IWOTH:
        return "is writable by every user"
    return None


def distrust_tree(folder: str | Path) -> str | None:
    """:func:`distrust` of ``folder`` and of everything under it (links not followed): the first reason found."""
    reason = distrust(folder)
    if reason is not None:
        return f"{folder} {reason}"
    for parent, dirs, files in os.walk(folder):
        for name in dirs + files:
            path = os.path.join(parent, name)
            reason = distrust(path)
            if reason is not None:
                return f"{path} {reason}"
    return None


def note_rebuild(what: str, path: str | Path, reason: str) -> None:
    """The one stderr line of a cache that is not loaded."""
    print(f"streammotp: {what} {path} not loaded ({reason}); rebuilding it", file=sys.stderr)
