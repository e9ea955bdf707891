"""``load_frames``: build (or load from the cache) every frame record of the requested splits.

Cache layout under ``cache_dir`` (``paths.cache``): ``frames/<key>/td/`` is the memory-mapped
TensorDict ``[num_frames]`` and ``frames/<key>/index.json`` the sidecar (scenes, sample tokens per
frame, instance tokens per scene, split membership, drop counters, hashes). ``<key>`` hashes the
inputs: dataroot identity (resolved path, version, size + mtime of the 13 tables and splits.json),
the detection file's sha256, the frame-shaping config and the split scene lists. ``data_hash`` (the
runs' ``streammotp.data_hash``) hashes the same inputs by content: the tables' bytes instead of their
path and mtimes, so two copies of one dataset agree; it is computed once, when the entry is built. A build writes into
a temporary folder renamed into place under a file lock, so concurrent processes never see a half cache.

The cache holds memmaps and JSON only and is loaded with ``allow_pickle=False``: a cache entry that is not
owned by this user, that anyone can write (:mod:`streammotp.cachetrust`), that holds a file this module
does not write (a planted ``other.pickle``) or that fails to load as written is never used: it is rebuilt,
with one line on stderr.
"""

from __future__ import annotations

import hashlib
import json
import math
import os
import shutil
from collections.abc import Mapping, Sequence
from dataclasses import asdict, dataclass
from pathlib import Path
from typing import Any

import numpy as np
import torch
from tensordict import TensorDict

from streammotp import cachetrust
from streammotp.atomic import atomic_dir
from streammotp.nusc.jsonfile import parse_json

from .config import DataConfig, data_config
from .detections import file_sha256, read_detections
from .errors import DataError
from .frames import FrameShape, SceneCounts, build_scene
from .inputs import check_inputs, detection_path
from .splits import custom_splits_path
from .tables import DEVKIT_TABLES, read_dataroot, table_path, check_tables_exist

CACHE_FORMAT = 3  # 2: trk/gt_inst (the tracklet's association label), vel_known; 3: index data_hash
_WHAT = "frame cache"


class _BadCache(ValueError):
    """A frame cache entry that must not or cannot be loaded."""


@dataclass(frozen=True)
class SceneInfo:
    name: str
    token: str
    start: int  # first frame (row of FrameStore.frames)
    stop: int  # one past the last frame
    splits: tuple[str, ...]

    @property
    def num_frames(self) -> int:
        return self.stop - self.start


class FrameStore:
    """Frame records of some scenes: ``frames`` is a TensorDict ``[num_frames]`` (scenes contiguous,
    keyframes in temporal order; memory-mapped when cached: treat it as read-only, since views of it
    write through to the cache); ``index`` the parsed ``index.json``."""

    def __init__(self, frames: TensorDict, index: dict[str, Any], path: Path | None = None):
        self.frames = frames
        self.index = index
        self.path = path
        self.scenes = [SceneInfo(s["name"], s["token"], s["start"], s["stop"], tuple(s["splits"]))
                       for s in index["scenes"]]
        self._by_name = {s.name: i for i, s in enumerate(self.scenes)}

    @property
    def key(self) -> str:
        return self.index["key"]

    @property
    def data_hash(self) -> str:
        """What the frames were built from, by content (not where the dataroot lies)."""
        return self.index["data_hash"]

    @property
    def max_objects(self) -> int:
        return int(self.index["max_objects"])

    def scene_id(self, scene: int | str) -> int:
        if isinstance(scene, str):
            if scene not in self._by_name:
                raise DataError(f"scene {scene!r} is not in this frame store ({len(self.scenes)} scenes)")
            return self._by_name[scene]
        if not 0 <= scene < len(self.scenes):
            raise DataError(f"scene id {scene} out of range [0, {len(self.scenes)})")
        return int(scene)

    def scene_frames(self, scene: int | str) -> TensorDict:
        """Every keyframe of one scene in temporal order, ``[T]``; ``is_init`` is true at frame 0 only.

        An in-memory copy: slicing the memmap directly would give views through which an in-place
        edit writes into the cache on disk."""
        s = self.scenes[self.scene_id(scene)]
        return self.frames[s.start:s.stop].clone()

    def split_scene_ids(self, split: str) -> list[int]:
        if split not in self.index["splits"]:
            raise DataError(f"split {split!r} was not loaded; this store has {sorted(self.index['splits'])}")
        return list(self.index["splits"][split])

    def sample_tokens(self, scene: int | str) -> list[str]:
        s = self.scenes[self.scene_id(scene)]
        return self.index["samples"][s.start:s.stop]

    def instance_tokens(self, scene: int | str) -> list[str]:
        """Scene-local GT instance index -> instance token (``det/gt_inst``, ``trk/id`` in training)."""
        return self.index["scenes"][self.scene_id(scene)]["instances"]


def _dataroot_files(dataroot: str | Path, version: str) -> list[Path]:
    check_tables_exist(Path(dataroot), version)
    files = [table_path(Path(dataroot), version, t) for t in DEVKIT_TABLES] + [custom_splits_path(dataroot, version)]
    return [p for p in files if p.exists()]


def dataroot_identity(dataroot: str | Path, version: str) -> dict[str, Any]:
    """Where the dataroot is and its tables' size + mtime: cheap to check, so it keys the cache."""
    stats = {p.name: [p.stat().st_size, p.stat().st_mtime_ns] for p in _dataroot_files(dataroot, version)}
    return {"dataroot": str(Path(dataroot).resolve()), "version": version, "tables": stats}


def data_hash(ident: Mapping[str, Any], dataroot: str | Path) -> str:
    """``ident`` (see :func:`load_frames`) by content: the tables' sha256 instead of the dataroot's path and mtimes."""
    content = {k: v for k, v in ident.items() if k != "dataroot"}
    content["tables"] = {p.name: file_sha256(p) for p in _dataroot_files(dataroot, ident["version"])}
    return hashlib.sha256(json.dumps(content, sort_keys=True).encode()).hexdigest()[:20]


def load_frames(
    data: DataConfig | Mapping[str, Any],
    detections: str | Path,
    cache_dir: str | Path | None = None,
    splits: Sequence[str] | None = None,
    rebuild: bool = False,
) -> FrameStore:
    """Frame records of the scenes of ``splits`` (default: ``data.train_split``, ``data.val_split`` and
    ``data.tune_split``).

    ``detections``: a detection-results JSON. ``cache_dir``: where to keep the memmap cache
    (``None`` = build in memory, no cache). A scene named by a split but absent from the dataroot is
    skipped and counted in ``index['missing_scenes']``; a split with no scene present is an error.
    """
    cfg = data if isinstance(data, DataConfig) else data_config(data)
    split_lists = check_inputs(cfg, detections, splits)
    det_path = Path(detections)
    ident = {
        "format": CACHE_FORMAT, **dataroot_identity(cfg.dataroot, cfg.version),
        "detections_sha256": file_sha256(det_path), "frames": cfg.frame_key(), "splits": split_lists,
    }
    key = hashlib.sha256(json.dumps(ident, sort_keys=True).encode()).hexdigest()[:20]
    if cache_dir is None:
        frames, index = _build(cfg, det_path, split_lists, ident, key)
        return FrameStore(frames, index)

    import filelock

    root = Path(cache_dir) / "frames"
    root.mkdir(parents=True, exist_ok=True)
    reason = cachetrust.distrust(root)
    if reason is not None:  # another user could swap entries in it: neither read nor write it
        cachetrust.note_rebuild(_WHAT, root, f"the folder {reason}")
        frames, index = _build(cfg, det_path, split_lists, ident, key)
        return FrameStore(frames, index)
    final = root / key
    with filelock.FileLock(str(root / f"{key}.lock")):
        if final.exists() and not rebuild:
            try:
                return _open(final, key)
            except _BadCache as err:
                cachetrust.note_rebuild(_WHAT, final, str(err))
        frames, index = _build(cfg, det_path, split_lists, ident, key)
        try:
            if final.exists():
                shutil.rmtree(final)
        except OSError:  # e.g. another user's entry: not ours to replace, so this run goes without the cache
            return FrameStore(frames, index)
        with atomic_dir(final) as tmp:
            frames.memmap(prefix=str(tmp / "td"))
            (tmp / "index.json").write_text(json.dumps(index), encoding="utf-8")
        return _open(final, key)


def _open(final: Path, key: str) -> FrameStore:
    """The cache entry ``final`` as written by :func:`load_frames` for ``key``, or :class:`_BadCache`."""
    reason = cachetrust.distrust_tree(final)
    if reason is not None:
        raise _BadCache(reason)
    for parent, _, files in os.walk(final):
        for name in files:
            if not (name.endswith(".memmap") or name == "meta.json" or (name == "index.json" and parent == str(final))):
                raise _BadCache(f"{os.path.join(parent, name)} is no file this cache writes")
    try:
        index = parse_json((final / "index.json").read_bytes())
        if not isinstance(index, dict) or index.get("key") != key or index.get("format") != CACHE_FORMAT:
            raise _BadCache("its index.json is not the index of this cache entry")
        frames = TensorDict.load_memmap(str(final / "td"), allow_pickle=False)
        if tuple(frames.batch_size) != (int(index["num_frames"]),):
            raise _BadCache(f"its frames have batch size {tuple(frames.batch_size)}, its index {index['num_frames']}")
        return FrameStore(frames, index, final)
    except _BadCache:
        raise
    except Exception as err:  # noqa: BLE001 - any failure to load it as written means a bad entry
        raise _BadCache(f"cannot be loaded ({type(err).__name__}: {err})") from None


def _build(cfg: DataConfig, det_path: Path, split_lists: dict[str, list[str]], ident: dict, key: str):
    root = read_dataroot(cfg.dataroot, cfg.version)
    by_name = root.scene_by_name()
    chosen: set[str] = set()
    missing: dict[str, int] = {}
    for split, names in split_lists.items():
        present = [n for n in names if n in by_name]
        if not present and split == cfg.tune_split and split not in (cfg.train_split, cfg.val_split):
            raise DataError(f"data.tune_split={split!r} has no scene in {cfg.dataroot} (a synthetic dataroot "
                            f"written before synth_tune existed, or too few train scenes): re-run `motp-data synth`, "
                            f"name another split, or set data.tune_split=null to validate on data.val_split")
        if not present:
            raise DataError(f"split {split!r}: none of its {len(names)} scenes is in "
                            f"{Path(cfg.dataroot) / cfg.version / 'scene.json'}")
        missing[split] = len(names) - len(present)
        chosen.update(present)
    scenes = [root.scenes[by_name[n]] for n in sorted(chosen)]
    all_tokens = [t for s in root.scenes for t in s.sample_tokens]
    dets, det_counts = read_detections(det_path, all_tokens, cfg.min_score)

    n = cfg.max_objects
    if n is None:
        most = max((len(dets[t]) for s in scenes for t in s.sample_tokens), default=0)
        n = max(8, int(math.ceil(most / 8) * 8))
    shape = FrameShape(max_objects=int(n), history_len=cfg.history_len, future_len=cfg.future_len)

    parts, entries, samples = [], [], []
    total = SceneCounts()
    start = 0
    for sid, scene in enumerate(scenes):
        rec, counts = build_scene(scene, [dets[t] for t in scene.sample_tokens], shape, cfg.tracklets)
        rec["scene_id"][:] = sid
        rec["vel_known"] = np.full(scene.num_frames, det_counts.velocity_known)
        rec["sample_idx"][:] = np.arange(start, start + scene.num_frames)
        parts.append(rec)
        for f in ("dropped_over_max", "detections", "matched", "gt_boxes"):
            setattr(total, f, getattr(total, f) + getattr(counts, f))
        entries.append({
            "name": scene.name, "token": scene.token, "start": start, "stop": start + scene.num_frames,
            "splits": [s for s, names in split_lists.items() if scene.name in names],
            "instances": scene.instance_tokens,
        })
        samples.extend(scene.sample_tokens)
        start += scene.num_frames
    frames = _stack(parts, start)
    index = {
        "format": CACHE_FORMAT, "key": key, "data_hash": data_hash(ident, cfg.dataroot),
        "dataroot": ident["dataroot"], "version": cfg.version,
        "detections": str(det_path.resolve()), "detections_sha256": ident["detections_sha256"],
        "splits_file": str(Path(cfg.splits_file).resolve()) if cfg.splits_file else None,
        "velocity_known": det_counts.velocity_known,
        "config": asdict(cfg), "max_objects": shape.max_objects, "num_frames": start,
        "scenes": entries, "samples": samples,
        "splits": {s: [i for i, e in enumerate(entries) if s in e["splits"]] for s in split_lists},
        "missing_scenes": missing,
        "counters": {"detections": det_counts.as_dict(), "frames": asdict(total)},
    }
    return frames, index


def _stack(parts: list[dict], num_frames: int) -> TensorDict:
    def cat(vals: list) -> Any:
        if isinstance(vals[0], dict):
            return {k: cat([v[k] for v in vals]) for k in vals[0]}
        return torch.from_numpy(np.ascontiguousarray(np.concatenate(vals, axis=0)))

    return TensorDict(cat(parts), batch_size=[num_frames])


def load_frames_from_cfg(cfg: Mapping[str, Any], splits: Sequence[str] | None = None) -> FrameStore:
    """``load_frames`` from the root Hydra config: ``cfg.data``, ``cfg.detector.path``, ``cfg.paths.cache``."""
    cache = cfg["paths"]["cache"] if "paths" in cfg else None
    return load_frames(cfg["data"], detection_path(cfg), cache, splits=splits)
