"""Tune a tracker's few knobs on a *tuning* split (never val), by AMOTA.

    python -m streammotp.tracking.tune --dataroot D --version V --split synth_tune \\
        --detections D/detections/centerpoint.json [--grid '{"max_age": [1, 2, 3]}'] [--out tune.json]
    python -m streammotp.tracking.tune --ckpt RUN_DIR/best.pt --split synth_tune [--detections J] [--detector NAME]

``--splits-file F`` resolves a custom ``--split`` from F instead of ``<dataroot>/<version>/splits.json``
(as ``data.splits_file`` and ``motp-score --splits-file`` do); ``--no-predictions`` tracks and scores
without writing futures (the choice is by AMOTA; several times faster).

Grid search over the product of the grid's lists (defaults below), or over the union of the products
of a JSON list of such objects (so each association metric meets only its own gate values); each
point runs the tracker through the same loop and metrics as ``motp-eval``. Without ``--ckpt`` it tunes the Kalman baseline
(``eval.kalman.*``, from the ``--preset``: print the winning values, record them as a preset under
conf/eval/kalman/);
with ``--ckpt`` the learned tracker's knobs (``eval.*`` of the checkpoint's own run as the base), and
writes the best ones beside the checkpoint (``tracker_knobs-<detector>.json``), where ``motp-eval``
picks them up.
"""

from __future__ import annotations

import argparse
import itertools
import json
import sys
import tempfile
import time
from pathlib import Path

KALMAN_GRID = {  # 96 points (the Kalman is cheap)
    "match_scale": [1.0, 1.5],
    "max_age": [4, 8, 12],
    "min_hits": [1, 2],
    "birth_score": [0.3, 0.5],
    "report_coasted": [False, True],
    "track_score_hits": [0.0, 3.0],
}
MODEL_GRID = {  # 24 points
    "output_coasted": [False, True],
    "max_age": [4, 8, 12],
    "track_score_hits": [0.0, 3.0],
    "birth_score": [0.3, 0.5],
}
COLUMNS = ("amota", "mota", "ids", "minade_k6_3s")


def point_config(base: dict, point: dict) -> dict:
    """The ``eval.kalman`` mapping of one grid point: ``match_scale`` scales every class gate, and
    ``field.class`` (e.g. ``mahalanobis_gate.pedestrian``) sets one class of a per-class field."""
    from streammotp.nusc.classes import TRACKING_CLASSES

    k = json.loads(json.dumps(base))
    for key, value in point.items():
        field_name, _, cls = key.partition(".")
        if key == "match_scale":
            k["match_distance"] = {c: round(float(v) * float(value), 3) for c, v in base["match_distance"].items()}
        elif cls and field_name in k and cls in TRACKING_CLASSES:
            current = k[field_name]
            k[field_name] = {**({c: current for c in TRACKING_CLASSES} if not isinstance(current, dict) else current),
                             cls: value}
        elif key in k:
            k[key] = value
        else:
            raise ValueError(f"grid key {key!r} is not an eval.kalman field (known: {sorted(k)} + match_scale, "
                             f"field.class)")
    return k


def model_point(base: dict, point: dict) -> dict:
    """The ``eval`` mapping of one grid point of the learned tracker (``gate_scale`` scales ``gate_m``)."""
    from streammotp.tracking.knobs import known_knobs

    e = json.loads(json.dumps(base))
    for key, value in point.items():
        if key == "gate_scale":
            if not e.get("gate_m"):
                raise ValueError("grid key 'gate_scale' needs eval.gate_m in the checkpoint's eval config")
            e["gate_m"] = {c: round(float(v) * float(value), 3) for c, v in e["gate_m"].items()}
        elif key in known_knobs():
            e[key] = value
        else:
            raise ValueError(f"grid key {key!r} is not a tracker knob (known: {sorted(known_knobs())} + gate_scale)")
    return e


def grid_points(grid: dict | list[dict]) -> list[dict]:
    """The points of a grid: the product of ``{param: [values]}``, or the union of the products of a list."""
    parts = grid if isinstance(grid, list) else [grid]
    points = []
    for part in parts:
        if not isinstance(part, dict) or not all(isinstance(v, list) for v in part.values()):
            raise ValueError(f"a grid is {{param: [values]}} or a list of those, got {part!r}")
        keys = list(part)
        points += [dict(zip(keys, values)) for values in itertools.product(*(part[k] for k in keys))]
    return points


def load_grid(text: str) -> dict | list[dict]:
    """``--grid``: JSON text, or ``@FILE`` (JSON or YAML, e.g. conf/tune/kalman_real.yaml)."""
    import yaml

    if not text.startswith("@"):
        return json.loads(text)
    path = Path(text[1:])
    if not path.is_file():
        raise FileNotFoundError(f"{path}: grid file not found")
    return yaml.safe_load(path.read_text())


def run_kalman_grid(store, split: str, base: dict, points: list[dict], predictions: bool = False,
                    echo: bool = True) -> list[dict]:
    """Every point's metrics (``COLUMNS``, seconds) of the Kalman from ``base`` on ``split``, in grid order."""
    from streammotp.tracking.config import EvalConfig
    from streammotp.tracking.evaluate import evaluate_baseline

    rows = []
    for point in points:
        t0 = time.perf_counter()
        with tempfile.TemporaryDirectory() as tmp:
            m = evaluate_baseline(store, split, EvalConfig(kalman=point_config(base, point), export_devkit=False,
                                                           predictions=predictions), out_dir=tmp)
        rows.append({**point, **{k: m.get(k, float("nan")) for k in COLUMNS}, "s": time.perf_counter() - t0})
        if echo:
            print(json.dumps(rows[-1]), flush=True)
    return rows


def _table(rows: list[dict], keys: list[str]) -> str:
    def cell(r: dict, k: str) -> str:
        v = r.get(k, "-")
        return f"{v:>12.4g}" if isinstance(v, float) else f"{json.dumps(v) if isinstance(v, dict) else v!s:>12s}"

    head = " ".join(f"{k:>12s}" for k in [*keys, *COLUMNS[:3]])
    return "\n".join([head, *(" ".join(cell(r, k) for k in [*keys, *COLUMNS[:3]]) for r in rows[:10])])


def main(argv: list[str] | None = None) -> int:
    p = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    p.add_argument("--ckpt", default=None, help="tune the learned tracker of this checkpoint (else the Kalman)")
    p.add_argument("--dataroot", default=None, help="default with --ckpt: the checkpoint's")
    p.add_argument("--version", default=None)
    p.add_argument("--split", required=True, help="a TUNING split (never val)")
    p.add_argument("--splits-file", default=None,
                   help="custom splits {name: [scene names]} from this file (default with --ckpt: the checkpoint's)")
    p.add_argument("--no-predictions", dest="predictions", action="store_false",
                   help="tracking only: no futures written or scored (minade columns are NaN)")
    p.add_argument("--detections", default=None, help="default with --ckpt: the checkpoint's detector file")
    p.add_argument("--detector", default=None, help="name the knob file is saved under (default: the checkpoint's)")
    p.add_argument("--grid", default=None, help="JSON {param: [values]} (or a list of them: the union) replacing "
                                                "the default grid; @FILE reads it from a JSON or YAML file")
    p.add_argument("--preset", default="legacy", help="the Kalman preset (conf/eval/kalman/) the grid starts from")
    p.add_argument("--cache", default=None)
    p.add_argument("--out", default=None, help="write every point's metrics here (JSON)")
    args = p.parse_args(argv)
    if "val" in args.split.lower():
        print(f"refusing to tune on {args.split!r}: use a tuning split (e.g. synth_tune)", file=sys.stderr)
        return 2

    import torch

    from streammotp.data.store import load_frames
    from streammotp.config_types import build
    from streammotp.tracking.config import EvalConfig
    from streammotp.tracking.evaluate import evaluate_tracker, make_model_tracker
    from streammotp.tracking.kalman import kalman_preset

    torch.set_num_threads(1)
    model = saved = None
    if args.ckpt:
        from streammotp.evaluate import load_checkpoint_model

        model, saved = load_checkpoint_model(Path(args.ckpt))
        data = dict(saved["config"]["data"])
        detections = args.detections or saved["config"]["detector"]["path"]
        detector = args.detector or saved["config"]["detector"].get("name") or Path(detections).stem
        grid, base = MODEL_GRID, {k: v for k, v in saved["config"]["eval"].items() if k != "knobs"}
    else:
        if not (args.dataroot and args.detections):
            p.error("the Kalman baseline needs --dataroot and --detections")
        data = {"dataroot": args.dataroot, "version": args.version or "v1.0-trainval"}
        detections, grid = args.detections, KALMAN_GRID
        base = kalman_preset(args.preset)
    if args.dataroot:
        data["dataroot"] = args.dataroot
    if args.version:
        data["version"] = args.version
    if args.splits_file:
        data["splits_file"] = args.splits_file
    data.update(train_split=args.split, val_split=args.split, tune_split=None)
    points = grid_points(load_grid(args.grid) if args.grid else grid)
    keys = list(dict.fromkeys(k for pt in points for k in pt))
    store = load_frames(data, detections, cache_dir=args.cache, splits=[args.split])
    if model is None:
        rows = run_kalman_grid(store, args.split, base, points, args.predictions)
    else:
        rows = []
        for point in points:
            t0 = time.perf_counter()
            with tempfile.TemporaryDirectory() as tmp:
                cfg = build(EvalConfig, {**model_point(base, point), "split": args.split, "export_devkit": False,
                                         "predictions": args.predictions, "figures": {"frames_per_scene": 0}}, "eval")
                m, _ = evaluate_tracker(make_model_tracker(model, store, cfg), store, args.split, cfg, tmp)
            rows.append({**point, **{k: m.get(k, float("nan")) for k in COLUMNS}, "s": time.perf_counter() - t0})
            print(json.dumps(rows[-1]), flush=True)
    order = sorted(range(len(rows)), key=lambda i: -rows[i]["amota"])
    rows = [rows[i] for i in order]
    print("\n" + _table(rows, keys))
    best_point = points[order[0]]
    if model is None:
        best = point_config(base, best_point)
        changed = sorted({"match_distance" if k == "match_scale" else k.partition(".")[0] for k in best_point})
        print(f"\nbest on {args.split} (record it as a preset, conf/eval/kalman/<name>.yaml, on top of "
              f"{args.preset}):\n" + "\n".join(f"{k}: {json.dumps(best[k], separators=(', ', ': '))}" for k in changed))
    else:
        from streammotp.tracking.knobs import knobs_path, save_knobs

        e = model_point(base, best_point)
        best = {k: e[k] for k in (*best_point, *(["gate_m"] if "gate_scale" in best_point else []))
                if k != "gate_scale"}
        path = save_knobs(knobs_path(Path(args.ckpt).parent, detector), best,
                          {"split": args.split, "detections": str(detections),
                           "detections_sha256": store.index.get("detections_sha256"), "amota": rows[0]["amota"],
                           "grid": grid})
        print(f"\nbest on {args.split}: " + " ".join(f"eval.{k}={json.dumps(v, separators=(',', ':'))}"
                                                    for k, v in best.items()) + f"\nsaved to {path}")
    if args.out:
        Path(args.out).write_text(json.dumps({"split": args.split, "detections": str(detections), "rows": rows,
                                              "best": best}, indent=1))
    return 0


if __name__ == "__main__":
    sys.exit(main())
