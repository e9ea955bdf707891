"""Synthesize a whole dataroot: simulate each scene, sense it, run the detector profiles on it, then
write the tables, the splits, the prediction agent set and one detection JSON per profile.

Scenes are independent (each has its own random stream from (seed, scene index)), so they can be
simulated in worker processes without changing a byte of the output.
"""

from __future__ import annotations

import zlib
from collections.abc import Mapping
from concurrent.futures import ProcessPoolExecutor
from dataclasses import dataclass
from pathlib import Path

import numpy as np

from streammotp.progress import Progress, to_stderr
from streammotp.world.config import SynthConfig
from streammotp.world.detections import detect_scene, write_detections
from streammotp.world.profile import DetectorProfile
from streammotp.world.scene import SceneData, simulate_scene
from streammotp.world.sensing import Sensed, sense
from streammotp.world.writer import (DatarootWriter, WrittenScene, annotation_velocity, official_scene_names,
                                     sample_tokens)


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
    sizes = {name: np.asarray(c.size_mean) for name, c in cfg.classes.items()}
    st = cfg.statics
    sizes.update(traffic_cone=np.asarray(st.cone_size), barrier=np.asarray(st.barrier_size),
                 construction_vehicle=np.asarray(st.construction_size))
    return sizes


def make_scene(cfg: SynthConfig, profiles: Mapping[str, DetectorProfile], index: int, name: str
               ) -> tuple[SceneData, Sensed, dict[str, dict[str, list]]]:
    """Simulate, sense and detect scene ``index`` (named ``name``)."""
    scene = simulate_scene(cfg, scene_rng(cfg.seed, index, "world"))
    sensed = sense(scene, cfg.lidar, cfg.ego, cfg.town.annotation_range_m, scene_rng(cfg.seed, index, "sensing"))
    written = WrittenScene(name=name, sample_tokens=sample_tokens(cfg.seed, name, len(scene.timestamps_us)),
                           velocity=annotation_velocity(scene.xy, sensed.annotated, scene.timestamps_us / 1e6))
    sizes = detection_class_sizes(cfg)
    dets = {p: detect_scene(prof, scene, sensed, written, sizes, scene_rng(cfg.seed, index, f"detector/{p}"))
            for p, prof in profiles.items()}
    return scene, sensed, dets


def _make_scene_job(args: tuple) -> tuple:
    return make_scene(*args)


def synthesize(cfg: SynthConfig, profiles: Mapping[str, DetectorProfile], out: Path,
               progress: bool = False, workers: int = 1, progress_every: int = 10) -> SynthSummary:
    out = Path(out)
    train, val = official_scene_names(cfg.num_train_scenes, cfg.num_val_scenes)
    fit = len(train) - cfg.tune_scenes  # the last train scenes form synth_tune
    jobs = [(n, "train" if i < fit else "tune") for i, n in enumerate(train)] + [(n, "val") for n in val]
    writer = DatarootWriter(out, cfg.version, cfg.seed, cfg.ego.lidar_forward_m, cfg.ego.lidar_height_m)
    results: dict[str, dict[str, list]] = {name: {} for name in profiles}
    bar = Progress(len(jobs), "synth scenes", progress_every, to_stderr, enabled=progress, unit="scene")
    args = [(cfg, dict(profiles), i, name) for i, (name, _) in enumerate(jobs)]
    pool = ProcessPoolExecutor(max_workers=workers) if workers > 1 and len(jobs) > 1 else None
    made = pool.map(_make_scene_job, args) if pool else map(_make_scene_job, args)
    n_ann = 0
    try:
        for i, ((name, split), (scene, sensed, dets)) in enumerate(zip(jobs, made)):
            writer.add_scene(i, name, split, scene, sensed, cfg.prediction.classes,
                             cfg.prediction.past_s, cfg.prediction.future_s)
            n_ann += int(sensed.annotated.sum())
            for p, res in dets.items():
                results[p].update(res)
            bar.update(1)
    finally:
        if pool is not None:
            pool.shutdown()
        bar.close()
    writer.finish()
    for p, res in results.items():
        write_detections(out / "detections" / f"{p}.json", res)
    return SynthSummary(out=out, scenes=len(jobs), samples=len(writer.tables["sample"]), annotations=n_ann,
                        detections={p: sum(len(b) for b in r.values()) for p, r in results.items()})
