"""Leave-one-scene-out folds: tune on all scenes but one, test on that one, mean +- std over folds.

    python -m streammotp.experiments.folds --dataroot D --version v1.0-mini --split mini_train \\
        --detections D/detections/megvii_mini_train.json --out DIR \\
        [--grid @conf/tune/kalman_real.yaml] [--ckpt CKPT] [--finetune CKPT [--finetune-minutes 10]] \\
        [--eval-override KEY=VALUE ...]

For the scenes of ``--split`` present in the dataroot, fold i holds scene i out: ``DIR/splits.json``
names ``fold<i>_tune`` (the others) and ``fold<i>_test`` (scene i), read as a splits file (the dataroot
may be read-only). Rows, every one scored on each test scene with the same metrics as ``motp-eval``:

- ``kalman legacy`` and ``kalman synth``: the presets as they are (nothing tuned);
- ``kalman tuned, options off``: the best point on the fold's tuning scenes (AMOTA) among the grid's
  points that leave this issue's options (association metric, its gates, two-stage matching) as in
  ``legacy``; ``kalman tuned, options on``: the best of the whole grid. Both from one pass over the grid;
- ``learned (CKPT)`` with ``--ckpt``: the checkpoint's tracker and eval config, as trained, with
  ``--eval-override KEY=VALUE`` applied (also to the fine-tuned row; Hydra override syntax: ``{car:6.0}``);
- ``fine-tuned`` with ``--finetune CKPT``: per fold a new training run started from CKPT's weights
  (``train.init_from``) on the tuning scenes, its recipe otherwise the checkpoint's, capped at
  ``--finetune-minutes`` (the run's best.pt by its ``train.best_metric`` on those same scenes).

Writes ``DIR/folds.json`` (every fold's metrics, the chosen points, timings, load averages) and
``DIR/table.md`` (mean +- sample std over folds, then per fold), and prints the table. Bad input:
one line on stderr, exit 2.
"""

from __future__ import annotations

import argparse
import json
import math
import os
import statistics
import sys
import tempfile
import time
from pathlib import Path
from typing import Any

from streammotp.resources import conf_dir

COLUMNS = ("amota", "ids", "minade_k6_6s")
OPTION_KEYS = ("association", "giou_min", "mahalanobis_gate", "second_stage_score")


def fold_splits(scenes: list[str]) -> dict[str, list[str]]:
    """``fold<i>_tune`` / ``fold<i>_test`` for each scene i (names never contain 'val': tuning refuses those)."""
    out: dict[str, list[str]] = {}
    for i, held in enumerate(scenes):
        out[f"fold{i}_tune"] = [s for s in scenes if s != held]
        out[f"fold{i}_test"] = [held]
    return out


def options_off(config: dict, legacy: dict) -> bool:
    """Whether an ``eval.kalman`` mapping leaves every option of this issue as the legacy preset has it."""
    return all(config.get(k) == legacy.get(k) for k in OPTION_KEYS)


def mean_std(values: list[float]) -> tuple[float, float]:
    vals = [v for v in values if v is not None and not math.isnan(v)]
    if not vals:
        return float("nan"), float("nan")
    return statistics.fmean(vals), statistics.stdev(vals) if len(vals) > 1 else 0.0


def format_table(rows: dict[str, list[dict]], folds: list[str]) -> str:
    """Markdown: mean +- sample std over folds per row and column, then each fold's AMOTA / IDS."""
    def fmt(m: float, s: float, col: str) -> str:
        return "n/a" if math.isnan(m) else (f"{m:.1f} +- {s:.1f}" if col == "ids" else f"{m:.3f} +- {s:.3f}")

    lines = ["| row | " + " | ".join(COLUMNS) + " |", "|---|" + "---|" * len(COLUMNS)]
    for name, per_fold in rows.items():
        cells = [fmt(*mean_std([f.get(c, float("nan")) for f in per_fold]), c) for c in COLUMNS]
        lines.append(f"| {name} | " + " | ".join(cells) + " |")
    lines += ["", "| row | " + " | ".join(f"{f} AMOTA / IDS" for f in folds) + " |", "|---|" + "---|" * len(folds)]
    for name, per_fold in rows.items():
        lines.append(f"| {name} | " + " | ".join(f"{f['amota']:.3f} / {f['ids']:.0f}" for f in per_fold) + " |")
    return "\n".join(lines)


def parse_overrides(items: list[str]) -> dict[str, Any]:
    """``["max_age=8", "eval.gate_m={car:3.0}"]`` -> ``{"max_age": 8, "gate_m": {"car": 3.0}}``: values in
    Hydra's override grammar, as on ``motp-eval``'s command line; a key that is no ``eval`` field is refused."""
    from dataclasses import fields

    from hydra.core.override_parser.overrides_parser import OverridesParser
    from hydra.errors import HydraException

    from streammotp.tracking.config import EvalConfig

    known = {f.name for f in fields(EvalConfig)}
    parser = OverridesParser.create()
    out = {}
    for item in items:
        try:
            override = parser.parse_override(item)
        except HydraException as err:
            raise ValueError(f"--eval-override {item!r}: {err}") from None
        key = override.key_or_group.removeprefix("eval.")
        if key not in known:
            raise ValueError(f"--eval-override {item!r}: no eval key {key!r}; known: {sorted(known)}")
        out[key] = override.value()
    return out


def learned_eval_map(saved: dict, overrides: dict[str, Any]) -> dict[str, Any]:
    """A learned row's eval config: the checkpoint's own ``eval`` with the command line's overrides on top."""
    return {**{k: v for k, v in saved["config"]["eval"].items() if k != "knobs"}, **overrides}


def _evaluate(tracker_factory, store, split: str, eval_map: dict) -> dict[str, float]:
    from streammotp.config_types import build
    from streammotp.tracking.config import EvalConfig
    from streammotp.tracking.evaluate import evaluate_tracker

    cfg = build(EvalConfig, {**eval_map, "split": split, "export_devkit": False, "figures": {"frames_per_scene": 0}},
                "eval")
    with tempfile.TemporaryDirectory() as tmp:
        metrics, _ = evaluate_tracker(tracker_factory(cfg), store, split, cfg, tmp)
    return {k: float(metrics.get(k, float("nan"))) for k in COLUMNS}


def _kalman_eval(store, split: str, kalman: dict) -> dict[str, float]:
    from streammotp.tracking.evaluate import make_kalman_tracker

    return _evaluate(make_kalman_tracker, store, split, {"kalman": kalman})


def _model_eval(model, store, split: str, eval_map: dict) -> dict[str, float]:
    from streammotp.tracking.evaluate import make_model_tracker

    return _evaluate(lambda cfg: make_model_tracker(model, store, cfg), store, split, eval_map)


def _finetune(ckpt: Path, saved: dict, args, splits_file: Path, tune: str, runs: Path) -> Path:
    """One fine-tuning run on ``tune`` from ``ckpt``'s weights (run folder under ``runs``, MLflow store
    under ``--out``); returns its best (else last) checkpoint."""
    from omegaconf import OmegaConf

    from streammotp.train import run_training

    cfg = json.loads(json.dumps(saved["config"]))
    cfg["data"].update(dataroot=args.dataroot, version=args.version, splits_file=str(splits_file),
                       train_split=tune, val_split=tune, tune_split=tune, sources=[])
    cfg["detector"] = {"name": "json", "path": str(args.detections)}
    cfg["train"].update(init_from=str(ckpt), epochs=args.finetune_epochs, max_minutes=args.finetune_minutes,
                        steps_per_epoch=None, progress=False)
    cfg.update(seed=args.seed, resume=None, ckpt=None, baseline=None)
    root = Path(args.out).resolve()
    cfg["paths"] = {"root": str(root), "data": str(root / "data"), "runs": str(runs), "cache": str(args.cache)}
    cfg["logger"] = {**cfg.get("logger", {}), "enabled": args.mlflow, "run_name": f"finetune-{tune}",
                     "tracking_uri": None}
    result = run_training(OmegaConf.create(cfg), overrides=[])
    run_dir = Path(result["run_dir"])
    return run_dir / "best.pt" if (run_dir / "best.pt").is_file() else run_dir / "last.pt"


def run_folds(args, points: list[dict]) -> dict[str, Any]:
    """Every fold's rows (module docstring); writes folds.json and table.md into ``args.out``."""
    import torch

    from streammotp.data.errors import DataError
    from streammotp.data.store import load_frames
    from streammotp.engine import checkpoint as ckpt_io
    from streammotp.evaluate import load_checkpoint_model
    from streammotp.tracking.kalman import kalman_preset
    from streammotp.tracking.tune import point_config, run_kalman_grid

    torch.set_num_threads(1)
    out = Path(args.out)
    out.mkdir(parents=True, exist_ok=True)
    load_start = os.getloadavg()
    t_start = time.perf_counter()
    model = saved_model = finetune_saved = None
    if args.ckpt:
        model, saved_model = load_checkpoint_model(Path(args.ckpt))
    if args.finetune:
        finetune_saved = ckpt_io.load(args.finetune)
    frame_source = saved_model or finetune_saved
    data = {k: v for k, v in (frame_source["config"]["data"] if frame_source else {}).items()
            if k in ("history_len", "future_len", "min_score", "max_objects", "tracklets")}
    data.update(dataroot=args.dataroot, version=args.version, splits_file=args.splits_file,
                train_split=args.split, val_split=args.split, tune_split=None)
    whole = load_frames(data, args.detections, cache_dir=args.cache, splits=[args.split])
    scenes = [s.name for s in whole.scenes]
    if len(scenes) < 2:
        raise DataError(f"split {args.split!r} has {len(scenes)} scene(s) in {args.dataroot}: folds need >= 2")
    splits = fold_splits(scenes)
    splits_file = out / "splits.json"
    splits_file.write_text(json.dumps(splits, indent=1))
    data.update(splits_file=str(splits_file))
    store = load_frames(data, args.detections, cache_dir=args.cache, splits=list(splits))

    legacy, synth = kalman_preset("legacy"), kalman_preset("synth")
    base = kalman_preset(args.preset)
    rows: dict[str, list[dict]] = {"kalman legacy": [], "kalman synth": [], "kalman tuned, options off": [],
                                   "kalman tuned, options on": []}
    if model is not None:
        rows[f"learned ({Path(args.ckpt).name})"] = []
    if finetune_saved is not None:
        rows[f"fine-tuned from {Path(args.finetune).name}"] = []
    folds = []
    for i, scene in enumerate(scenes):
        tune, test = f"fold{i}_tune", f"fold{i}_test"
        t0 = time.perf_counter()
        grid_rows = run_kalman_grid(store, tune, base, points, predictions=False, echo=False)
        configs = [point_config(base, p) for p in points]
        off = [j for j, c in enumerate(configs) if options_off(c, legacy)]
        best_on = max(range(len(points)), key=lambda j: grid_rows[j]["amota"])
        best_off = max(off, key=lambda j: grid_rows[j]["amota"]) if off else None
        record = {"fold": i, "test_scene": scene, "tune_scenes": splits[tune], "grid_s": time.perf_counter() - t0,
                  "best_on": {"point": points[best_on], "tune_amota": grid_rows[best_on]["amota"]},
                  "best_off": None if best_off is None else {"point": points[best_off],
                                                             "tune_amota": grid_rows[best_off]["amota"]},
                  "test": {}, "learned_eval": {}}
        evaluated = {"kalman legacy": _kalman_eval(store, test, legacy),
                     "kalman synth": _kalman_eval(store, test, synth),
                     "kalman tuned, options on": _kalman_eval(store, test, configs[best_on])}
        if best_off is not None:
            evaluated["kalman tuned, options off"] = _kalman_eval(store, test, configs[best_off])
        if model is not None:
            eval_map = learned_eval_map(saved_model, args.eval_override)
            name = f"learned ({Path(args.ckpt).name})"
            evaluated[name] = _model_eval(model, store, test, eval_map)
            record["learned_eval"][name] = eval_map
        if finetune_saved is not None:
            t1 = time.perf_counter()
            tuned_ckpt = _finetune(Path(args.finetune), finetune_saved, args, splits_file, tune,
                                   out / f"fold{i}" / "runs")
            tuned_model, tuned_saved = load_checkpoint_model(tuned_ckpt)
            eval_map = learned_eval_map(tuned_saved, args.eval_override)
            name = f"fine-tuned from {Path(args.finetune).name}"
            evaluated[name] = _model_eval(tuned_model, store, test, eval_map)
            record["learned_eval"][name] = eval_map
            record["finetune"] = {"checkpoint": str(tuned_ckpt), "s": time.perf_counter() - t1}
        for name, metrics in evaluated.items():
            rows[name].append(metrics)
        record["test"] = evaluated
        folds.append(record)
        print(f"fold {i} (test {scene}): " + "  ".join(f"{n}: {m['amota']:.3f}" for n, m in evaluated.items()),
              flush=True)
    rows = {k: v for k, v in rows.items() if len(v) == len(scenes)}
    table = format_table(rows, [f"{f['test_scene']}" for f in folds])
    result = {"dataroot": str(args.dataroot), "version": args.version, "split": args.split,
              "detections": str(args.detections), "preset": args.preset, "grid": str(args.grid),
              "grid_points": len(points), "scenes": scenes, "folds": folds,
              "summary": {name: {c: dict(zip(("mean", "std"), mean_std([f[c] for f in per]))) for c in COLUMNS}
                          for name, per in rows.items()},
              "seconds": time.perf_counter() - t_start, "loadavg_start": load_start, "loadavg_end": os.getloadavg()}
    (out / "folds.json").write_text(json.dumps(result, indent=1))
    (out / "table.md").write_text(table + "\n")
    print("\n" + table)
    return result


def build_parser() -> argparse.ArgumentParser:
    p = argparse.ArgumentParser(prog="python -m streammotp.experiments.folds", description=__doc__.splitlines()[0])
    p.add_argument("--dataroot", required=True)
    p.add_argument("--version", required=True)
    p.add_argument("--split", required=True, help="the scenes to fold over (e.g. mini_train); never a test split")
    p.add_argument("--splits-file", default=None, help="resolve a custom --split from this file")
    p.add_argument("--detections", required=True, help="detection-results JSON of those scenes")
    p.add_argument("--out", required=True, help="folder for splits.json, folds.json, table.md (and fine-tuning runs)")
    p.add_argument("--preset", default="legacy", help="the Kalman preset the grid starts from (conf/eval/kalman/)")
    p.add_argument("--grid", default=f"@{conf_dir() / 'tune' / 'kalman_real.yaml'}", help="tracking.tune grid: JSON, or @FILE (JSON / YAML)")
    p.add_argument("--ckpt", default=None, help="also a learned-tracker row: this checkpoint, as trained")
    p.add_argument("--finetune", default=None, help="also a fine-tuned row: per fold, train.init_from this checkpoint")
    p.add_argument("--finetune-minutes", type=float, default=10.0, help="train.max_minutes of each fine-tuning run")
    p.add_argument("--finetune-epochs", type=int, default=5, help="train.epochs of each fine-tuning run")
    p.add_argument("--eval-override", action="append", default=[], metavar="KEY=VALUE",
                   help="eval.KEY of the learned and fine-tuned rows (repeatable; Hydra override syntax)")
    p.add_argument("--mlflow", action="store_true", help="log the fine-tuning runs (store under --out)")
    p.add_argument("--seed", type=int, default=0)
    p.add_argument("--cache", default=str(Path(os.environ.get("STREAMMOTP_HOME", os.getcwd())) / ".cache"),
                   help="frame cache folder (default: the project's, $STREAMMOTP_HOME or . /.cache)")
    return p


def main(argv: list[str] | None = None) -> int:
    args = build_parser().parse_args(argv)
    if "val" in args.split.lower() or "test" in args.split.lower():
        print(f"folds: error: refusing to fold over {args.split!r}: a split kept aside for testing", file=sys.stderr)
        return 2
    import yaml

    from streammotp.data.errors import DataError
    from streammotp.engine.checkpoint import CheckpointError
    from streammotp.nusc.splits import SplitError
    from streammotp.tracking.tune import grid_points, load_grid

    from streammotp.config_types import build
    from streammotp.tracking.config import KalmanConfig
    from streammotp.tracking.kalman import kalman_preset
    from streammotp.tracking.tune import point_config

    try:  # the grid, the preset and the overrides first: a bad key fails before any fold runs
        args.eval_override = parse_overrides(args.eval_override)
        points = grid_points(load_grid(args.grid))
        base = kalman_preset(args.preset)
        for point in points:
            build(KalmanConfig, point_config(base, point), "eval.kalman")
        for path in (args.detections, args.ckpt, args.finetune):
            if path and not Path(path).is_file():
                raise FileNotFoundError(f"{path}: no such file")
    except (ValueError, TypeError, FileNotFoundError, yaml.YAMLError) as err:
        print(f"folds: error: {err}", file=sys.stderr)
        return 2
    try:
        run_folds(args, points)
    except (DataError, CheckpointError, SplitError) as err:
        print(f"folds: error: {err}", file=sys.stderr)
        return 2
    return 0


if __name__ == "__main__":
    sys.exit(main())
