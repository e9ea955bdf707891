"""Data pipeline speed: synthesize N scenes once (kept under bench/results/), build their frame
records from scratch, load them back from the memmap cache, and draw window batches from the sampler.

    python -m bench bench_data [--scenes=100] [--detector=centerpoint] [--batch=8] [--slice=3]
"""

from __future__ import annotations

import json
import os
import shutil
import sys
import tempfile
import time
from pathlib import Path

from bench.options import option

HERE = Path(__file__).resolve().parent


def _synth(out: Path, scenes: int) -> tuple[float | None, bool]:
    """Synthesize once; returns (seconds it took, reused), the time kept from the run that made it."""
    stamp = out / ".bench-complete"
    if stamp.exists():
        made = json.loads(stamp.read_text())
        if made.get("scenes") == scenes:
            return made.get("seconds"), True
    from streammotp.world.cli import main as synth_main

    shutil.rmtree(out, ignore_errors=True)
    n_val = max(1, scenes // 5)
    t0 = time.perf_counter()
    rc = synth_main([f"out={out}", "progress=false", "synth.seed=0",
                     f"synth.num_train_scenes={scenes - n_val}", f"synth.num_val_scenes={n_val}"])
    if rc != 0:
        raise RuntimeError(f"motp-data synth failed (exit {rc})")
    dt = time.perf_counter() - t0
    stamp.write_text(json.dumps({"scenes": scenes, "seconds": dt}))
    return dt, False


def main(argv: list[str]) -> int:
    os.environ.setdefault("OMP_NUM_THREADS", "1")
    import torch

    from streammotp.data import DataConfig, load_frames, make_window_buffer

    torch.set_num_threads(1)
    scenes = int(option(argv, "scenes", "100"))
    detector = option(argv, "detector", "centerpoint")
    batch, k = int(option(argv, "batch", "8")), int(option(argv, "slice", "3"))
    root = HERE / "results" / f"synth-{scenes}"
    synth_s, reused = _synth(root, scenes)
    cfg = DataConfig(dataroot=str(root), version="v1.0-trainval", train_split="synth_train",
                     val_split="synth_val", slice_len=k)
    det = root / "detections" / f"{detector}.json"
    with tempfile.TemporaryDirectory(prefix="bench-data-") as cache:
        t0 = time.perf_counter()
        store = load_frames(cfg, det, cache)
        build_s = time.perf_counter() - t0
        t0 = time.perf_counter()
        store = load_frames(cfg, det, cache)
        load_s = time.perf_counter() - t0
        cache_mb = sum(f.stat().st_size for f in Path(cache).rglob("*") if f.is_file()) / 2**20
        rb = make_window_buffer(store, store.split_scene_ids("synth_train"), slice_len=k, batch_size=batch, seed=0)
        t0 = time.perf_counter()
        windows = 0
        for b in rb:
            windows += b.shape[0]
        epoch_s = time.perf_counter() - t0
    result = {
        "machine": f"{os.cpu_count()}-core CPU, no GPU, shared", "scenes": len(store.scenes),
        "frames": len(store.frames), "detector": detector, "max_objects": store.max_objects,
        "synth_s": synth_s, "synth_reused": reused, "build_frames_s": build_s, "cache_load_s": load_s, "cache_mb": cache_mb,
        "windows": windows, "batch": batch, "slice_len": k, "windows_per_s": windows / epoch_s,
        "frames_per_s_build": len(store.frames) / build_s,
    }
    rows = [
        ("synthesize scenes (s)" + (" [earlier run]" if reused else ""), "?" if synth_s is None else f"{synth_s:.1f}"),
        ("build frames from tables + detections (s)", f"{build_s:.2f}"),
        ("  frames per second", f"{result['frames_per_s_build']:.0f}"),
        ("load from memmap cache (s)", f"{load_s:.3f}"),
        ("cache size (MiB)", f"{cache_mb:.1f}"),
        (f"sampler windows/s (B={batch}, k={k}, {windows} windows)", f"{result['windows_per_s']:.0f}"),
    ]
    print(f"data pipeline: {len(store.scenes)} scenes, {len(store.frames)} frames, N={store.max_objects}, "
          f"detector={detector}")
    width = max(len(r[0]) for r in rows)
    for name, value in rows:
        print(f"  {name:<{width}}  {value:>10}")
    (HERE / "results").mkdir(exist_ok=True)
    (HERE / "results" / "data.json").write_text(json.dumps(result, indent=2))
    return 0


if __name__ == "__main__":
    sys.exit(main(sys.argv[1:]))
