"""Training throughput (frames/s) of the default config: 1 process vs DDP with 2 processes (launch/ddp.sh).

    python -m bench bench_train [--steps=N] [--nproc=2] [--device=cpu|cuda] [--home=DIR]

Each setting is a real ``motp-train`` run (``logger=none``) of ``--steps`` optimizer steps on the
default synthetic dataset (synthesized under ``--home`` when absent); frames/s is the training
epoch's frames (all ranks) over its wall time, read from the run's checkpoint, so start-up, data
caching and validation are excluded. Under DDP each rank takes ``train.batch_size`` windows, so the
global batch doubles: the number is throughput, not time-to-accuracy.
"""

from __future__ import annotations

import json
import os
import platform
import subprocess
import sys
import time
from pathlib import Path

from bench.options import option

HERE = Path(__file__).resolve().parent
REPO = HERE.parent


def _ensure_data(home: Path) -> None:
    if (home / "data" / "synth" / "v1.0-trainval" / "scene.json").exists():
        return
    subprocess.run([sys.executable, "-m", "streammotp.world.cli", "synth", f"out={home / 'data' / 'synth'}",
                    "progress=false", "workers=2"], check=True, cwd=REPO)


def _run(home: Path, nproc: int, steps: int, device: str, threads: int, tag: str) -> dict:
    from streammotp.engine import checkpoint as ck

    run_dir = home / "runs" / f"bench-{tag}-{int(time.time())}"
    over = ["logger=none", f"paths.root={home}", f"hydra.run.dir={run_dir}", "train.epochs=1",
            f"train.steps_per_epoch={steps}", "train.val_max_windows=1", "train.online_eval=false",
            "train.progress=false", f"train.device={device}", f"train.threads={threads}"]
    env = dict(os.environ, OMP_NUM_THREADS=str(max(threads, 1)), MLFLOW_DISABLE_TELEMETRY="true")
    if nproc == 1:
        cmd = [sys.executable, "-m", "streammotp.train", *over]
    else:
        cmd = ["bash", str(REPO / "launch" / "ddp.sh"), str(nproc), *over]
        env["PYTHON"] = sys.executable
    t0 = time.perf_counter()
    res = subprocess.run(cmd, capture_output=True, text=True, env=env, cwd=REPO)
    wall = time.perf_counter() - t0
    if res.returncode != 0:
        raise RuntimeError(f"{' '.join(cmd[:4])} failed:\n{res.stderr[-4000:]}")
    hist = ck.load(run_dir / ck.LAST)["history"][-1]
    return {"setting": tag, "processes": nproc, "threads_per_process": threads, "device": device, "steps": steps,
            "frames_per_s": hist["frames_per_s"], "epoch_time_s": hist["epoch_time_s"], "wall_s": wall}


def main(argv: list[str]) -> int:
    steps = int(option(argv, "steps", "30"))
    nproc = int(option(argv, "nproc", "2"))
    device = option(argv, "device", "cpu")
    home = Path(option(argv, "home", str(HERE / "results" / "train_home"))).resolve()
    home.mkdir(parents=True, exist_ok=True)
    _ensure_data(home)
    cores = os.cpu_count() or 1
    rows = [
        # warm-up run builds the frame cache and anchors so the timed runs compare training only
        _run(home, 1, 2, device, 1, "warmup"),
        _run(home, 1, steps, device, nproc if device == "cpu" else 0, f"1 process x {nproc} threads"),
        _run(home, 1, steps, device, 1, "1 process x 1 thread"),
        _run(home, nproc, steps, device, 1, f"DDP {nproc} processes x 1 thread"),
    ][1:]
    print(f"\ntraining throughput, default config ({device}, {cores} cores, {platform.processor() or platform.machine()})")
    print(f"{'setting':<36} {'frames/s':>10} {'epoch s':>9} {'wall s':>8}")
    for r in rows:
        print(f"{r['setting']:<36} {r['frames_per_s']:>10.2f} {r['epoch_time_s']:>9.1f} {r['wall_s']:>8.1f}")
    out = HERE / "results" / "train.json"
    out.parent.mkdir(exist_ok=True)
    out.write_text(json.dumps({"bench": "train", "device": device, "cpu_count": cores, "rows": rows}, indent=2))
    print(f"wrote {out}")
    return 0


if __name__ == "__main__":
    sys.exit(main(sys.argv[1:]))
