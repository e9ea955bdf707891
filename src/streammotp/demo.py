"""``make demo`` / ``python -m streammotp.demo [overrides]``: the whole pipeline on the default data.

1. synthesize the default dataset (``data.dataroot``) when it is absent;
2. train the small demo config (conf/demo.yaml + conf/train/demo.yaml, time-capped by
   ``train.max_minutes``), logging to the embedded MLflow store;
3. evaluate on val: the trained model (the trainer's final online validation over whole val scenes)
   and the Kalman baseline through the same tracking path and metrics;
4. print one results table (which is better, per metric) and how to open the run in MLflow.
"""

from __future__ import annotations

import math
import os
import sys
import time
from pathlib import Path

from streammotp.train import CONF_DIR

# (key, higher is better) in the order the table shows them; DESIGN.md metric names.
TABLE = [("amota", True), ("amotp", False), ("mota", True), ("recall", True), ("ids", False), ("frag", False),
         ("minade_k6_3s", False), ("minfde_k6_3s", False), ("mr_k6_3s", False),
         ("minade_k6_6s", False), ("minfde_k6_6s", False), ("mr_k6_6s", False), ("tc_3s", False)]


def _compose(extra: list[str]):
    from hydra import compose, initialize_config_dir
    from omegaconf import OmegaConf

    demo = OmegaConf.load(CONF_DIR / "demo.yaml")
    if not any(a.startswith("paths.root=") for a in extra):
        # conf/config.yaml's default reads hydra:runtime.cwd, which only the Hydra app sets.
        extra = [f"paths.root={os.environ.get('STREAMMOTP_HOME', os.getcwd())}", *extra]
    with initialize_config_dir(config_dir=str(CONF_DIR), version_base="1.3", job_name="demo"):
        cfg = compose(config_name="config", overrides=[*demo.overrides, *extra])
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


def results_table(rows: dict[str, dict[str, float]]) -> str:
    """Markdown table of the metrics every row has, with a last column naming the better row."""
    names = list(rows)
    keys = [(k, hi) for k, hi in TABLE if all(k in rows[n] for n in names)]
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


def main(argv: list[str] | None = None) -> int:
    argv = sys.argv[1:] if argv is None else list(argv)
    t0 = time.monotonic()
    cfg, demo = _compose(argv)
    _ensure_dataset(cfg, int(demo.synth_workers))
    from streammotp.train import run_training

    print(f"[demo] training ({cfg.train.epochs} epochs; safety cap {cfg.train.max_minutes} min), then a validation "
          f"on {cfg.data.get('tune_split') or cfg.data.val_split} ...", flush=True)
    metrics = run_training(cfg)

    # Both trackers on the val split through the same path and metrics (training validated and chose its
    # checkpoint on data.tune_split, so nothing here was tuned on these scenes).
    from streammotp.data import load_frames_from_cfg
    from streammotp.evaluate import load_checkpoint_model
    from streammotp.tracking.evaluate import evaluate_baseline, evaluate_model

    run_dir = Path(metrics["run_dir"])
    best = run_dir / "best.pt"
    model, _ = load_checkpoint_model(best if best.exists() else run_dir / "last.pt")
    val = str(cfg.data.val_split)
    store = load_frames_from_cfg(cfg, splits=[val])
    rows = {"streammotp": evaluate_model(model, store, val, cfg.eval, run_dir / "streammotp_val"),
            "kalman": evaluate_baseline(store, val, cfg.eval, run_dir / "kalman_val")}

    print("\n[demo] results on the val split "
          f"({cfg.data.val_split}, detector={cfg.detector.name}, {metrics['step']} training steps, "
          f"ended: {metrics['end_reason']})\n")
    print(results_table(rows))
    if metrics["end_reason"] != "finished":
        print(f"\n[demo] WARNING: training ended early ({metrics['end_reason']}, safety cap train.max_minutes="
              f"{cfg.train.max_minutes}): the budget is a number of steps, so this table does not count.")
    if "amota" in rows["kalman"] and "amota" in rows["streammotp"]:
        better = max(rows, key=lambda n: rows[n]["amota"])
        print(f"\n[demo] by AMOTA the better tracker here is: {better}. The demo trains for minutes on CPU; the "
              f"paper trains 180 epochs (conf/train/paper.yaml).")
    print(f"\n[demo] MLflow run {metrics['run_id']}: run `make ui` and open http://127.0.0.1:5000 "
          f"(experiment '{cfg.logger.experiment}'); checkpoints in {metrics['run_dir']}")
    print(f"[demo] total wall time {(time.monotonic() - t0) / 60:.1f} min")
    return 0


if __name__ == "__main__":
    sys.exit(main())
