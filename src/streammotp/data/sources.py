"""Training on several dataroots at once: ``data.sources``, each with its own detections and weight.

    data.sources=[{weight: 0.5}, {dataroot: D2, version: v1.0-mini, split: mini_train, detections: J2, weight: 0.5}]

A source's fields default to the main data config's (``data.dataroot``, ``data.version``,
``data.train_split``, ``detector.path``, ``data.splits_file``), so ``{weight: w}`` is the main train
split. With sources, training windows come from them only, while validation, model selection and
``motp-eval`` stay on the main dataroot (``data.tune_split``, else ``data.val_split``).

One frame store holds it all (the main dataroot's validation scenes, then each source's scenes under the
split name ``source<i>``; their scene names prefixed ``source<i>/``), with one detection capacity N:
``data.max_objects``, or when null the largest of the parts' own derived N (each part is then read
again at that N). The frame-shaping config (history, future, tracklets, min_score) is shared. The
combined store is cached like a single one (memory-mapped, keyed by its parts' cache keys).
"""

from __future__ import annotations

import hashlib
import json
import shutil
from collections.abc import Mapping, Sequence
from dataclasses import dataclass, fields, replace
from pathlib import Path
from typing import Any

from tensordict import TensorDict

from streammotp.atomic import atomic_dir

from .config import DataConfig
from .errors import DataError
from .store import FrameStore, load_frames

SOURCE_FIELDS = ("dataroot", "version", "split", "detections", "splits_file", "weight")


@dataclass(frozen=True)
class Source:
    dataroot: str
    version: str
    split: str
    detections: str
    weight: float
    splits_file: str | None = None

    def split_name(self, i: int) -> str:
        return f"source{i}"


def parse_sources(items: Sequence[Mapping[str, Any]] | None, data: DataConfig, detections: str) -> list[Source]:
    """``data.sources`` as Sources, defaults from the main config; DataError naming ``data.sources[i].field``."""
    out = []
    for i, item in enumerate(items or []):
        if not isinstance(item, Mapping):
            raise DataError(f"data.sources[{i}] must be a mapping with keys from {list(SOURCE_FIELDS)}, got {item!r}")
        unknown = sorted(set(item) - set(SOURCE_FIELDS))
        if unknown:
            raise DataError(f"data.sources[{i}]: unknown key(s) {unknown}; known: {list(SOURCE_FIELDS)}")
        if "weight" not in item:
            raise DataError(f"data.sources[{i}].weight is missing (a sampling weight > 0)")
        try:
            weight = float(item["weight"])
        except (TypeError, ValueError):
            raise DataError(f"data.sources[{i}].weight must be a number > 0, got {item['weight']!r}") from None
        if not weight > 0:
            raise DataError(f"data.sources[{i}].weight must be > 0, got {item['weight']!r}")
        src = Source(dataroot=str(item.get("dataroot") or data.dataroot), version=str(item.get("version") or data.version),
                     split=str(item.get("split") or data.train_split), detections=str(item.get("detections") or detections),
                     weight=weight, splits_file=item.get("splits_file", data.splits_file))
        if not Path(src.detections).is_file():
            raise DataError(f"data.sources[{i}].detections: {src.detections}: detection file not found")
        out.append(src)
    return out


def source_data_config(data: DataConfig, src: Source, max_objects: int | None) -> DataConfig:
    """The main frame-shaping config over a source's dataroot, version and split."""
    return replace(data, dataroot=src.dataroot, version=src.version, train_split=src.split, val_split=src.split,
                   tune_split=None, splits_file=src.splits_file, max_objects=max_objects, sources=[])


def load_with_sources(data: DataConfig, detections: str | Path, sources: Sequence[Source], cache_dir: str | Path | None,
                      main_splits: Sequence[str]) -> FrameStore:
    """One store: the main dataroot's ``main_splits`` then every source's split (``source<i>``), at one N."""
    def read(n):
        main = load_frames(replace(data, max_objects=n), detections, cache_dir, splits=list(main_splits))
        parts = [load_frames(source_data_config(data, s, n), s.detections, cache_dir, splits=[s.split]) for s in sources]
        return [main, *parts]

    stores = read(data.max_objects)
    n = max(s.max_objects for s in stores)
    if any(s.max_objects != n for s in stores):
        stores = read(n)
    key = hashlib.sha256(json.dumps({"parts": [s.key for s in stores], "max_objects": n}).encode()).hexdigest()[:20]
    index = _combined_index(stores, sources, key, n)
    if cache_dir is None:
        return FrameStore(_combined_frames(stores, None), index)

    import filelock

    root = Path(cache_dir) / "frames"
    root.mkdir(parents=True, exist_ok=True)
    final = root / key
    with filelock.FileLock(str(root / f"{key}.lock")):
        if not (final / "index.json").is_file():
            shutil.rmtree(final, ignore_errors=True)
            with atomic_dir(final) as tmp:
                _combined_frames(stores, tmp / "td")
                (tmp / "index.json").write_text(json.dumps(index), encoding="utf-8")
    return FrameStore(TensorDict.load_memmap(str(final / "td")), index, final)


def _combined_frames(stores: list[FrameStore], prefix: Path | None) -> TensorDict:
    """The parts' frames back to back (memory-mapped at ``prefix``, else in memory), with ``scene_id``
    and ``sample_idx`` renumbered to the combined store's scenes and rows."""
    total = sum(s.index["num_frames"] for s in stores)
    template = stores[0].frames[:1].expand(total)
    big = template.clone() if prefix is None else template.memmap_like(prefix=str(prefix))
    row = scene = 0
    for s in stores:
        n = s.index["num_frames"]
        big[row:row + n] = s.frames
        big["scene_id"][row:row + n] += scene
        big["sample_idx"][row:row + n] += row
        row += n
        scene += len(s.scenes)
    return big


def _combined_index(stores: list[FrameStore], sources: Sequence[Source], key: str, n: int) -> dict[str, Any]:
    main = stores[0]
    scenes, samples, splits = [], [], {name: list(ids) for name, ids in main.index["splits"].items()}
    row = 0
    for part, store in enumerate(stores):
        label = None if part == 0 else sources[part - 1].split_name(part - 1)
        first = len(scenes)
        for e in store.index["scenes"]:
            scenes.append({**e, "name": e["name"] if label is None else f"{label}/{e['name']}",
                           "start": e["start"] + row, "stop": e["stop"] + row,
                           "splits": e["splits"] if label is None else [label]})
        if label is not None:
            splits[label] = list(range(first, len(scenes)))
        samples.extend(store.index["samples"])
        row += store.index["num_frames"]
    described = [{**{f.name: getattr(src, f.name) for f in fields(Source)}, "split_name": src.split_name(i),
                  "key": st.key, "scenes": len(st.scenes), "frames": st.index["num_frames"],
                  "detections_sha256": st.index["detections_sha256"], "velocity_known": st.index["velocity_known"]}
                 for i, (src, st) in enumerate(zip(sources, stores[1:]))]
    content = json.dumps({"parts": [s.data_hash for s in stores], "max_objects": n}).encode()
    return {**main.index, "key": key, "data_hash": hashlib.sha256(content).hexdigest()[:20], "max_objects": n,
            "num_frames": row, "scenes": scenes, "samples": samples, "splits": splits, "main_key": main.key,
            "sources": described}
