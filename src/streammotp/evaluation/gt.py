"""Ground truth of one split, read once from a nuScenes-format dataroot and reused for every scoring.

Reads the v1.0 JSON tables directly (no devkit import, so it is fast) and rebuilds exactly the
joins the devkit builds at load time: ``sample['anns']`` (annotation table order), the LIDAR_TOP
keyframe of each sample, its ego pose, and the tracking class of each annotation. GT boxes are
filtered as nuscenes-devkit 1.2.0's ``filter_eval_boxes`` does (class range, points, bike racks).
"""

from __future__ import annotations

from dataclasses import dataclass, field
from functools import cached_property
from operator import itemgetter
from pathlib import Path

import numpy as np

from streammotp.evaluation.boxfilter import BikeRacks, keep_mask
from streammotp.cli_errors import InputError
from streammotp.evaluation.splits import is_predefined, predefined_splits, scenes_of_split
from streammotp.nusc.classes import (
    BICYCLE_RACK_CATEGORY,
    TRACKING_CLASSES,
    category_to_tracking_name,
)
from streammotp.nusc.jsonfile import parse_json
from streammotp.nusc.tables import Annotations, check_annotations, index_records, read_table, vectors


_NOT_TRACKED, _RACK = -1, -2  # instance codes besides a tracking class index


class DatarootError(InputError, ValueError):
    """The dataroot's tables are missing or inconsistent."""


@dataclass
class SampleGT:
    """Filtered GT boxes of one keyframe (those the tracking evaluation keeps), in ``sample['anns']`` order."""

    token: str
    timestamp: int
    ego_xyz: np.ndarray  # [3] ego pose of the LIDAR_TOP keyframe
    instance: list[str]  # [n] instance tokens (the GT tracking_id)
    ann: list[str]  # [n] annotation tokens
    cls: np.ndarray  # [n] int64 tracking class index
    xyz: np.ndarray  # [n, 3] float64 box centres, global
    racks: BikeRacks  # bicycle racks annotated in this sample (they filter bicycles / motorcycles)


@dataclass
class SceneGT:
    token: str
    name: str
    samples: list[SampleGT]  # chronological (first_sample_token -> next ...)


@dataclass
class GroundTruth:
    """Everything the metrics need from a dataroot for one split; build it with :meth:`load`."""

    dataroot: str
    version: str
    split: str
    scenes: list[SceneGT]
    sample_tokens: list[str]  # split samples in sample-table order (the devkit's order)
    all_sample_tokens: frozenset[str]  # every sample of the dataroot (to tell 'unknown' from 'not in split')
    predefined: bool
    sample_timestamp: dict[str, int] = field(repr=False)  # every sample of the dataroot -> µs
    _links: "AnnotationLinks | tuple[bytes, np.ndarray]" = field(repr=False, compare=False)  # tuple: from the cache
    _boxes: tuple | None = field(default=None, repr=False, compare=False)
    _box_futures: tuple | None = field(default=None, repr=False, compare=False)

    FUTURE_SECONDS = 6  # the longest prediction horizon: :meth:`box_futures` is built for it

    @property
    def links(self) -> "AnnotationLinks":
        """Every annotation of the split's samples, as columns. From the on-disk cache (:mod:`.gtcache`) they
        come as their tokens' JSON text, parsed on first use: scoring reads :meth:`box_futures` and
        :meth:`split_boxes`, and the ~5 x 10^4-10^6 link entries would be most of a cache read."""
        if isinstance(self._links, tuple):
            text, xy = self._links
            cols = parse_json(text)
            self._links = AnnotationLinks(token=cols["token"], next=cols["next"], sample=cols["sample"],
                                          instance=cols["instance"], xy=xy)
        return self._links

    @cached_property
    def ann_next(self) -> dict[str, str]:
        """Annotation token -> next annotation token ('' = none)."""
        return dict(zip(self.links.token, self.links.next))

    @cached_property
    def ann_xy(self) -> dict[str, tuple[float, float]]:
        """Annotation token -> global xy."""
        return dict(zip(self.links.token, map(tuple, self.links.xy.tolist())))

    @cached_property
    def ann_sample(self) -> dict[str, str]:
        """Annotation token -> sample token."""
        return dict(zip(self.links.token, self.links.sample))

    @cached_property
    def ann_instance(self) -> dict[str, str]:
        """Annotation token -> instance token."""
        return dict(zip(self.links.token, self.links.instance))

    @property
    def samples(self) -> dict[str, SampleGT]:
        return {s.token: s for sc in self.scenes for s in sc.samples}

    def num_boxes(self) -> int:
        return sum(len(s.instance) for sc in self.scenes for s in sc.samples)

    def future_chain(self, ann_token: str, seconds: float) -> tuple[list[tuple[float, float]], list[float]]:
        """The annotations ``future_xy(ann, seconds)`` returns, with their elapsed seconds; since the chain's
        timestamps increase, ``future_xy(ann, s)`` for any ``s <= seconds`` is a prefix of it."""
        if seconds <= 0:
            return [], []
        limit = seconds + 0.15
        t0 = self.sample_timestamp[self.ann_sample[ann_token]]
        xy: list[tuple[float, float]] = []
        times: list[float] = []
        max_n = int(2 * seconds)
        tok = ann_token
        elapsed = 0.0
        while elapsed <= limit and len(xy) < max_n:
            tok = self.ann_next.get(tok, "")
            if tok == "":
                break
            elapsed = abs(self.sample_timestamp[self.ann_sample[tok]] - t0) / 1e6
            if elapsed < limit:
                xy.append(self.ann_xy[tok])
                times.append(elapsed)
        return xy, times

    def split_boxes(self) -> tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray, list[str]]:
        """Every split GT box flattened, built once: sample position in ``sample_tokens`` [B], index in its
        sample [B], class [B], global xy [B, 2], annotation token [B]."""
        if self._boxes is None:
            samples = self.samples
            split = [samples[t] for t in self.sample_tokens]
            sizes = np.array([len(s.cls) for s in split], dtype=np.int64)
            pos = np.repeat(np.arange(len(split), dtype=np.int64), sizes)
            idx = np.arange(int(sizes.sum()), dtype=np.int64) - np.repeat(np.cumsum(sizes) - sizes, sizes)
            cls = np.concatenate([np.asarray(s.cls, dtype=np.int64) for s in split] + [np.zeros(0, np.int64)])
            xy = np.concatenate([np.asarray(s.xyz, dtype=np.float64).reshape(-1, 3)[:, :2] for s in split]
                                + [np.zeros((0, 2))])
            self._boxes = (pos, idx, cls, np.ascontiguousarray(xy), [a for s in split for a in s.ann])
        return self._boxes

    def box_futures(self) -> tuple[np.ndarray, np.ndarray]:
        """:meth:`future_chain` (``FUTURE_SECONDS``) of every split box, in :meth:`split_boxes` order, built once
        (and cached on disk with the GT): xy [B, 2*FUTURE_SECONDS, 2], elapsed s [B, 2*FUTURE_SECONDS], +inf
        where the chain is shorter. What prediction scoring reads (no token lookups)."""
        if self._box_futures is None:
            # future_chain for every box at once: one vectorised step along the `next` links per keyframe.
            n = int(2 * self.FUTURE_SECONDS)
            limit = self.FUTURE_SECONDS + 0.15
            links = self.links
            row = {t: i for i, t in enumerate(links.token)}
            nxt = np.array([row.get(t, -1) for t in links.next] + [-1], dtype=np.int64)
            stamp = np.array([self.sample_timestamp[t] for t in links.sample] + [0], dtype=np.int64)
            pos = np.concatenate([links.xy, np.zeros((1, 2))])
            anns = self.split_boxes()[4]
            cur = np.array([row[t] for t in anns], dtype=np.int64)
            t0 = stamp[cur]
            xy = np.full((len(anns), n, 2), np.inf)
            times = np.full((len(anns), n), np.inf)
            alive = np.ones(len(anns), dtype=bool)
            for k in range(n):
                cur = np.where(alive, nxt[cur], -1)
                elapsed = np.abs(stamp[cur] - t0) / 1e6
                alive &= (cur >= 0) & (elapsed < limit)  # the chain's times increase: the first miss ends it
                xy[alive, k] = pos[cur[alive]]
                times[alive, k] = elapsed[alive]
            self._box_futures = (xy, times)
        return self._box_futures

    def future_xy(self, ann_token: str, seconds: float) -> np.ndarray:
        """GT future of an annotation as ``PredictHelper.get_future_for_agent(..., in_agent_frame=False)``.

        At most ``2 * seconds`` following annotations, only those less than ``seconds + 0.15`` s after
        the current one (the devkit's BUFFER); shape [<= 2*seconds, 2].
        """
        xy, _ = self.future_chain(ann_token, seconds)
        return np.array(xy, dtype=np.float64).reshape(-1, 2)

    @classmethod
    def load(cls, dataroot: str | Path, version: str, split: str,
             splits_file: str | Path | None = None) -> "GroundTruth":
        """Read the tables of ``<dataroot>/<version>`` and the GT of ``split`` (predefined, or from
        ``splits_file`` / the dataroot's splits.json)."""
        root = Path(dataroot)
        tables = _read_tables(root / version)
        names = scenes_of_split(root, version, split, splits_file)
        predefined = is_predefined(split)
        if predefined:
            predefined_splits()  # fail early if the devkit's lists cannot be read

        codes = _instance_codes(tables)
        sensor_channel = {t: s["channel"] for t, s in tables["sensor"].items()}
        cs_channel = {t: sensor_channel.get(c["sensor_token"]) for t, c in tables["calibrated_sensor"].items()}
        lidar_pose: dict[str, dict] = {}
        for sd in tables["sample_data"].values():
            if sd["is_key_frame"] and cs_channel.get(sd["calibrated_sensor_token"]) == "LIDAR_TOP":
                pose = tables["ego_pose"].get(sd["ego_pose_token"])
                if pose is None:
                    raise DatarootError(f"{root / version / 'sample_data.json'}: record {sd['token']!r} field "
                                        f"'ego_pose_token' points to unknown ego_pose {sd['ego_pose_token']!r}")
                lidar_pose[sd["sample_token"]] = pose
        xyz = vectors(root / version / "ego_pose.json", list(lidar_pose.values()), "translation", 3, DatarootError)
        lidar_ego = dict(zip(lidar_pose, xyz.tolist()))

        sample_rec = tables["sample"]
        wanted = set(names)
        split_scene_tokens = {t for t, s in tables["scene"].items() if s["name"] in wanted}
        sample_tokens = [t for t, s in sample_rec.items() if s["scene_token"] in split_scene_tokens]
        anns, cols = _split_annotations(root / version / "sample_annotation.json", set(sample_tokens), sample_rec,
                                        codes)
        chains = [(sc, _sample_chain(sc, sample_rec, lidar_ego)) for sc in tables["scene"].values()
                  if sc["token"] in split_scene_tokens]
        order = [tok for _, chain in chains for tok in chain]
        links = AnnotationLinks(token=[a["token"] for a in anns], next=[a["next"] for a in anns],
                                sample=[a["sample_token"] for a in anns], instance=[a["instance_token"] for a in anns],
                                xy=np.ascontiguousarray(cols.xyz[:, :2]))
        samples = iter(_samples_gt(order, sample_rec, lidar_ego, anns, cols, links, codes))
        scenes = [SceneGT(token=sc["token"], name=sc["name"], samples=[next(samples) for _ in chain])
                  for sc, chain in chains]
        return cls(
            dataroot=str(root), version=version, split=split, scenes=scenes, sample_tokens=sample_tokens,
            all_sample_tokens=frozenset(sample_rec), predefined=predefined,
            sample_timestamp={t: int(r["timestamp"]) for t, r in sample_rec.items()}, _links=links,
        )


@dataclass
class AnnotationLinks:
    """The annotations of a split's samples as columns, in table order: what the future chains and the
    devkit export read ([A] each)."""

    token: list[str]
    next: list[str]  # next annotation token of the instance ('' = none)
    sample: list[str]
    instance: list[str]
    xy: np.ndarray  # [A, 2] float64 global xy


_TABLES = ("category", "instance", "sensor", "calibrated_sensor", "ego_pose", "sample_data", "sample",
           "sample_annotation", "scene")


def table_paths(folder: Path) -> list[Path]:
    """The tables :meth:`GroundTruth.load` reads (the GT cache keys on their identity)."""
    return [folder / f"{name}.json" for name in _TABLES]


def _read_tables(folder: Path) -> dict[str, dict[str, dict]]:
    """token -> record of every table but sample_annotation (read per split by :func:`_split_annotations`)."""
    if not folder.is_dir():
        raise DatarootError(f"no table folder {folder} (dataroot/version)")
    out = {}
    for name, path in zip(_TABLES, table_paths(folder)):
        if not path.is_file():
            raise DatarootError(f"missing table {path}")
        if name != "sample_annotation":
            out[name] = index_records(path, name, read_table(path, name, DatarootError), DatarootError)
    return out


def _split_annotations(path: Path, in_split: set[str], samples: dict[str, dict], instances: dict[str, int],
                       ) -> tuple[list[dict], Annotations]:
    """The annotations of the split's samples (table order), checked as the data reader checks them, with
    their numeric fields. When every record names a known sample, only the split's records are checked (a
    track stays in its scene: the split's links stay among them); else the whole table, to name the record."""
    records = read_table(path, "sample_annotation", DatarootError)
    try:
        tokens = list(map(itemgetter("sample_token"), records))
        known = set(tokens) <= samples.keys()
    except (TypeError, KeyError):  # a record that is no object, has no sample_token or an unhashable one
        known = False
    if known:
        split = [r for r, t in zip(records, tokens) if t in in_split]
        index = index_records(path, "sample_annotation", split, DatarootError)
        return split, check_annotations(path, index, samples, instances, DatarootError)
    index = index_records(path, "sample_annotation", records, DatarootError)
    every = check_annotations(path, index, samples, instances, DatarootError)
    records = list(index.values())
    rows = [i for i, a in enumerate(records) if a["sample_token"] in in_split]
    return [records[i] for i in rows], Annotations(every.xyz[rows], every.wlh[rows], every.rotation[rows],
                                                   every.points[rows])


def _sample_chain(scene: dict, sample_rec: dict[str, dict], lidar_ego: dict[str, list]) -> list[str]:
    """The sample tokens of ``scene`` from first to last, checked (each in sample.json, with an ego pose)."""
    chain, tok = [], scene["first_sample_token"]
    while True:
        rec = sample_rec.get(tok)
        if rec is None:
            raise DatarootError(f"scene {scene['name']}: sample {tok!r} is not in sample.json")
        if tok not in lidar_ego:
            raise DatarootError(f"sample {tok}: no LIDAR_TOP keyframe sample_data (needed for the ego pose)")
        chain.append(tok)
        if tok == scene["last_sample_token"]:
            return chain
        tok = rec["next"]
        if tok == "":
            raise DatarootError(f"scene {scene['name']}: sample chain ends before last_sample_token")


def _instance_codes(tables: dict[str, dict[str, dict]]) -> dict[str, int]:
    """Instance token -> its tracking class index, ``_RACK`` (a bicycle rack) or ``_NOT_TRACKED``."""
    code_of = {}
    for c in tables["category"].values():
        name = category_to_tracking_name(c["name"])
        code_of[c["token"]] = (TRACKING_CLASSES.index(name) if name is not None
                               else _RACK if c["name"] == BICYCLE_RACK_CATEGORY else _NOT_TRACKED)
    codes = {}
    for inst in tables["instance"].values():
        try:
            codes[inst["token"]] = code_of[inst["category_token"]]
        except KeyError:
            raise DatarootError(f"instance {inst['token']}: unknown category_token {inst['category_token']!r}") from None
    return codes


def _samples_gt(order: list[str], sample_rec: dict[str, dict], lidar_ego: dict[str, list], anns: list[dict],
                cols: Annotations, links: AnnotationLinks, codes: dict[str, int]) -> list[SampleGT]:
    """The :class:`SampleGT` of each sample in ``order``: every annotation's class and filter at once, then
    cut per sample (annotation table order within a sample, as ``sample['anns']``)."""
    where = {t: i for i, t in enumerate(order)}
    code = np.array([codes[t] for t in links.instance], dtype=np.int64).reshape(-1)
    pos = np.array([where.get(t, -1) for t in links.sample], dtype=np.int64).reshape(-1)
    ego = np.array([lidar_ego[t] for t in order], dtype=np.float64).reshape(-1, 3)
    racks = {}
    for i in np.flatnonzero((code == _RACK) & (pos >= 0)).tolist():
        racks.setdefault(int(pos[i]), []).append(anns[i])
    no_racks = BikeRacks.from_annotations([])
    rack_boxes = [BikeRacks.from_annotations(racks[i]) if i in racks else no_racks for i in range(len(order))]

    rows = np.flatnonzero((code >= 0) & (pos >= 0))
    rows = rows[np.argsort(pos[rows], kind="stable")]
    box_pos, cls = pos[rows], code[rows]
    xyz, npts = cols.xyz[rows], cols.points[rows]
    keep = keep_mask(xyz, cls, npts, ego[box_pos], None)
    for i in racks:  # boxes are sorted by sample: each rack sample's are one slice
        sel = slice(*np.searchsorted(box_pos, [i, i + 1]).tolist())
        keep[sel] = keep_mask(xyz[sel], cls[sel], npts[sel], ego[i], rack_boxes[i])
    kept = np.flatnonzero(keep)
    rows, box_pos, cls, xyz = rows[kept].tolist(), box_pos[kept], cls[kept], xyz[kept]
    instance = [links.instance[i] for i in rows]
    ann = [links.token[i] for i in rows]
    bounds = np.searchsorted(box_pos, np.arange(len(order) + 1)).tolist()
    out = []
    for i, tok in enumerate(order):
        a, b = bounds[i], bounds[i + 1]
        out.append(SampleGT(token=tok, timestamp=int(sample_rec[tok]["timestamp"]), ego_xyz=ego[i],
                            instance=instance[a:b], ann=ann[a:b], cls=cls[a:b].copy(), xyz=xyz[a:b].copy(),
                            racks=rack_boxes[i]))
    return out
