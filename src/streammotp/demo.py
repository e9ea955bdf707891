"""``make demo`` / ``python -m streammotp.demo [overrides]``: the whole pipeline on the default data.

1. synthesize the default dataset (``data.dataroot``) when it is absent;
2. train the small demo config (``experiment=demo``: conf/experiment/demo.yaml + conf/train/demo.yaml: a fixed number of steps,
   ``train.max_minutes`` only a safety cap), logging to the embedded MLflow store; the trainer
   validates on ``data.tune_split`` and keeps the best checkpoint by its AMOTA. Each setting has a
   model trained on its own inputs (as the paper's Setting 1 protocol does): the demo's detector for
   Setting 2, and (``demo.setting1_model``) GT detections for Setting 1, trained in a second process
   at the same time (one thread each, so two cores train both in the time of one);
3. evaluate on the val split, never used for any choice: the trained model and the Kalman baseline
   through the same tracking path and metrics, in the paper's two settings (one process each, at the
   same time): Setting 2 (tracked histories, the demo's detector, prediction on vehicles at TP recall
   0.6, 6 s) and Setting 1 (GT detections and GT past, all classes, 3 s);
4. print the results tables (which is better, per metric) and how to open the run in MLflow.
"""

from __future__ import annotations

import math
import os
import subprocess
import sys
import time
from datetime import datetime
from pathlib import Path

# (key, higher is better) in the order the table shows them; metric names of docs/design.md.
TABLE = [("amota", True), ("amotp", False), ("mota", True), ("recall", True), ("ids", False), ("frag", False),
         ("minade_k1_3s", False), ("minade_k6_3s", False), ("minfde_k6_3s", False), ("mr_k6_3s", False),
         ("minade_k1_6s", False), ("minade_k6_6s", False), ("minfde_k6_6s", False), ("mr_k6_6s", False),
         ("tc_3s", False), ("mode_nll_3s", False)]
SETTING1_TABLE = [("minade_k1_3s", False), ("minfde_k1_3s", False), ("minade_k6_3s", False), ("minfde_k6_3s", False),
                  ("mr_k6_3s", False), ("tc_3s", False), ("mode_nll_3s", False)]
PRED_RECALL = 0.6  # Setting 2's prediction metrics on TP detections at this recall (the paper's protocol)


def _compose(extra: list[str]):
    """``experiment=demo`` with ``extra`` overrides, and its ``demo`` node (how the demo runs, taken out of
    the config so the training run's params are the model's and the data's only)."""
    from omegaconf import open_dict

    from streammotp.hydra_app import compose

    if not any(a.startswith("paths.root=") for a in extra):
        # conf/config.yaml's default reads hydra:runtime.cwd, which only the Hydra app sets.
        extra = [f"paths.root={os.environ.get('STREAMMOTP_HOME', os.getcwd())}", *extra]
    cfg = compose(overrides=["experiment=demo", *extra], job_name="demo")
    with open_dict(cfg):
        demo = cfg.pop("demo")
    return cfg, demo


def _ensure_dataset(cfg, workers: int) -> None:
    root = Path(str(cfg.data.dataroot))
    if (root / str(cfg.data.version) / "scene.json").exists() and Path(str(cfg.detector.path)).exists():
        print(f"[demo] dataset present: {root}")
        return
    from streammotp.world.cli import main as synth_main

    print(f"[demo] synthesizing the default dataset into {root} ...", flush=True)
    code = synth_main(["synth", f"out={root}", f"workers={workers}"])
    if code:
        raise SystemExit(f"[demo] synthesis failed (exit {code})")


def results_table(rows: dict[str, dict[str, float]], table: list[tuple[str, bool]] = TABLE) -> str:
    """Markdown table of the metrics every row has, with a last column naming the better row."""
    names = list(rows)
    keys = [(k, hi) for k, hi in table if all(k in rows[n] for n in names)]
    lines = ["| metric | " + " | ".join(names) + " | better |", "|---|" + "---|" * len(names) + "---|"]
    for key, higher in keys:
        vals = [float(rows[n][key]) for n in names]
        finite = [v for v in vals if math.isfinite(v)]
        if len(finite) < len(vals):
            winner = "n/a"  # a metric one row could not compute is no win for the other
        else:
            best = max(finite) if higher else min(finite)
            winner = names[vals.index(best)] if vals.count(best) == 1 else "tie"
        arrow = "higher" if higher else "lower"
        lines.append(f"| {key} ({arrow} is better) | " + " | ".join(f"{v:.4g}" for v in vals) + f" | {winner} |")
    return "\n".join(lines)


def ui_hint(cfg, run_id: str) -> str:
    """Where to look at the run: the literal ``mlflow ui`` command for this store, or its server's URL."""
    from streammotp.engine import mlflow_store as ms

    store = ms.resolve_store(str(cfg.paths.root), cfg.logger.tracking_uri)
    where = f"MLflow run {run_id} (experiment '{cfg.logger.experiment}')"
    command = ms.ui_command(store)
    if command is None:
        return f"{where}: open {store.tracking_uri}"
    return f"{where}: run `{command}` and open http://127.0.0.1:5000"


def setting1_overrides(argv: list[str], run_dir: Path) -> list[str]:
    """``motp-train`` overrides of the Setting 1 model: the demo's config and the user's overrides, trained
    on GT detections (Setting 1's inputs) into ``run_dir``."""
    return ["experiment=demo", *argv, "detector=gt", "logger.run_name=demo-setting1", f"hydra.run.dir={run_dir}"]


def _start_setting1_training(cfg, argv: list[str]) -> tuple[subprocess.Popen, Path]:
    now = datetime.now()  # microseconds, as conf/config.yaml's run folders: demos started together get their own
    run_dir = Path(str(cfg.paths.runs)) / now.strftime("%Y-%m-%d") / now.strftime("%H-%M-%S-%f-demo-setting1")
    run_dir.mkdir(parents=True, exist_ok=True)
    log_path = run_dir / "stdout.log"
    with open(log_path, "w") as log_file:
        proc = subprocess.Popen([sys.executable, "-m", "streammotp.train", *setting1_overrides(argv, run_dir)],
                                stdout=log_file, stderr=subprocess.STDOUT)
    print(f"[demo] training the Setting 1 model (GT detections) in a second process: log {log_path}", flush=True)
    return proc, run_dir


def _load_best(run_dir: Path):
    from streammotp.evaluate import load_checkpoint_model

    best = run_dir / "best.pt"
    return load_checkpoint_model(best if best.exists() else run_dir / "last.pt")[0]


def _setting_rows(cfg, eval_cfg: dict, run_dir: Path, out_dir: Path, setting: str) -> dict[str, dict[str, float]]:
    """One table's rows: the model of ``run_dir`` and the Kalman on ``cfg``'s val split, files under
    ``out_dir/val_<setting>_{streammotp,kalman}``."""
    from streammotp.data import load_frames_from_cfg
    from streammotp.tracking.evaluate import evaluate_baseline, evaluate_model

    val = str(cfg.data.val_split)
    store = load_frames_from_cfg(cfg, splits=[val])
    model = _load_best(run_dir)
    return {"streammotp": evaluate_model(model, store, val, eval_cfg, out_dir / f"val_{setting}_streammotp"),
            "kalman": evaluate_baseline(store, val, eval_cfg, out_dir / f"val_{setting}_kalman")}


def setting1_rows(argv: list[str], run_dir: Path, out_dir: Path) -> dict[str, dict[str, float]]:
    """Setting 1's rows (GT detections and GT past): the model of ``run_dir`` and the Kalman on the val split.
    Runs in a process of its own beside Setting 2's (one thread: two cores score both settings at once)."""
    import torch
    from omegaconf import OmegaConf

    torch.set_num_threads(1)
    cfg1, _ = _compose([*argv, "detector=gt", "eval.setting=one_step", "data.tracklets.mode=previous"])
    return _setting_rows(cfg1, OmegaConf.to_container(cfg1.eval, resolve=True), run_dir, out_dir, "setting1")


def _evaluate(cfg, argv: list[str], run_dir: Path, s1_training: tuple[subprocess.Popen, Path] | None):
    """Both trackers on the val split through the same path and metrics (training validated and chose its
    checkpoint on data.tune_split, so nothing here was tuned on these scenes). Setting 1 is scored in a
    second process (spawned once its model is trained) while this one scores Setting 2. Returns the two
    tables' rows."""
    import multiprocessing
    from concurrent.futures import ProcessPoolExecutor

    from omegaconf import OmegaConf

    def setting1_model_dir() -> Path:
        if s1_training is None:
            return run_dir
        proc, run_dir1 = s1_training
        if proc.poll() is None:
            print("[demo] waiting for the Setting 1 model ...", flush=True)
        if proc.wait():
            raise SystemExit(f"[demo] the Setting 1 model's training failed (exit {proc.returncode}): see "
                             f"{run_dir1 / 'stdout.log'}")
        return run_dir1

    with ProcessPoolExecutor(1, mp_context=multiprocessing.get_context("spawn")) as pool:
        rows1 = None
        if s1_training is None or s1_training[0].poll() is not None:
            rows1 = pool.submit(setting1_rows, argv, setting1_model_dir(), run_dir)
        setting2 = {**OmegaConf.to_container(cfg.eval, resolve=True), "tp_recall": PRED_RECALL}
        rows2 = _setting_rows(cfg, setting2, run_dir, run_dir, "setting2")
        if rows1 is None:
            rows1 = pool.submit(setting1_rows, argv, setting1_model_dir(), run_dir)
        return rows2, rows1.result()


def main(argv: list[str] | None = None) -> int:
    argv = sys.argv[1:] if argv is None else list(argv)
    t0 = time.monotonic()
    cfg, demo = _compose(argv)
    _ensure_dataset(cfg, int(demo.synth_workers))
    from streammotp.train import run_training

    s1_training = _start_setting1_training(cfg, argv) if demo.setting1_model else None
    try:
        print(f"[demo] training ({cfg.train.epochs} epochs; safety cap {cfg.train.max_minutes} min), then a "
              f"validation on {cfg.data.get('tune_split') or cfg.data.val_split} ...", flush=True)
        metrics = run_training(cfg)
        rows2, rows1 = _evaluate(cfg, argv, Path(metrics["run_dir"]), s1_training)
    finally:
        if s1_training is not None and s1_training[0].poll() is None:
            s1_training[0].terminate()

    print(f"\n[demo] {metrics['step']} training steps (ended: {metrics['end_reason']}); results on the val split "
          f"{cfg.data.val_split}, which nothing was tuned on\n")
    print(f"Setting 2 (multi-step MOTP): {cfg.detector.name} detections, tracked histories; prediction on the "
          f"vehicle classes, true positives at recall {PRED_RECALL}\n")
    print(results_table(rows2))
    trained_on = "the model trained on GT detections" if s1_training is not None else f"the {cfg.detector.name} model"
    print(f"\nSetting 1 (one-step MOTP): GT detections and GT past, all classes, 3 s; StreamMOTP is {trained_on}\n")
    print(results_table(rows1, SETTING1_TABLE))
    if metrics["end_reason"] != "finished":
        print(f"\n[demo] WARNING: training ended early ({metrics['end_reason']}, safety cap train.max_minutes="
              f"{cfg.train.max_minutes}): the budget is a number of steps, so these tables do not count.")
    if "amota" in rows2["kalman"] and "amota" in rows2["streammotp"]:
        better = max(rows2, key=lambda n: rows2[n]["amota"])
        print(f"\n[demo] by AMOTA the better tracker here is: {better}. The demo trains for minutes on CPU; "
              f"train=cpu_long trains longer, the paper 180 epochs (conf/train/paper.yaml).")
    print(f"\n[demo] {ui_hint(cfg, metrics['run_id'])}; checkpoints in {metrics['run_dir']}")
    if s1_training is not None:
        print(f"[demo] the Setting 1 model (run 'demo-setting1'): checkpoints in {s1_training[1]}")
    print(f"[demo] total wall time {(time.monotonic() - t0) / 60:.1f} min")
    return 0


if __name__ == "__main__":
    sys.exit(main())
