"""Test data for the motp-score tests: a modified copy of the real mini keyframes (or of a synthetic
dataroot) and submissions made from its GT, plus runners for the real nuscenes-devkit to compare against.

The copy (in the session's temp folder, never in the repo: the data is CC BY-NC-SA) adds what the
mini keyframes lack: annotations with 0 lidar+radar points (some with radar points only), bicycle
racks around a bicycle, and a ``splits.json`` with custom splits.
"""

from __future__ import annotations

import copy
import io
import json
import random
import shutil
import tempfile
from contextlib import redirect_stderr, redirect_stdout
from dataclasses import dataclass
from pathlib import Path

import pytest

from conftest import REAL_VARIANT, SYNTH_VERSION
from streammotp.nusc.classes import category_to_tracking_name

VERSION = "v1.0-mini"
ONE_SCENE = "scene-0103"
CUSTOM_SPLITS = {"one": [ONE_SCENE], "two": [ONE_SCENE, "scene-0916"]}
SUMMARY_KEYS = ("amota", "amotp", "mota", "motar", "motp", "recall", "faf", "ids", "frag", "tp", "fp", "fn", "mt", "ml")


def build_score_root(src: Path, dst: Path, version: str = VERSION, scene: str = ONE_SCENE,
                     splits: dict[str, list[str]] = CUSTOM_SPLITS) -> Path:
    """Copy ``src`` (the mini keyframes by default) to ``dst`` with 0-point boxes and bike racks in
    ``scene``, and ``splits`` as its splits.json."""
    tables = dst / version
    tables.mkdir(parents=True)
    shutil.copytree(src / "maps", dst / "maps")
    for f in (src / version).glob("*.json"):
        shutil.copy(f, tables / f.name)
    anns = json.loads((tables / "sample_annotation.json").read_text())
    scenes = json.loads((tables / "scene.json").read_text())
    samples = json.loads((tables / "sample.json").read_text())
    instances = json.loads((tables / "instance.json").read_text())
    cats = json.loads((tables / "category.json").read_text())
    cat_name = {c["token"]: c["name"] for c in cats}
    inst_cat = {i["token"]: cat_name[i["category_token"]] for i in instances}
    scene_tok = {s["name"]: s["token"] for s in scenes}[scene]
    in_scene = {s["token"] for s in samples if s["scene_token"] == scene_tok}
    rng = random.Random(7)
    for a in anns:
        if a["sample_token"] in in_scene:
            u = rng.random()
            if u < 0.08:
                a["num_lidar_pts"], a["num_radar_pts"] = 0, 0
            elif u < 0.11:
                a["num_lidar_pts"], a["num_radar_pts"] = 0, 2
    # Bicycle racks around the first half of one bicycle's annotations.
    bike = [a for a in anns if a["sample_token"] in in_scene and inst_cat[a["instance_token"]] == "vehicle.bicycle"]
    rack_cat = next(c["token"] for c in cats if c["name"] == "static_object.bicycle_rack")
    if bike:
        first_inst = bike[0]["instance_token"]
        track = [a for a in bike if a["instance_token"] == first_inst][: max(1, len(bike) // 4)]
        inst_token = "rackinstance000000000000000000000"
        new = []
        for k, a in enumerate(track):
            new.append({
                "token": f"rackann{k:025d}", "sample_token": a["sample_token"], "instance_token": inst_token,
                "visibility_token": "4", "attribute_tokens": [], "translation": list(a["translation"]),
                "size": [2.5, 2.5, 3.0], "rotation": [0.9238795, 0.0, 0.0, 0.3826834], "prev": "", "next": "",
                "num_lidar_pts": 5, "num_radar_pts": 0,
            })
        for k in range(len(new)):
            new[k]["prev"] = new[k - 1]["token"] if k else ""
            new[k]["next"] = new[k + 1]["token"] if k + 1 < len(new) else ""
        anns.extend(new)
        instances.append({"token": inst_token, "category_token": rack_cat, "nbr_annotations": len(new),
                          "first_annotation_token": new[0]["token"], "last_annotation_token": new[-1]["token"]})
    (tables / "sample_annotation.json").write_text(json.dumps(anns))
    (tables / "instance.json").write_text(json.dumps(instances))
    (tables / "splits.json").write_text(json.dumps(splits))
    return dst


@dataclass(frozen=True)
class ScoreRoot:
    """``build_score_root``'s copy of a source dataroot, and the names the tests use on it."""
    root: Path
    source: Path
    version: str
    one: str                     # the scene with 0-point boxes and bike racks: split "one"
    two: list[str]               # the scenes of split "two" (``one`` and another)
    predefined: str              # a predefined split of the version
    predefined_scenes: list[str]  # its scenes the copy holds
    source_split: str            # a split of the source dataroot holding ``one``


SCORE_ROOTS = [pytest.param("mini", marks=REAL_VARIANT, id="nuscenes-mini"), pytest.param("synth", id="synthetic")]
"""The params of a fixture calling ``score_root_case``: the real variant and its synthetic twin."""


def score_root_case(request: pytest.FixtureRequest, dst: Path) -> ScoreRoot:
    """``build_score_root`` at ``dst`` of the real mini keyframes (``request.param`` "mini": mini_val is
    scene-0103 and scene-0916) or of the synthetic dataroot ("synth": its tune scene as "one", seed 0
    has bicycles, and "two" adding its val scene)."""
    if request.param == "mini":
        src = request.getfixturevalue("mini_dataroot")
        root = build_score_root(src, dst)
        return ScoreRoot(root, src, VERSION, ONE_SCENE, CUSTOM_SPLITS["two"], "mini_val", ["scene-0103", "scene-0916"],
                         "mini_val")
    src = request.getfixturevalue("synth_dataroot")
    splits = json.loads((src / SYNTH_VERSION / "splits.json").read_text())
    one, val = splits["synth_tune"][0], splits["synth_val"][0]
    root = build_score_root(src, dst, SYNTH_VERSION, one, {**splits, "one": [one], "two": [one, val]})
    return ScoreRoot(root, src, SYNTH_VERSION, one, [one, val], "val", [val], "synth_tune")


class GTTables:
    """The GT of a dataroot as submissions are made from it (tracking-class annotations, file order)."""

    def __init__(self, root: Path, version: str = VERSION):
        t = {n: json.loads((root / version / f"{n}.json").read_text())
             for n in ("sample", "scene", "sample_annotation", "instance", "category")}
        cat = {c["token"]: c["name"] for c in t["category"]}
        inst = {i["token"]: cat[i["category_token"]] for i in t["instance"]}
        self.scene_name = {s["token"]: s["name"] for s in t["scene"]}
        self.samples = t["sample"]
        self.sample_scene = {s["token"]: self.scene_name[s["scene_token"]] for s in t["sample"]}
        self.sample_ts = {s["token"]: s["timestamp"] for s in t["sample"]}
        self.anns = []
        for a in t["sample_annotation"]:
            name = category_to_tracking_name(inst[a["instance_token"]])
            if name is not None:
                self.anns.append((a, name))

    def frame_index(self) -> dict[str, int]:
        """Sample token -> keyframe index in its scene (by timestamp)."""
        out: dict[str, int] = {}
        for name in set(self.sample_scene.values()):
            toks = sorted((t for t, n in self.sample_scene.items() if n == name), key=self.sample_ts.get)
            out.update({t: i for i, t in enumerate(toks)})
        return out

    def split_samples(self, scene_names) -> list[str]:
        return [s["token"] for s in self.samples if self.sample_scene[s["token"]] in scene_names]


def make_submission(gt: GTTables, scene_names, *, seed: int = 0, noise: float = 0.0, drop: float = 0.0,
                    switch: float = 0.0, dup: float = 0.0, far: int = 0, classes=None, score: str = "track",
                    gap_every: int = 0) -> dict:
    """A tracking submission made from GT: position noise (m), dropped boxes, id switches (a track gets
    a new id from some frame on, or swaps with another), duplicates (extra ids near a box), far-away
    boxes (beyond the class range), per-track or per-box random scores, regular gaps."""
    rng = random.Random(seed)
    tokens = gt.split_samples(scene_names)
    wanted = set(tokens)
    res: dict[str, list] = {t: [] for t in tokens}
    renamed: dict[str, str] = {}
    track_score: dict[str, float] = {}
    frame_of = gt.frame_index()
    for a, name in gt.anns:
        tok = a["sample_token"]
        if tok not in wanted or (classes and name not in classes):
            continue
        if drop and rng.random() < drop:
            continue
        if gap_every and frame_of[tok] % gap_every == 1:
            continue
        tid = a["instance_token"]
        if switch and rng.random() < switch:
            renamed[tid] = renamed.get(tid, tid) + "-s"
        tid = renamed.get(tid, tid)
        x, y, z = a["translation"]
        if noise:
            x, y = x + rng.gauss(0, noise), y + rng.gauss(0, noise)
        if score == "track":
            sc = track_score.setdefault(tid, round(rng.random(), 3))
        elif score == "box":
            sc = rng.random()
        elif score == "levels":
            sc = track_score.setdefault(tid, rng.choice((0.3, 0.6, 0.9)))
        else:
            sc = 0.5
        box = {"sample_token": tok, "translation": [x, y, z], "size": a["size"], "rotation": a["rotation"],
               "velocity": [0.0, 0.0], "tracking_id": tid, "tracking_name": name, "tracking_score": sc}
        res[tok].append(box)
        if dup and rng.random() < dup:
            d = copy.deepcopy(box)
            d["tracking_id"] = f"{tid}-dup{rng.randrange(10 ** 6)}"
            if rng.random() < 0.5:
                d["translation"][0] += rng.uniform(-1.5, 1.5)
            d["tracking_score"] = rng.random()
            res[tok].append(d)
    for k in range(far):
        tok = tokens[k % len(tokens)]
        if res[tok]:
            b = copy.deepcopy(res[tok][0])
            b["translation"][0] += 80.0
            b["tracking_id"] = f"far{k}"
            res[tok].append(b)
    return {"meta": {"use_lidar": True, "use_camera": False, "use_radar": False, "use_map": False,
                     "use_external": False}, "results": res}


def devkit_tracking(dataroot: Path, split: str, results: dict, version: str = VERSION) -> dict:
    """Run the real ``TrackingEval`` (tracking_nips_2019) and return its summary with our keys."""
    from nuscenes.eval.common.config import config_factory
    from nuscenes.eval.tracking.evaluate import TrackingEval

    with tempfile.TemporaryDirectory() as tmp:
        path = Path(tmp) / "results.json"
        path.write_text(json.dumps(results))
        sink = io.StringIO()
        with redirect_stdout(sink), redirect_stderr(sink):
            ev = TrackingEval(config_factory("tracking_nips_2019"), str(path), split, str(Path(tmp) / "out"),
                              version, str(dataroot), verbose=False)
            m = ev.main(render_curves=False)
    out = {k: m[k] for k in SUMMARY_KEYS}
    for c, v in m["label_metrics"]["amota"].items():
        out[f"amota_{c}"] = v
    return out


def make_predictions(gt: GTTables, scene_names, *, seed: int = 0, k: int = 6, horizon: int = 12,
                     pos_noise: float = 0.3, fps: int = 10, tie_share: float = 0.2) -> dict:
    """A prediction file (DESIGN.md format) made from GT: each tracking-class annotation gets K modes
    = its GT future (padded with its last position where shorter) + per-mode drift + noise; some
    entries have uniform probabilities (ties); a few far-off false positives."""
    import numpy as np

    rng = np.random.default_rng(seed)
    by_token = {a["token"]: a for a, _ in gt.anns}
    tokens = gt.split_samples(scene_names)
    wanted = set(tokens)
    res: dict[str, list] = {t: [] for t in tokens}
    for a, name in gt.anns:
        if a["sample_token"] not in wanted:
            continue
        fut, nxt = [], a["next"]
        while nxt and len(fut) < horizon and nxt in by_token:
            fut.append(by_token[nxt]["translation"][:2])
            nxt = by_token[nxt]["next"]
        last = fut[-1] if fut else a["translation"][:2]
        fut = np.array(fut + [last] * (horizon - len(fut)), dtype=np.float64)
        drift = rng.normal(0, 0.4, size=(k, 1, 2)) * np.arange(1, horizon + 1)[None, :, None] / 4
        modes = fut[None] + drift + rng.normal(0, 0.2, size=(k, horizon, 2))
        probs = np.full(k, 1.0 / k) if rng.random() < tie_share else rng.dirichlet(np.ones(k))
        xy = np.array(a["translation"][:2]) + rng.normal(0, pos_noise, 2)
        res[a["sample_token"]].append({
            "tracking_id": a["instance_token"], "tracking_name": name, "tracking_score": float(rng.random()),
            "translation": [float(xy[0]), float(xy[1]), a["translation"][2]], "modes": modes.tolist(),
            "probs": probs.tolist()})
    for i in range(fps):
        tok = tokens[(7 * i) % len(tokens)]
        if res[tok]:
            e = copy.deepcopy(res[tok][0])
            e["tracking_id"] = f"fp{i}"
            e["translation"][0] += 30.0
            e["tracking_score"] = 0.99
            res[tok].append(e)
    return {"meta": {"dt": 0.5, "horizon": horizon, "k": k}, "results": res}


def first_samples_only(preds: dict, n: int = 4) -> dict:
    """``preds`` with entries in its first ``n`` non-empty samples only, every sample still listed: a file
    the refusal tests copy and parse many times, cheaply."""
    keep = [t for t, v in preds["results"].items() if v][:n]
    return {"meta": preds["meta"], "results": {t: (v if t in keep else []) for t, v in preds["results"].items()}}


def devkit_prediction_metrics(dataroot: Path, entries: list[dict], seconds: int, version: str = VERSION) -> dict:
    """The devkit's MinADEK / MinFDEK / MissRateTopK (k = 1, 6, RowMean) over challenge-format entries,
    with GT from ``PredictHelper.get_future_for_agent(..., in_agent_frame=False)``."""
    import numpy as np
    from nuscenes import NuScenes
    from nuscenes.eval.prediction.data_classes import Prediction
    from nuscenes.eval.prediction.metrics import MinADEK, MinFDEK, MissRateTopK, RowMean
    from nuscenes.prediction import PredictHelper

    sink = io.StringIO()
    with redirect_stdout(sink):
        helper = PredictHelper(NuScenes(version, dataroot=str(dataroot), verbose=False))
    metrics = {"minade": MinADEK([1, 6], [RowMean()]), "minfde": MinFDEK([1, 6], [RowMean()]),
               "mr": MissRateTopK([1, 6], [RowMean()], tolerance=2.0)}
    rows = {name: [] for name in metrics}
    lengths = []
    for e in entries:
        p = Prediction.deserialize(e)
        future = helper.get_future_for_agent(p.instance, p.sample, seconds, in_agent_frame=False)
        lengths.append(len(future))
        for name, metric in metrics.items():
            rows[name].append(metric(future, p)[0])
    out = {}
    for name, metric in metrics.items():
        agg = metric.aggregators[0](np.array(rows[name]))
        for k, v in zip((1, 6), agg):
            out[f"{name}_k{k}_{seconds}s"] = v
    out["lengths"] = lengths
    return out
