"""Online inference per frame: model step + track management, and the Kalman baseline, on the same scenes.

    python -m bench bench_tracking [--frames=20] [--sizes=50,100,200] [--ckpt=RUN/best.pt] [--repeats=2]

Scenes: one synthetic scene (``streammotp.world``, ``gt`` detector) tiled side by side (copies
shifted 300 m apart) until every frame holds exactly N detections, so motion and density per copy
stay realistic. The model is a trained checkpoint's (``--ckpt``, run with its own eval knobs: the
training run's ``eval.*`` and the tuned knob file beside it, as motp-eval runs it) or else the default
``ModelConfig()`` (the default model) untrained (timings only; it associates little, so the bank stays full
of lost tracks). 1 CPU thread (``torch.set_num_threads(1)``). Reports ms/frame, best of
``--repeats`` runs: total, model (core + memory write), tracker bookkeeping, the Kalman baseline's
step, and the machine's one-thread matmul GFLOP/s measured in the same run.
"""

from __future__ import annotations

import json
import os
import platform
import sys
import time
from pathlib import Path

os.environ.setdefault("OMP_NUM_THREADS", "1")

import numpy as np  # noqa: E402
import torch  # noqa: E402
from tensordict import TensorDict  # noqa: E402

from bench.options import option  # noqa: E402

HERE = Path(__file__).resolve().parent


def base_scene(workdir: Path):
    from streammotp.data.store import load_frames
    from streammotp.world.cli import main as synth

    out = workdir / "synth"
    if not (out / ".done").exists():
        rc = synth([f"out={out}", "progress=false", "synth.seed=3", "synth.num_train_scenes=1", "synth.num_val_scenes=1"])
        if rc != 0:
            raise RuntimeError("synthesis failed")
        (out / ".done").write_text("")
    store = load_frames({"dataroot": str(out), "version": "v1.0-trainval", "train_split": "synth_train",
                         "val_split": "synth_val"}, out / "detections" / "gt.json", cache_dir=workdir / "cache",
                        splits=["synth_val"])
    return store.scene_frames(store.split_scene_ids("synth_val")[0])


def tiled_frames(frames: TensorDict, n: int) -> TensorDict:
    """Frames with exactly ``n`` valid detections: the scene's detections copied, shifted 300 m per copy."""
    T = frames.shape[0]
    keys = ("xyz", "wlh", "yaw", "vel", "cls", "score", "gt_inst")
    out = {k: [] for k in keys}
    for t in range(T):
        m = frames["det", "mask"][t]
        det = {k: frames["det", k][t][m] for k in keys}
        c = int(np.ceil(n / max(int(m.sum()), 1)))
        for k in keys:
            parts = []
            for i in range(c):
                v = det[k].clone()
                if k == "xyz":
                    v[:, 0] += 300.0 * i
                if k == "gt_inst":
                    v = torch.where(v >= 0, v + 100000 * i, v)
                parts.append(v)
            out[k].append(torch.cat(parts)[:n])
    td = TensorDict({"det": {k: torch.stack(v) for k, v in out.items()}}, batch_size=[T])
    td.set(("det", "mask"), torch.ones(T, n, dtype=torch.bool))
    for k in ("timestamp", "ego", "frame_idx", "sample_idx", "scene_id", "is_init"):
        td.set(k, frames[k].clone())
    return td


class Timed:
    def __init__(self, fn):
        self.fn, self.seconds = fn, 0.0

    def __call__(self, td):
        t0 = time.perf_counter()
        out = self.fn(td)
        self.seconds += time.perf_counter() - t0
        return out


def _model_and_knobs(ckpt: str | None):
    """(model in eval mode, tracker knobs as an EvalConfig, model conf) of a checkpoint or the default conf."""
    from dataclasses import asdict

    from streammotp.config_types import build
    from streammotp.model import ModelConfig, build_model
    from streammotp.tracking.config import EvalConfig

    if ckpt is None:
        conf = asdict(ModelConfig())  # the default model
        torch.manual_seed(0)
        return build_model(conf).eval(), EvalConfig(birth_score=0.0), conf
    from streammotp.evaluate import load_checkpoint_model
    from streammotp.tracking.knobs import knobs_path, load_knobs

    model, saved = load_checkpoint_model(Path(ckpt))
    knobs = {k: v for k, v in saved["config"]["eval"].items() if k != "knobs"}
    kfile = knobs_path(Path(ckpt).parent, str(saved["config"]["detector"].get("name", "json")))
    if kfile.is_file():
        knobs.update(load_knobs(kfile))
    return model, build(EvalConfig, knobs, "eval"), saved["config"]["model"]


def _time_once(model, cfg, base: TensorDict, sizes: list[int], n_frames: int, kal_conf: dict) -> list[dict]:
    from streammotp.config_types import build
    from streammotp.tracking.boxes import frame_detections
    from streammotp.tracking.config import KalmanConfig
    from streammotp.tracking.kalman import KalmanTracker
    from streammotp.tracking.online import ModelStep, OnlineTracker
    from streammotp.tracking.runner import ModelSceneTracker

    rows = []
    for n in sizes:
        frames = tiled_frames(base, n)[: n_frames + 3]
        core, writer = Timed(model.core), Timed(model.writer)
        step = ModelStep(core, writer, model.cfg.history_len, model.cfg.num_modes, model.cfg.future_len)
        trk = ModelSceneTracker(OnlineTracker(step, cfg.online(), capacity=n))
        trk.reset()
        with torch.no_grad():
            for t in range(3):
                trk.step(frames[t])
            core.seconds = writer.seconds = 0.0
            t0 = time.perf_counter()
            for t in range(3, frames.shape[0]):
                trk.step(frames[t])
            total = time.perf_counter() - t0
        nf = frames.shape[0] - 3
        kal = KalmanTracker(build(KalmanConfig, kal_conf, "eval.kalman"))
        dets = [(frame_detections(frames[t]), float(frames[t]["timestamp"])) for t in range(frames.shape[0])]
        for d, ts in dets[:3]:
            kal.step(d, ts)
        t0 = time.perf_counter()
        for d, ts in dets[3:]:
            kal.step(d, ts)
        kal_s = time.perf_counter() - t0
        model_ms = 1000 * (core.seconds + writer.seconds) / nf
        rows.append({"objects": n, "frames": nf, "online_ms_per_frame": 1000 * total / nf, "model_ms_per_frame": model_ms,
                     "tracker_ms_per_frame": 1000 * total / nf - model_ms, "kalman_ms_per_frame": 1000 * kal_s / nf,
                     "alive_tracks_end": int(trk.bank["mask"].sum())})
    return rows


def main(argv: list[str]) -> int:
    sys.path.insert(0, str(HERE))
    from bench_model import _calibration

    torch.set_num_threads(1)
    n_frames = int(option(argv, "frames", "20"))
    sizes = [int(s) for s in option(argv, "sizes", "50,100,200").split(",")]
    repeats = int(option(argv, "repeats", "2"))
    ckpt = option(argv, "ckpt", None)
    model, cfg, conf = _model_and_knobs(ckpt)
    from streammotp.tracking.kalman import kalman_preset

    kal_conf = kalman_preset("synth")
    workdir = HERE / "results" / "tracking-work"
    workdir.mkdir(parents=True, exist_ok=True)
    base = base_scene(workdir)
    calib = _calibration()
    runs = [_time_once(model, cfg, base, sizes, n_frames, kal_conf) for _ in range(repeats)]
    rows = [min((r[i] for r in runs), key=lambda row: row["online_ms_per_frame"]) for i in range(len(sizes))]
    print(f"model: {ckpt or 'untrained default conf'}; one-thread matmul {calib['matmul_gflops_1thread']:.0f} GFLOP/s, "
          f"load {calib['loadavg_1m']:.2f}; best of {repeats}")
    print(f"{'objects':>8s} {'online ms':>10s} {'model ms':>9s} {'tracker ms':>11s} {'kalman ms':>10s}")
    for r in rows:
        print(f"{r['objects']:>8d} {r['online_ms_per_frame']:>10.1f} {r['model_ms_per_frame']:>9.1f} "
              f"{r['tracker_ms_per_frame']:>11.2f} {r['kalman_ms_per_frame']:>10.2f}")
    result = {"machine": {"cpu": platform.processor() or platform.machine(), "threads": 1,
                          "cores": os.cpu_count(), "python": sys.version.split()[0], "torch": torch.__version__,
                          **calib},
              "checkpoint": ckpt, "repeats": repeats,
              "model": {k: conf[k] for k in ("dim", "heads", "num_layers", "num_modes", "neighbours", "memory_len")},
              "rows": rows}
    (HERE / "results").mkdir(exist_ok=True)
    (HERE / "results" / "tracking.json").write_text(json.dumps(result, indent=1))
    return 0


if __name__ == "__main__":
    sys.exit(main(sys.argv[1:]))
