"""Time to synthesize N scenes (default 100) with all three detector profiles, per stage, in one
process and with worker processes; prints a table and writes bench/results/world.json."""

from __future__ import annotations

import argparse
import json
import os
import platform
import shutil
import tempfile
import time
from pathlib import Path

from streammotp.world.cli import compose, load_profiles
from streammotp.world.config import SynthConfig
from streammotp.world.synth import make_scene, synthesize
from streammotp.world.writer import official_scene_names

RESULTS = Path(__file__).parent / "results" / "world.json"


def main(argv: list[str]) -> int:
    p = argparse.ArgumentParser(prog="python -m bench bench_world")
    p.add_argument("--scenes", type=int, default=100)
    p.add_argument("--workers", type=int, nargs="+", default=[1, 2])
    p.add_argument("--stage-scenes", type=int, default=5, help="scenes timed stage by stage")
    a = p.parse_args(argv)
    cfg = SynthConfig.load(compose([
        f"synth.num_train_scenes={a.scenes - a.scenes // 4}", f"synth.num_val_scenes={a.scenes // 4}"]).synth)
    profiles = load_profiles(cfg.detectors)
    rows = []
    # stage timing on a few scenes, in process
    from streammotp.world.scene import simulate_scene
    from streammotp.world.sensing import sense
    from streammotp.world.synth import scene_rng
    names, _ = official_scene_names(a.stage_scenes, 0)
    t_sim = t_sense = t_all = 0.0
    n_obj = 0
    for i, name in enumerate(names):
        t0 = time.perf_counter()
        scene = simulate_scene(cfg, scene_rng(cfg.seed, i, "world"))
        t1 = time.perf_counter()
        sense(scene, cfg.lidar, cfg.ego, cfg.town.annotation_range_m, scene_rng(cfg.seed, i, "sensing"))
        t2 = time.perf_counter()
        make_scene(cfg, profiles, i, name)
        t3 = time.perf_counter()
        t_sim, t_sense, t_all, n_obj = t_sim + t1 - t0, t_sense + t2 - t1, t_all + t3 - t2, n_obj + len(scene.category)
    k = max(len(names), 1)
    stages = {"simulate_s_per_scene": t_sim / k, "sense_s_per_scene": t_sense / k,
              "scene_with_3_detectors_s": t_all / k, "objects_per_scene": n_obj / k}
    for w in a.workers:
        out = Path(tempfile.mkdtemp(prefix="bench_world_"))
        try:
            t0 = time.perf_counter()
            summary = synthesize(cfg, profiles, out, progress=False, workers=w)
            wall = time.perf_counter() - t0
            size_mb = sum(f.stat().st_size for f in out.rglob("*") if f.is_file()) / 1e6
        finally:
            shutil.rmtree(out, ignore_errors=True)
        rows.append({"scenes": summary.scenes, "workers": w, "wall_s": wall, "s_per_scene": wall / summary.scenes,
                     "samples": summary.samples, "annotations": summary.annotations,
                     "detections": summary.detections, "dataroot_mb": size_mb})
    print(f"synthesize {a.scenes} scenes x {cfg.frames_per_scene} keyframes + detectors {list(profiles)} "
          f"({platform.processor() or platform.machine()}, {os.cpu_count()} CPUs, load {os.getloadavg()[0]:.1f})")
    print(f"{'workers':>8} {'wall s':>8} {'s/scene':>8} {'annotations':>12} {'MB':>7}")
    for r in rows:
        print(f"{r['workers']:>8} {r['wall_s']:>8.1f} {r['s_per_scene']:>8.2f} {r['annotations']:>12} {r['dataroot_mb']:>7.0f}")
    print("per scene, one process: " + ", ".join(f"{k} {v:.3f}" for k, v in stages.items()))
    RESULTS.parent.mkdir(exist_ok=True)
    RESULTS.write_text(json.dumps({"runs": rows, "stages": stages, "cpus": os.cpu_count(),
                                   "load_avg_1m": os.getloadavg()[0]}, indent=1))
    return 0
