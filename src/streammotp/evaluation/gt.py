"""Ground truth of one split, read once from a nuScenes-format dataroot and reused for every scoring.

Reads the v1.0 JSON tables directly (no devkit import, so it is fast) and rebuilds exactly the
joins the devkit builds at load time: ``sample['anns']`` (annotation table order), the LIDAR_TOP
keyframe of each sample, its ego pose, and the tracking class of each annotation. GT boxes are
filtered as nuscenes-devkit 1.2.0's ``filter_eval_boxes`` does (class range, points, bike racks).
"""

from __future__ import annotations

import pickle
from dataclasses import dataclass, field
from pathlib import Path

import numpy as np

from streammotp.evaluation.annotation_table import read_split_annotations
from streammotp.evaluation.boxfilter import BikeRacks, keep_mask
from streammotp.evaluation.jsonio import read_json
from streammotp.evaluation.splits import is_predefined, predefined_splits, scenes_of_split
from streammotp.nusc.classes import (
    BICYCLE_RACK_CATEGORY,
    TRACKING_CLASSES,
    category_to_tracking_name,
)


_LAZY_LINKS = ("ann_next", "ann_xy", "ann_sample", "ann_instance", "sample_timestamp")


class DatarootError(ValueError):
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
    ann_next: dict[str, str] = field(repr=False)  # annotation token -> next annotation token ('' = none)
    ann_xy: dict[str, tuple[float, float]] = field(repr=False)  # annotation token -> global xy
    ann_sample: dict[str, str] = field(repr=False)  # annotation token -> sample token
    ann_instance: dict[str, str] = field(repr=False)  # annotation token -> instance token
    sample_timestamp: dict[str, int] = field(repr=False)  # every sample of the dataroot -> µs
    _boxes: tuple | None = field(default=None, repr=False, compare=False)
    _box_futures: tuple | None = field(default=None, repr=False, compare=False)

    FUTURE_SECONDS = 6  # the longest prediction horizon: :meth:`box_futures` is built for it

    def __getstate__(self) -> dict:
        """Pickled (the on-disk GT cache) with the annotation links as one nested pickle, unpickled on first
        use: scoring reads :meth:`box_futures` and :meth:`split_boxes`, and the ~5 x 10^4-10^6 link
        entries would be most of a cache read."""
        state = dict(self.__dict__)
        links = {k: state.pop(k) for k in _LAZY_LINKS if k in state}
        if links:
            state["_links_pickle"] = pickle.dumps(links, protocol=pickle.HIGHEST_PROTOCOL)
        return state

    def __setstate__(self, state: dict) -> None:
        self.__dict__.update(state)

    def __getattr__(self, name: str):
        """Only for attributes not set: the links of an unpickled GT, restored when first read."""
        blob = self.__dict__.get("_links_pickle") if name in _LAZY_LINKS else None
        if blob is None:
            raise AttributeError(f"{type(self).__name__!r} object has no attribute {name!r}")
        self.__dict__.update(pickle.loads(blob))
        del self.__dict__["_links_pickle"]
        return self.__dict__[name]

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
            tokens = list(self.ann_next)
            row = {t: i for i, t in enumerate(tokens)}
            nxt = np.array([row.get(self.ann_next[t], -1) for t in tokens] + [-1], dtype=np.int64)
            stamp = np.array([self.sample_timestamp[self.ann_sample[t]] for t in tokens] + [0], dtype=np.int64)
            pos = np.array([self.ann_xy[t] for t in tokens] + [(0.0, 0.0)], dtype=np.float64).reshape(-1, 2)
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
    def load(cls, dataroot: str | Path, version: str, split: str) -> "GroundTruth":
        """Read the tables of ``<dataroot>/<version>`` and the GT of ``split`` (predefined or splits.json)."""
        root = Path(dataroot)
        tables = _read_tables(root / version)
        names = scenes_of_split(root, version, split)
        predefined = is_predefined(split)
        if predefined:
            predefined_splits()  # fail early if the devkit's lists cannot be read

        category = {c["token"]: c["name"] for c in tables["category"]}
        inst_cat = {}
        for inst in tables["instance"]:
            try:
                inst_cat[inst["token"]] = category[inst["category_token"]]
            except KeyError:
                raise DatarootError(f"instance {inst['token']}: unknown category_token {inst['category_token']!r}") from None
        sensor_channel = {s["token"]: s["channel"] for s in tables["sensor"]}
        cs_channel = {c["token"]: sensor_channel.get(c["sensor_token"]) for c in tables["calibrated_sensor"]}
        ego = {e["token"]: e["translation"] for e in tables["ego_pose"]}
        lidar_ego: dict[str, list[float]] = {}
        for sd in tables["sample_data"]:
            if sd["is_key_frame"] and cs_channel.get(sd["calibrated_sensor_token"]) == "LIDAR_TOP":
                lidar_ego[sd["sample_token"]] = ego[sd["ego_pose_token"]]

        sample_rec = {s["token"]: s for s in tables["sample"]}
        wanted = set(names)
        split_scene_tokens = {s["token"] for s in tables["scene"] if s["name"] in wanted}
        sample_tokens = [s["token"] for s in tables["sample"] if s["scene_token"] in split_scene_tokens]
        in_split = set(sample_tokens)
        tables["sample_annotation"] = read_split_annotations(root / version / "sample_annotation.json", in_split)
        anns_of: dict[str, list[dict]] = {}
        ann_next: dict[str, str] = {}
        ann_xy: dict[str, tuple[float, float]] = {}
        ann_sample: dict[str, str] = {}
        ann_instance: dict[str, str] = {}
        for a in tables["sample_annotation"]:  # the split's only: a track never leaves its scene
            st = a["sample_token"]
            anns_of.setdefault(st, []).append(a)
            tok = a["token"]
            ann_next[tok] = a["next"]
            t = a["translation"]
            ann_xy[tok] = (float(t[0]), float(t[1]))
            ann_sample[tok] = st
            ann_instance[tok] = a["instance_token"]

        scenes: list[SceneGT] = []
        for sc in tables["scene"]:
            if sc["token"] not in split_scene_tokens:
                continue
            samples: list[SampleGT] = []
            tok = sc["first_sample_token"]
            while True:
                rec = sample_rec.get(tok)
                if rec is None:
                    raise DatarootError(f"scene {sc['name']}: sample {tok!r} is not in sample.json")
                if tok not in lidar_ego:
                    raise DatarootError(f"sample {tok}: no LIDAR_TOP keyframe sample_data (needed for the ego pose)")
                samples.append(_sample_gt(rec, lidar_ego[tok], anns_of.get(tok, []), inst_cat))
                if tok == sc["last_sample_token"]:
                    break
                tok = rec["next"]
                if tok == "":
                    raise DatarootError(f"scene {sc['name']}: sample chain ends before last_sample_token")
            scenes.append(SceneGT(token=sc["token"], name=sc["name"], samples=samples))
        return cls(
            dataroot=str(root), version=version, split=split, scenes=scenes, sample_tokens=sample_tokens,
            all_sample_tokens=frozenset(sample_rec), predefined=predefined, ann_next=ann_next, ann_xy=ann_xy,
            ann_sample=ann_sample, ann_instance=ann_instance, sample_timestamp={t: int(r["timestamp"]) for t, r in sample_rec.items()},
        )


_TABLES = ("category", "instance", "sensor", "calibrated_sensor", "ego_pose", "sample_data", "sample",
           "sample_annotation", "scene")


def table_paths(folder: Path) -> list[Path]:
    """The tables :meth:`GroundTruth.load` reads (the GT cache keys on their identity)."""
    return [folder / f"{name}.json" for name in _TABLES]


def _read_tables(folder: Path) -> dict[str, list[dict]]:
    if not folder.is_dir():
        raise DatarootError(f"no table folder {folder} (dataroot/version)")
    out = {}
    for name, path in zip(_TABLES, table_paths(folder)):
        if not path.is_file():
            raise DatarootError(f"missing table {path}")
        if name != "sample_annotation":  # read per split by GroundTruth.load (annotation_table)
            out[name] = read_json(path)
    return out


def _sample_gt(rec: dict, ego_xyz: list[float], anns: list[dict], inst_cat: dict[str, str]) -> SampleGT:
    racks = [a for a in anns if inst_cat[a["instance_token"]] == BICYCLE_RACK_CATEGORY]
    rack_boxes = BikeRacks.from_annotations(racks)
    keep_anns, cls = [], []
    for a in anns:
        name = category_to_tracking_name(inst_cat[a["instance_token"]])
        if name is not None:
            keep_anns.append(a)
            cls.append(TRACKING_CLASSES.index(name))
    xyz = np.array([a["translation"] for a in keep_anns], dtype=np.float64).reshape(-1, 3)
    cls_arr = np.array(cls, dtype=np.int64)
    npts = np.array([a["num_lidar_pts"] + a["num_radar_pts"] for a in keep_anns], dtype=np.int64)
    ego = np.asarray(ego_xyz, dtype=np.float64)
    keep = keep_mask(xyz, cls_arr, npts, ego, rack_boxes)
    idx = np.flatnonzero(keep)
    return SampleGT(
        token=rec["token"], timestamp=int(rec["timestamp"]), ego_xyz=ego,
        instance=[keep_anns[i]["instance_token"] for i in idx], ann=[keep_anns[i]["token"] for i in idx],
        cls=cls_arr[idx], xyz=xyz[idx], racks=rack_boxes,
    )
