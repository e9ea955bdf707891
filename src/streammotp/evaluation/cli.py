"""``motp-score``: score a nuScenes tracking submission (and a prediction file) against a dataroot.

Same inputs as the devkit's tracking evaluation; prints a table, or with ``--json`` one JSON line
(NaN written as null). Imports numpy only (no torch, MLflow or Hydra), so it starts fast.
"""

from __future__ import annotations

import argparse
import json
import math
import sys

from streammotp.cli_errors import InputError, add_debug_flag, report
from streammotp.nusc.classes import CLASS_SETS, TRACKING_CLASSES


def _parse_classes(text: str) -> tuple[str, ...]:
    if text in CLASS_SETS:
        return CLASS_SETS[text]
    names = tuple(c.strip() for c in text.split(",") if c.strip())
    bad = [c for c in names if c not in TRACKING_CLASSES]
    if bad or not names:
        raise argparse.ArgumentTypeError(f"unknown class(es) {bad}; use 'all', 'vehicle' or names from {TRACKING_CLASSES}")
    return names


def _parse_tp_recall(text: str) -> float:
    from streammotp.evaluation.prediction import check_tp_recall

    try:
        value = float(text)
    except ValueError:
        raise argparse.ArgumentTypeError(f"not a number: {text!r}") from None
    try:
        return check_tp_recall(value, "value")
    except ValueError as e:
        raise argparse.ArgumentTypeError(str(e)) from None


def build_parser() -> argparse.ArgumentParser:
    p = argparse.ArgumentParser(prog="motp-score", description=__doc__.splitlines()[0])
    p.add_argument("--dataroot", required=True, help="nuScenes-format dataroot (real or synthetic)")
    p.add_argument("--version", required=True, help="table folder, e.g. v1.0-trainval, v1.0-mini")
    p.add_argument("--split", required=True, help="predefined split (val, mini_val, ...) or a name in <version>/splits.json "
                                                  "(or in --splits-file)")
    p.add_argument("--splits-file", default=None,
                   help="custom splits {name: [scene names]} from this file instead of <dataroot>/<version>/splits.json")
    p.add_argument("--results", required=True, help="tracking submission JSON (nuScenes tracking format)")
    p.add_argument("--predictions", help="prediction file JSON (docs/design.md, 'File formats')")
    p.add_argument("--tp-recall", type=_parse_tp_recall, default=None,
                   help="prediction metrics only on detections above the score threshold reaching this recall (paper: 0.6)")
    p.add_argument("--classes", type=_parse_classes, default=TRACKING_CLASSES,
                   help="classes of the prediction metrics: 'all' (default), 'vehicle' (paper Setting 2) or a comma list")
    p.add_argument("--json", action="store_true", help="print one JSON line with the metric keys")
    add_debug_flag(p)
    return p


def _fmt(v: float) -> str:
    if isinstance(v, float) and math.isnan(v):
        return "nan"
    if float(v).is_integer() and abs(v) >= 1:
        return f"{int(v)}"
    return f"{v:.4f}"


def _table(metrics: dict[str, float], scope: dict | None) -> str:
    lines = ["tracking (nuScenes TrackingEval, tracking_nips_2019)"]
    head = ["amota", "amotp", "mota", "motar", "motp", "recall", "faf", "ids", "frag", "tp", "fp", "fn", "mt", "ml"]
    lines.append("  " + "  ".join(f"{k:>8}" for k in head))
    lines.append("  " + "  ".join(f"{_fmt(metrics[k]):>8}" for k in head))
    lines.append("  per-class AMOTA: " + "  ".join(f"{c}={_fmt(metrics[f'amota_{c}'])}" for c in sorted(TRACKING_CLASSES)))
    pred_keys = [k for k in metrics if k.startswith(("minade", "minfde", "mr_", "mrfde", "tc_", "mode_", "pred_"))]
    if pred_keys:
        recall = "none" if scope["tp_recall"] is None else scope["tp_recall"]
        lines.append(f"prediction (classes: {scope['pred_classes']}, tp_recall: {recall})")
        for k in pred_keys:
            lines.append(f"  {k:<24} {_fmt(metrics[k])}")
    return "\n".join(lines)


def main(argv: list[str] | None = None) -> int:
    args = build_parser().parse_args(argv)
    from streammotp.evaluation.api import prediction_scope, score

    try:
        metrics = score(args.dataroot, args.version, args.split, args.results, args.predictions,
                        tp_recall=args.tp_recall, classes=args.classes, splits_file=args.splits_file)
    except (InputError, ValueError) as err:
        return report("motp-score", err)
    scope = prediction_scope(args.classes, args.tp_recall) if args.predictions else None
    if args.json:
        clean = {k: (None if isinstance(v, float) and math.isnan(v) else v) for k, v in metrics.items()}
        print(json.dumps({**clean, **(scope or {})}, allow_nan=False))
    else:
        print(_table(metrics, scope))
    return 0


if __name__ == "__main__":
    sys.exit(main())
