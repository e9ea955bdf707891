"""Atomic writes: a file or folder appears complete under its name or not at all.

Everything is first written beside its target (same folder, so the rename stays on one file system) and
then moved over it with ``os.replace``; a reader, or a run that restarts after a crash, sees the old
content or the new one, never a part. Each writer gets a temp name of its own, so concurrent writers of
one target do not interleave.
"""

from __future__ import annotations

import json
import os
import shutil
from contextlib import contextmanager
from pathlib import Path
from typing import IO, Any, Callable, Iterator


def write_atomic(path: str | Path, write: Callable[[IO[bytes]], object], *, fsync: bool = True,
                 mode: int = 0o666) -> Path:
    """``write(f)`` into a binary temp file beside ``path``, then rename it over ``path``.

    ``fsync`` flushes the data to disk before the rename, so a power loss cannot leave ``path`` naming an
    empty file; leave it on for anything that is not cheap to rebuild. ``mode`` is the new file's permission
    (less the umask): ``0o600`` keeps it to this user. On failure the temp file is removed.
    """
    path = Path(path)
    tmp = path.with_name(f".{path.name}.{os.getpid()}-{os.urandom(4).hex()}.tmp")
    try:
        with os.fdopen(os.open(tmp, os.O_WRONLY | os.O_CREAT | os.O_EXCL | getattr(os, "O_BINARY", 0), mode),
                       "wb") as f:
            write(f)
            if fsync:
                f.flush()
                os.fsync(f.fileno())
        os.replace(tmp, path)
    except BaseException:
        tmp.unlink(missing_ok=True)
        raise
    return path


def write_bytes_atomic(path: str | Path, data: bytes, *, fsync: bool = True, mode: int = 0o666) -> Path:
    """``data`` as the whole content of ``path`` (see :func:`write_atomic`)."""
    return write_atomic(path, lambda f: f.write(data), fsync=fsync, mode=mode)


def write_text_atomic(path: str | Path, text: str, *, fsync: bool = True, mode: int = 0o666) -> Path:
    """``text`` (UTF-8) as the whole content of ``path`` (see :func:`write_atomic`)."""
    return write_bytes_atomic(path, text.encode("utf-8"), fsync=fsync, mode=mode)


def write_json_atomic(path: str | Path, obj: Any, *, fsync: bool = True, mode: int = 0o666, **dumps: Any) -> Path:
    """``json.dumps(obj, **dumps)`` as the content of ``path``. One ``dumps`` call on purpose: it uses the
    C encoder, which ``json.dump`` (streaming into a file) does not."""
    return write_text_atomic(path, json.dumps(obj, **dumps), fsync=fsync, mode=mode)


def fsync_dir(folder: str | Path) -> None:
    """Make the renames inside ``folder`` durable (a no-op where folders cannot be opened, e.g. Windows)."""
    try:
        fd = os.open(folder, os.O_RDONLY)
    except OSError:
        return
    try:
        os.fsync(fd)
    finally:
        os.close(fd)


@contextmanager
def atomic_dir(final: str | Path) -> Iterator[Path]:
    """A fresh, empty folder beside ``final`` to fill inside the ``with`` block; renamed to ``final`` when
    the block ends without error, removed when it raises. ``final`` must not exist (or be an empty folder)."""
    final = Path(final)
    tmp = final.with_name(f"{final.name}.tmp-{os.getpid()}")
    shutil.rmtree(tmp, ignore_errors=True)
    tmp.mkdir()
    try:
        yield tmp
    except BaseException:
        shutil.rmtree(tmp, ignore_errors=True)
        raise
    os.replace(tmp, final)
