"""On-disk cache of a split's :class:`GroundTruth`, so a scoring process skips parsing the tables.

Parsing ``sample_annotation.json`` (60 MB for 50 scenes, 1.3 GB for trainval) dominates a scoring
process; the GT it yields is small. The cache file is keyed by the resolved dataroot, version and
split, and is valid only while the *identity* of every input it was built from is unchanged: for
each table read (and ``splits.json`` / the devkit's ``splits.py``, and this package's GT-building
sources) the path, size and ``mtime_ns``. Any change rebuilds it. Writes are atomic (temp file in
the same folder, then ``os.replace``), so concurrent scorers never read a half-written file; not
fsynced: a file a power loss left empty or torn fails its checks and is rebuilt, and waiting for the
disk would cost a cold scoring more than building the GT.

Location: ``$STREAMMOTP_SCORE_CACHE`` if set (``off`` disables the cache), else
``$XDG_CACHE_HOME/streammotp/score`` (default ``~/.cache/streammotp/score``). A file is ``.npy`` records
back to back (read with ``allow_pickle=False``), the first a JSON head (the key, the tokens and the names
of the records after it): reading it runs no code. A cache file or folder not owned by this user,
writable by everyone, or that fails its checks is never read: the GT is rebuilt from the tables, with
one line on stderr (:mod:`streammotp.cachetrust`).
"""

from __future__ import annotations

import hashlib
import json
import os
from pathlib import Path

import numpy as np

from streammotp import cachetrust
from streammotp.evaluation import boxfilter, gt as gt_module, splits
from streammotp.evaluation.boxfilter import BikeRacks
from streammotp.evaluation.gt import GroundTruth, SampleGT, SceneGT, table_paths
from streammotp.nusc import classes as nusc_classes
from streammotp.nusc import jsonfile, tables as nusc_tables
from streammotp.nusc import splits as nusc_splits

FORMAT = 3  # 3: .npy records and JSON (2 was a pickle)
_WHAT = "GT score cache"


class _BadCache(ValueError):
    """A cache file that cannot be read as this module writes them."""


def cache_dir() -> Path | None:
    """Where cache files live, or None when ``STREAMMOTP_SCORE_CACHE=off``."""
    env = os.environ.get("STREAMMOTP_SCORE_CACHE")
    if env is not None:
        return None if env.strip().lower() in ("", "off", "0", "none") else Path(env)
    base = os.environ.get("XDG_CACHE_HOME") or str(Path.home() / ".cache")
    return Path(base) / "streammotp" / "score"


def _identity(dataroot: Path, version: str, split: str, splits_file: Path | None = None) -> list:
    """(path, size, mtime_ns) of every file the GT of this split is built from; a missing file is ('', -1, -1).
    As JSON values (lists), so that it compares equal to the key stored in a cache file."""
    files = list(table_paths(dataroot / version))
    files.append(nusc_splits.custom_splits_path(dataroot, version, splits_file))
    if splits.is_predefined(split):
        try:
            files.append(splits.devkit_source("nuscenes.utils.splits"))
        except splits.SplitError:
            pass
    files += [Path(m.__file__) for m in (gt_module, boxfilter, splits, nusc_splits, nusc_classes, nusc_tables, jsonfile)]
    files.append(Path(__file__))
    out = []
    for f in files:
        try:
            st = os.stat(f)
            out.append([str(f), st.st_size, st.st_mtime_ns])
        except OSError:
            out.append([str(f), -1, -1])
    return [FORMAT, str(dataroot), version, split, out]


def cache_path(folder: Path, dataroot: Path, version: str, split: str, splits_file: Path | None = None) -> Path:
    digest = hashlib.sha1(f"{dataroot}\0{version}\0{split}\0{splits_file or ''}".encode()).hexdigest()[:20]
    return folder / f"gt-{digest}.arrays"


def load_cached(dataroot: str | Path, version: str, split: str, splits_file: str | Path | None = None) -> GroundTruth:
    """The split's GT from the cache when its key matches the tables now on disk, else built and cached."""
    folder = cache_dir()
    if folder is None:
        return GroundTruth.load(dataroot, version, split, splits_file)
    root = Path(dataroot).resolve()
    sfile = Path(splits_file).resolve() if splits_file else None
    key = _identity(root, version, split, sfile)
    path = cache_path(folder, root, version, split, sfile)
    writable = True
    if folder.is_dir():
        reason = cachetrust.distrust(folder)
        if reason is not None:  # another user could swap files in it: neither read nor write it
            cachetrust.note_rebuild(_WHAT, folder, f"the folder {reason}")
            writable = False
        else:
            try:
                gt = _read(path, key)
                if gt is not None:
                    gt.dataroot = str(dataroot)
                    return gt
            except _BadCache as err:
                cachetrust.note_rebuild(_WHAT, path, str(err))
    gt = GroundTruth.load(dataroot, version, split, splits_file)
    gt.split_boxes()  # the vectorised prediction metrics read these: build them once, with the cache
    gt.box_futures()
    if writable and _identity(root, version, split, sfile) == key:  # tables unchanged while we read them
        _write_atomic(path, lambda f: _write_records(f, *_records(key, gt)))
    return gt


def _read(path: Path, key: list) -> GroundTruth | None:
    """The GT in the cache file at ``path`` if its key is ``key``; None when there is no file or it is stale;
    :class:`_BadCache` when it must not or cannot be read."""
    try:
        fd = os.open(path, os.O_RDONLY | getattr(os, "O_NOFOLLOW", 0))
    except FileNotFoundError:
        return None
    except OSError as err:  # e.g. a symbolic link (O_NOFOLLOW)
        raise _BadCache(f"cannot be opened safely: {err.strerror}") from None
    with os.fdopen(fd, "rb") as f:
        reason = cachetrust.distrust(path, os.fstat(fd))
        if reason is not None:
            raise _BadCache(reason)
        try:
            meta = jsonfile.parse_json(_record(f, "meta", np.uint8, 1).tobytes())
            if not isinstance(meta, dict) or not isinstance(meta.get("members"), list):
                raise _BadCache("not a GT cache file (no head)")
            arrays = {name: np.lib.format.read_array(f, allow_pickle=False) for name in meta["members"]}
        except _BadCache:
            raise
        except Exception as err:  # noqa: BLE001 - any failure to read it as arrays means a bad file
            raise _BadCache(f"not a GT cache file ({type(err).__name__}: {err})") from None
    if not isinstance(meta.get("key"), list):
        raise _BadCache("not a GT cache file (no key)")
    if meta["key"] != key:
        return None  # the tables (or this code) changed since it was written: stale, not broken
    try:
        return _from_arrays(meta, arrays)
    except (KeyError, TypeError, ValueError, IndexError) as err:
        raise _BadCache(f"inconsistent contents ({type(err).__name__}: {err})") from None


def _text(obj: object) -> np.ndarray:
    data = jsonfile.orjson.dumps(obj) if jsonfile.orjson is not None else json.dumps(obj).encode()
    return np.frombuffer(data, dtype=np.uint8)


def _write_records(f, head: dict, arrays: dict[str, np.ndarray]) -> None:
    """The head (with the names of the records after it) as JSON text, then each array, as ``.npy`` records."""
    for a in [_text({**head, "members": list(arrays)}), *arrays.values()]:
        np.lib.format.write_array(f, np.ascontiguousarray(a), allow_pickle=False)


def _record(f, name: str, dtype, ndim: int) -> np.ndarray:
    return _member({name: np.lib.format.read_array(f, allow_pickle=False)}, name, dtype, ndim)


def _member(arrays: dict[str, np.ndarray], name: str, dtype, ndim: int, tail: tuple = ()) -> np.ndarray:
    a = arrays[name]
    if a.dtype != np.dtype(dtype) or a.ndim != ndim or a.shape[1:] != tail:
        raise _BadCache(f"record {name!r} has dtype {a.dtype} and shape {a.shape}")
    return a


def _records(key: list, gt: GroundTruth) -> tuple[dict, dict[str, np.ndarray]]:
    """Everything of ``gt``: the head (key, tokens, names) for JSON, and plain arrays (the links' tokens as
    JSON text, parsed on first use)."""
    samples = [s for sc in gt.scenes for s in sc.samples]
    links = gt.links
    fut_xy, fut_t = gt.box_futures()
    meta = {"key": key, "version": gt.version, "split": gt.split, "predefined": gt.predefined,
            "scenes": [[sc.token, sc.name, len(sc.samples)] for sc in gt.scenes], "samples": [s.token for s in samples],
            "sample_tokens": gt.sample_tokens, "all_samples": list(gt.sample_timestamp),
            "instance": [i for s in samples for i in s.instance], "ann": [a for s in samples for a in s.ann]}
    return meta, {
        "links": _text({"token": links.token, "next": links.next, "sample": links.sample, "instance": links.instance}),
        "links_xy": np.asarray(links.xy, dtype=np.float64).reshape(-1, 2),
        "timestamp": np.array([s.timestamp for s in samples], dtype=np.int64),
        "all_timestamps": np.array(list(gt.sample_timestamp.values()), dtype=np.int64),
        "ego": np.array([s.ego_xyz for s in samples], dtype=np.float64).reshape(-1, 3),
        "boxes": np.array([len(s.cls) for s in samples], dtype=np.int64),
        "cls": np.concatenate([s.cls for s in samples] + [np.zeros(0, np.int64)]).astype(np.int64),
        "xyz": np.concatenate([s.xyz.reshape(-1, 3) for s in samples] + [np.zeros((0, 3))]).astype(np.float64),
        "racks": np.array([len(s.racks) for s in samples], dtype=np.int64),
        "rack_origin": np.concatenate([s.racks.origin for s in samples] + [np.zeros((0, 3))]).astype(np.float64),
        "rack_axes": np.concatenate([s.racks.axes for s in samples] + [np.zeros((0, 3, 3))]).astype(np.float64),
        "future_xy": np.asarray(fut_xy, dtype=np.float64), "future_t": np.asarray(fut_t, dtype=np.float64),
    }


def _from_arrays(meta: dict, arrays: dict[str, np.ndarray]) -> GroundTruth:
    """The inverse of :func:`_records`, every length checked against the others."""
    samples, instance, ann = meta["samples"], meta["instance"], meta["ann"]
    n = len(samples)
    timestamp = _member(arrays, "timestamp", np.int64, 1)
    ego = _member(arrays, "ego", np.float64, 2, (3,))
    boxes, racks = _member(arrays, "boxes", np.int64, 1), _member(arrays, "racks", np.int64, 1)
    cls, xyz = _member(arrays, "cls", np.int64, 1), _member(arrays, "xyz", np.float64, 2, (3,))
    origin = _member(arrays, "rack_origin", np.float64, 2, (3,))
    axes = _member(arrays, "rack_axes", np.float64, 3, (3, 3))
    n_boxes = len(cls)
    fut_xy = _member(arrays, "future_xy", np.float64, 3, (2 * GroundTruth.FUTURE_SECONDS, 2))
    fut_t = _member(arrays, "future_t", np.float64, 2, (2 * GroundTruth.FUTURE_SECONDS,))
    all_samples, all_ts = meta["all_samples"], _member(arrays, "all_timestamps", np.int64, 1)
    lengths = {"timestamp": len(timestamp), "ego": len(ego), "boxes": len(boxes), "racks": len(racks)}
    if any(v != n for v in lengths.values()) or sum(c for _, _, c in meta["scenes"]) != n:
        raise ValueError(f"{n} samples but per-sample arrays of {lengths}")
    if not (int(boxes.sum()) == n_boxes == len(xyz) == len(instance) == len(ann) == len(fut_xy) == len(fut_t)):
        raise ValueError("the box arrays differ in length")
    if int(racks.sum()) != len(origin) or len(origin) != len(axes) or len(all_samples) != len(all_ts):
        raise ValueError("the rack or sample-timestamp arrays differ in length")
    if (boxes < 0).any() or (racks < 0).any():
        raise ValueError("negative counts")
    b = np.concatenate([[0], np.cumsum(boxes)]).tolist()
    r = np.concatenate([[0], np.cumsum(racks)]).tolist()
    per_sample = [SampleGT(token=samples[i], timestamp=int(timestamp[i]), ego_xyz=ego[i],
                           instance=instance[b[i]:b[i + 1]], ann=ann[b[i]:b[i + 1]], cls=cls[b[i]:b[i + 1]],
                           xyz=xyz[b[i]:b[i + 1]], racks=BikeRacks(origin[r[i]:r[i + 1]], axes[r[i]:r[i + 1]]))
                  for i in range(n)]
    it = iter(per_sample)
    scenes = [SceneGT(token=tok, name=name, samples=[next(it) for _ in range(count)])
              for tok, name, count in meta["scenes"]]
    links_xy = _member(arrays, "links_xy", np.float64, 2, (2,))
    sample_timestamp = dict(zip(all_samples, all_ts.tolist()))
    return GroundTruth(
        dataroot="", version=meta["version"], split=meta["split"], scenes=scenes,
        sample_tokens=meta["sample_tokens"], all_sample_tokens=frozenset(sample_timestamp),
        predefined=bool(meta["predefined"]), sample_timestamp=sample_timestamp,
        _links=(_member(arrays, "links", np.uint8, 1).tobytes(), links_xy), _box_futures=(fut_xy, fut_t))


def _write_atomic(path: Path, write) -> None:
    """:func:`streammotp.atomic.write_atomic`, where a folder that cannot be written (read-only, full) only
    costs speed."""
    from streammotp.atomic import write_atomic  # only when writing: a cache hit should not pay for its import

    try:
        path.parent.mkdir(parents=True, exist_ok=True, mode=0o700)
        write_atomic(path, write, mode=0o600, fsync=False)
    except OSError:
        pass
