"""Synthesize a whole dataroot: simulate each scene, sense it, write the tables, the splits, the
prediction agent set and one detection JSON per detector profile."""

from __future__ import annotations

import zlib
from collections.abc import Mapping
from dataclasses import dataclass
from pathlib import Path

import numpy as np

from streammotp.world.config import SynthConfig
from streammotp.world.detections import DetectorProfile, detect_scene, write_detections
from streammotp.world.scene import simulate_scene
from streammotp.world.sensing import sense
from streammotp.world.writer import DatarootWriter, official_scene_names


@dataclass(frozen=True)
class SynthSummary:
    out: Path
    scenes: int
    samples: int
    annotations: int
    detections: dict[str, int]


def scene_rng(seed: int, scene_idx: int, stream: str) -> np.random.Generator:
    """An independent, reproducible generator per (seed, scene, purpose)."""
    return np.random.default_rng(np.random.SeedSequence([seed, scene_idx, zlib.crc32(stream.encode())]))


def detection_class_sizes(cfg: SynthConfig) -> dict[str, np.ndarray]:
    sizes = {name: np.asarray(c.size_mean) for name, c in cfg.world.classes.items()}
    st = cfg.world.statics
    sizes.update(traffic_cone=np.asarray(st.cone_size), barrier=np.asarray(st.barrier_size),
                 construction_vehicle=np.asarray(st.construction_size))
    return sizes


def synthesize(cfg: SynthConfig, profiles: Mapping[str, DetectorProfile], out: Path,
               progress: bool = False) -> SynthSummary:
    out = Path(out)
    train, val = official_scene_names(cfg.num_train_scenes, cfg.num_val_scenes)
    jobs = [(n, "train") for n in train] + [(n, "val") for n in val]
    w = cfg.world
    writer = DatarootWriter(out, cfg.version, cfg.seed, w.ego.lidar_forward_m, w.ego.lidar_height_m)
    results: dict[str, dict[str, list]] = {name: {} for name in profiles}
    sizes = detection_class_sizes(cfg)
    bar = None
    if progress:
        from tqdm import tqdm
        bar = tqdm(total=len(jobs), desc="synth scenes", unit="scene")
    n_ann = 0
    for i, (name, split) in enumerate(jobs):
        scene = simulate_scene(w, scene_rng(cfg.seed, i, "world"))
        sensed = sense(scene, w.lidar, w.ego, w.town.annotation_range_m, scene_rng(cfg.seed, i, "sensing"))
        written = writer.add_scene(i, name, split, scene, sensed, cfg.prediction.classes,
                                   cfg.prediction.past_s, cfg.prediction.future_s)
        n_ann += int(sensed.annotated.sum())
        for pname, prof in profiles.items():
            results[pname].update(detect_scene(prof, scene, sensed, written, sizes,
                                               scene_rng(cfg.seed, i, f"detector/{pname}")))
        if bar is not None:
            bar.update(1)
    if bar is not None:
        bar.close()
    writer.finish()
    for pname, res in results.items():
        write_detections(out / "detections" / f"{pname}.json", res)
    return SynthSummary(out=out, scenes=len(jobs), samples=len(writer.tables["sample"]), annotations=n_ann,
                        detections={p: sum(len(b) for b in r.values()) for p, r in results.items()})
