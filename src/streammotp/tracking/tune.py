"""Tune the Kalman baseline's few parameters on *training* scenes (never val), by AMOTA.

    python -m streammotp.tracking.tune --dataroot D --version V --split synth_train \
        --detections D/detections/centerpoint.json [--grid '{"max_age": [1, 2, 3]}'] [--out tune.json]

Grid search over the product of the grid's lists (defaults below); each point runs the baseline
through the same loop and metrics as ``motp-eval baseline=kalman``. Prints a table best first and
the winning values as ``eval.kalman.*`` overrides; record them in conf/eval/default.yaml.
"""

from __future__ import annotations

import argparse
import itertools
import json
import sys
import tempfile
import time
from pathlib import Path

import yaml

DEFAULT_GRID = {
    "match_scale": [0.75, 1.0, 1.5],
    "max_age": [1, 2, 4],
    "min_hits": [1, 2],
    "birth_score": [0.0, 0.2],
}
CONF = Path(__file__).resolve().parents[3] / "conf" / "eval" / "default.yaml"


def point_config(base: dict, point: dict) -> dict:
    """The ``eval.kalman`` mapping of one grid point (``match_scale`` scales every class gate)."""
    k = json.loads(json.dumps(base))
    for key, value in point.items():
        if key == "match_scale":
            k["match_distance"] = {c: round(float(v) * float(value), 3) for c, v in base["match_distance"].items()}
        elif key in k:
            k[key] = value
        else:
            raise ValueError(f"grid key {key!r} is not an eval.kalman field (known: {sorted(k)} + match_scale)")
    return k


def main(argv: list[str] | None = None) -> int:
    p = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    p.add_argument("--dataroot", required=True)
    p.add_argument("--version", default="v1.0-trainval")
    p.add_argument("--split", required=True, help="a TRAINING split (the baseline is never tuned on val)")
    p.add_argument("--detections", required=True)
    p.add_argument("--grid", default=None, help="JSON {param: [values]} replacing the default grid")
    p.add_argument("--cache", default=None)
    p.add_argument("--out", default=None, help="write every point's metrics here (JSON)")
    args = p.parse_args(argv)
    if "val" in args.split.lower():
        print(f"refusing to tune on {args.split!r}: use a training split", file=sys.stderr)
        return 2

    from streammotp.data.store import load_frames
    from streammotp.tracking.evaluate import EvalConfig, evaluate_baseline

    grid = json.loads(args.grid) if args.grid else DEFAULT_GRID
    base = yaml.safe_load(CONF.read_text())["kalman"]
    store = load_frames({"dataroot": args.dataroot, "version": args.version, "train_split": args.split,
                         "val_split": args.split}, args.detections, cache_dir=args.cache, splits=[args.split])
    keys = list(grid)
    rows = []
    for values in itertools.product(*(grid[k] for k in keys)):
        point = dict(zip(keys, values))
        t0 = time.perf_counter()
        with tempfile.TemporaryDirectory() as tmp:
            m = evaluate_baseline(store, args.split, EvalConfig(kalman=point_config(base, point), export_devkit=False),
                                  out_dir=tmp)
        rows.append({**point, "amota": m["amota"], "mota": m["mota"], "ids": m["ids"],
                     "minade_k6_3s": m.get("minade_k6_3s", float("nan")), "s": time.perf_counter() - t0})
        print(json.dumps(rows[-1]), flush=True)
    rows.sort(key=lambda r: -r["amota"])
    print("\n" + " ".join(f"{k:>12s}" for k in [*keys, "amota", "mota", "ids"]))
    for r in rows[:10]:
        print(" ".join(f"{r[k]:>12.4g}" if isinstance(r[k], float) else f"{r[k]!s:>12s}"
                       for k in [*keys, "amota", "mota", "ids"]))
    best = point_config(base, {k: rows[0][k] for k in keys})
    print("\nbest on", args.split, ":", " ".join(f"eval.kalman.{k}={json.dumps(best[k], separators=(',', ':'))}"
                                                 for k in ("match_distance", "max_age", "min_hits", "birth_score")))
    if args.out:
        Path(args.out).write_text(json.dumps({"split": args.split, "detections": args.detections, "rows": rows,
                                              "best": best}, indent=1))
    return 0


if __name__ == "__main__":
    sys.exit(main())
