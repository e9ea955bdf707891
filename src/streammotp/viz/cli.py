"""``motp-viz``: bird's-eye-view pictures of a scene's tracks and predicted futures.

From files::

    motp-viz --dataroot D --version v1.0-trainval --results tracking_results.json \
             --predictions predictions.json --scene scene-0103 --frames 0,10,20 --out figs/ [--gif]

From a run (an eval run, or a training run: its latest eval run)::

    motp-viz --run RUN_ID --frames all --gif --out figs/

The dataroot and version of a run are read from its params (``data.dataroot``, ``data.version``)
unless given.
"""

from __future__ import annotations

import argparse
import os
import sys
from pathlib import Path

from streammotp.cli_errors import InputError, add_debug_flag, report
from streammotp.viz.bev import BevStyle
from streammotp.viz.inputs import VizInputError

TRACKING_FILE = "tracking_results.json"
PREDICTION_FILE = "predictions.json"


def build_parser() -> argparse.ArgumentParser:
    p = argparse.ArgumentParser(prog="motp-viz", description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    p.add_argument("--dataroot", help="nuScenes-format dataroot (GT)")
    p.add_argument("--version", help="table folder, e.g. v1.0-trainval, v1.0-mini")
    p.add_argument("--results", help="tracking submission JSON (tracking_results.json)")
    p.add_argument("--predictions", help="prediction file JSON (predictions.json), optional")
    p.add_argument("--detections", help="detection submission JSON drawn as crosses, optional")
    p.add_argument("--run", help="MLflow run id: take the files from its artifacts")
    p.add_argument("--tracking-uri", help="MLflow URI for --run (default: MLFLOW_TRACKING_URI, else <root>/mlflow.db)")
    p.add_argument("--root", default=os.environ.get("STREAMMOTP_HOME", "."), help="project folder of the embedded store")
    p.add_argument("--scene", help="scene name (default: the first scene the results cover)")
    p.add_argument("--frames", help="'0,5,10', '0:40:4' or 'all' (default: first, middle, last)")
    p.add_argument("--gif", action="store_true", help="also write an animated GIF over the chosen frames")
    p.add_argument("--out", default="figures", help="output folder (default: ./figures)")
    p.add_argument("--view", type=float, default=BevStyle.view_m, help="half-width of the view around ego, metres")
    p.add_argument("--history", type=int, default=BevStyle.history_frames, help="past keyframes drawn per track")
    p.add_argument("--no-gt-boxes", action="store_true", help="do not draw GT boxes")
    p.add_argument("--dpi", type=int, default=BevStyle.dpi)
    add_debug_flag(p)
    return p


def files_of_run(args: argparse.Namespace) -> None:
    """Fill results/predictions/dataroot/version from an MLflow run's artifacts and params."""
    from streammotp.engine.mlflow_store import TAG_KIND, connect, resolve_store

    store = resolve_store(args.root, args.tracking_uri)
    if store.db_path is not None and not store.db_path.exists():
        raise VizInputError(f"--run {args.run}: no MLflow store at {store.db_path} (run from the project folder, "
                            f"or give --root or --tracking-uri)")
    from mlflow.exceptions import MlflowException

    client = connect(store)
    try:
        run = client.get_run(args.run)
    except MlflowException as err:
        raise VizInputError(f"--run {args.run}: no such run in {store.tracking_uri} ({err.message})") from None
    if run.data.tags.get(TAG_KIND) == "train":
        evals = client.search_runs([run.info.experiment_id],
                                   filter_string=f"tags.`streammotp.train_run_id` = '{args.run}'",
                                   order_by=["attributes.start_time DESC"], max_results=1)
        if not evals:
            raise VizInputError(f"run {args.run} is a training run with no eval run; run `motp-eval ckpt={args.run}`")
        run = evals[0]
    names = {}
    stack = [""]
    while stack:
        for item in client.list_artifacts(run.info.run_id, stack.pop() or None):
            if item.is_dir:
                stack.append(item.path)
            else:
                names.setdefault(Path(item.path).name, item.path)
    if TRACKING_FILE not in names:
        raise VizInputError(f"run {run.info.run_id} has no {TRACKING_FILE} artifact (artifacts: {sorted(names)})")
    from mlflow.artifacts import download_artifacts

    dest = Path(args.out) / f".run-{run.info.run_id}"
    dest.mkdir(parents=True, exist_ok=True)
    args.results = download_artifacts(run_id=run.info.run_id, artifact_path=names[TRACKING_FILE], dst_path=str(dest))
    if args.predictions is None and PREDICTION_FILE in names:
        args.predictions = download_artifacts(run_id=run.info.run_id, artifact_path=names[PREDICTION_FILE],
                                              dst_path=str(dest))
    params = run.data.params
    args.dataroot = args.dataroot or params.get("data.dataroot")
    args.version = args.version or params.get("data.version")


def main(argv: list[str] | None = None) -> int:
    args = build_parser().parse_args(argv)
    try:
        for flag in ("results", "predictions", "detections"):
            if getattr(args, flag) and not Path(getattr(args, flag)).is_file():
                raise VizInputError(f"--{flag} {getattr(args, flag)}: no such file")
        if args.run:
            files_of_run(args)
        missing = [f"--{k}" for k in ("dataroot", "version", "results") if not getattr(args, k)]
        if missing:
            raise VizInputError(f"missing {', '.join(missing)} (or give --run RUN_ID)")
        from streammotp.viz.scene_figures import render_scene

        style = BevStyle(view_m=args.view, history_frames=args.history, show_gt_boxes=not args.no_gt_boxes, dpi=args.dpi)
        paths = render_scene(args.dataroot, args.version, args.results, args.out, predictions=args.predictions,
                             detections=args.detections, scene=args.scene, frames=args.frames, gif=args.gif, style=style)
    except (InputError, ValueError) as err:
        return report("motp-viz", err)
    for p in paths:
        print(p)
    return 0


if __name__ == "__main__":
    sys.exit(main())
