"""On-disk cache of a split's :class:`GroundTruth`, so a scoring process skips parsing the tables.

Parsing ``sample_annotation.json`` (60 MB for 50 scenes, 1.3 GB for trainval) dominates a scoring
process; the GT it yields is small. The cache file is keyed by the resolved dataroot, version and
split, and is valid only while the *identity* of every input it was built from is unchanged: for
each table read (and ``splits.json`` / the devkit's ``splits.py``, and this package's GT-building
sources) the path, size and ``mtime_ns``. Any change rebuilds it. Writes are atomic (temp file in
the same folder, then ``os.replace``), so concurrent scorers never read a half-written file.

Location: ``$STREAMMOTP_SCORE_CACHE`` if set (``off`` disables the cache), else
``$XDG_CACHE_HOME/streammotp/score`` (default ``~/.cache/streammotp/score``). The files are pickles
written by this module; like any cache folder, it must not be writable by others.
"""

from __future__ import annotations

import hashlib
import os
import pickle
from pathlib import Path

from streammotp.evaluation import annotation_table, boxfilter, gt as gt_module, splits
from streammotp.evaluation.gt import GroundTruth, table_paths
from streammotp.nusc import classes as nusc_classes
from streammotp.nusc import splits as nusc_splits

FORMAT = 2  # 2: annotation links stored as columns (gt.AnnotationLinks)


def cache_dir() -> Path | None:
    """Where cache files live, or None when ``STREAMMOTP_SCORE_CACHE=off``."""
    env = os.environ.get("STREAMMOTP_SCORE_CACHE")
    if env is not None:
        return None if env.strip().lower() in ("", "off", "0", "none") else Path(env)
    base = os.environ.get("XDG_CACHE_HOME") or str(Path.home() / ".cache")
    return Path(base) / "streammotp" / "score"


def _identity(dataroot: Path, version: str, split: str, splits_file: Path | None = None) -> tuple:
    """(path, size, mtime_ns) of every file the GT of this split is built from; a missing file is ('', -1, -1)."""
    files = list(table_paths(dataroot / version))
    files.append(nusc_splits.custom_splits_path(dataroot, version, splits_file))
    if splits.is_predefined(split):
        try:
            files.append(splits.devkit_source("nuscenes.utils.splits"))
        except splits.SplitError:
            pass
    files += [Path(m.__file__) for m in (gt_module, annotation_table, boxfilter, splits, nusc_splits, nusc_classes)]
    files.append(Path(__file__))
    out = []
    for f in files:
        try:
            st = os.stat(f)
            out.append((str(f), st.st_size, st.st_mtime_ns))
        except OSError:
            out.append((str(f), -1, -1))
    return (FORMAT, str(dataroot), version, split, tuple(out))


def cache_path(folder: Path, dataroot: Path, version: str, split: str, splits_file: Path | None = None) -> Path:
    digest = hashlib.sha1(f"{dataroot}\0{version}\0{split}\0{splits_file or ''}".encode()).hexdigest()[:20]
    return folder / f"gt-{digest}.pkl"


def load_cached(dataroot: str | Path, version: str, split: str, splits_file: str | Path | None = None) -> GroundTruth:
    """The split's GT from the cache when its key matches the tables now on disk, else built and cached."""
    folder = cache_dir()
    if folder is None:
        return GroundTruth.load(dataroot, version, split, splits_file)
    root = Path(dataroot).resolve()
    sfile = Path(splits_file).resolve() if splits_file else None
    key = _identity(root, version, split, sfile)
    path = cache_path(folder, root, version, split, sfile)
    try:
        with open(path, "rb") as f:
            stored_key, gt = pickle.load(f)
        if stored_key == key and isinstance(gt, GroundTruth):
            gt.dataroot = str(dataroot)
            return gt
    except (OSError, EOFError, pickle.UnpicklingError, ValueError, TypeError, AttributeError, ImportError):
        pass
    gt = GroundTruth.load(dataroot, version, split, splits_file)
    gt.split_boxes()  # the vectorised prediction metrics read these: build them once, with the cache
    gt.box_futures()
    if _identity(root, version, split, sfile) == key:  # tables unchanged while we read them
        _write_atomic(path, (key, gt))
    return gt


def _write_atomic(path: Path, obj: object) -> None:
    import tempfile  # only when writing: a cache hit should not pay for its import

    try:
        path.parent.mkdir(parents=True, exist_ok=True)
        fd, tmp = tempfile.mkstemp(prefix=path.name + ".", suffix=".tmp", dir=path.parent)
        try:
            with os.fdopen(fd, "wb") as f:
                pickle.dump(obj, f, protocol=pickle.HIGHEST_PROTOCOL)
            os.replace(tmp, path)
        except BaseException:
            os.unlink(tmp)
            raise
    except OSError:
        pass  # a read-only or full cache folder only costs speed
