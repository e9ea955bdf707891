"""``motp-viz``: bird's-eye-view pictures of a scene's tracks and predicted futures.

From files::

    motp-viz --dataroot D --version v1.0-trainval --results tracking_results.json \
             --predictions predictions.json --scene scene-0103 --frames 0,10,20 --out figs/ [--gif]

From a run (an eval run; or a training run: its latest finished eval run, else its own
``submissions/val`` files)::

    motp-viz --run RUN_ID --frames all --gif --out figs/

Each frame is written as PNG (300 dpi), PDF and SVG, one paper column wide (``--width two``: two
columns). The dataroot and version of a run are read from its params (``data.dataroot``,
``data.version``) unless given.
"""

from __future__ import annotations

import argparse
import sys
from pathlib import Path

from streammotp.cli_errors import InputError, add_debug_flag, report
from streammotp.engine.mlflow_store import add_store_arguments, existing_store
from streammotp.viz.bev import FORMATS, PAPER_WIDTHS_IN, BevStyle, paper_width, parse_formats
from streammotp.viz.inputs import VizInputError

TRACKING_FILE = "tracking_results.json"
PREDICTION_FILE = "predictions.json"


def build_parser() -> argparse.ArgumentParser:
    p = argparse.ArgumentParser(prog="motp-viz", description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    files = p.add_argument_group("input files", "with --run, those left out but --detections come from the run")
    files.add_argument("--dataroot", help="nuScenes-format dataroot (GT)")
    files.add_argument("--version", help="table folder, e.g. v1.0-trainval, v1.0-mini")
    files.add_argument("--results", help="tracking submission JSON (tracking_results.json)")
    files.add_argument("--predictions", help="prediction file JSON (predictions.json), optional")
    files.add_argument("--detections", help="detection submission JSON drawn as crosses, optional")
    run = p.add_argument_group("from a run")
    run.add_argument("--run", help="MLflow run id: take the files from its artifacts, dataroot and version from its "
                                   "params")
    add_store_arguments(run, " for --run")
    drawing = p.add_argument_group("drawing")
    drawing.add_argument("--scene", help="scene name (default: the first scene the results cover)")
    drawing.add_argument("--frames", help="'0,5,10', '0:40:4' or 'all' (default: first, middle, last)")
    drawing.add_argument("--gif", action="store_true", help="also write an animated GIF over the chosen frames")
    drawing.add_argument("--out", default="figures", help="output folder (default: ./figures)")
    drawing.add_argument("--view", type=float, default=BevStyle.view_m,
                         help="half-width of the view around ego, metres")
    drawing.add_argument("--history", type=int, default=BevStyle.history_frames, help="past keyframes drawn per track")
    drawing.add_argument("--no-gt-boxes", action="store_true", help="do not draw GT boxes")
    drawing.add_argument("--dpi", type=int, default=BevStyle.dpi, help="of the PNG and GIF (default: 300)")
    drawing.add_argument("--width", default="one", help="figure width: one (column, %.2f in), two (columns, %.2f in) "
                         "or inches" % (PAPER_WIDTHS_IN["one"], PAPER_WIDTHS_IN["two"]))
    drawing.add_argument("--formats", default=",".join(FORMATS),
                         help=f"file types per frame (default: {','.join(FORMATS)})")
    add_debug_flag(p)
    return p


def _artifact_names(client, run_id: str) -> dict[str, str]:
    """File name -> artifact path of a run's files (the first found of each name)."""
    names: dict[str, str] = {}
    stack = [""]
    while stack:
        for item in client.list_artifacts(run_id, stack.pop() or None):
            if item.is_dir:
                stack.append(item.path)
            else:
                names.setdefault(Path(item.path).name, item.path)
    return names


def files_of_run(args: argparse.Namespace) -> None:
    """Fill results/predictions/dataroot/version from an MLflow run's artifacts and params. A training run
    stands for its latest finished eval run (one still running has no complete files), else for its own
    validation submissions (``submissions/val``)."""
    from streammotp.engine.mlflow_store import TAG_KIND, NoStore, connect

    try:
        store = existing_store(args.root, args.tracking_uri)
    except NoStore as err:
        raise VizInputError(f"--run {args.run}: {err}") from None
    from mlflow.exceptions import MlflowException

    client = connect(store)
    try:
        run = client.get_run(args.run)
    except MlflowException as err:
        raise VizInputError(f"--run {args.run}: no such run in {store.tracking_uri} ({err.message})") from None
    training = run.data.tags.get(TAG_KIND) == "train"
    if training:
        evals = client.search_runs([run.info.experiment_id],
                                   filter_string=f"tags.`streammotp.train_run_id` = '{args.run}' "
                                                 "and attributes.status = 'FINISHED'",
                                   order_by=["attributes.end_time DESC"], max_results=1)
        run = evals[0] if evals else run
    names = _artifact_names(client, run.info.run_id)
    if TRACKING_FILE not in names and training and run.info.run_id == args.run:
        raise VizInputError(f"run {args.run} is a training run with no finished eval run and no {TRACKING_FILE} "
                            f"in its submissions; run `motp-eval ckpt={args.run}`")
    if TRACKING_FILE not in names:
        raise VizInputError(f"run {run.info.run_id} has no {TRACKING_FILE} artifact (artifacts: {sorted(names)})")
    dest = Path(args.out) / f".run-{run.info.run_id}"
    dest.mkdir(parents=True, exist_ok=True)
    args.results = client.download_artifacts(run.info.run_id, names[TRACKING_FILE], str(dest))
    if args.predictions is None and PREDICTION_FILE in names:
        args.predictions = client.download_artifacts(run.info.run_id, names[PREDICTION_FILE], str(dest))
    params = run.data.params
    args.dataroot = args.dataroot or params.get("data.dataroot")
    args.version = args.version or params.get("data.version")


def main(argv: list[str] | None = None) -> int:
    args = build_parser().parse_args(argv)
    try:
        style = BevStyle(view_m=args.view, history_frames=args.history, show_gt_boxes=not args.no_gt_boxes, dpi=args.dpi,
                         width_in=paper_width(args.width))
        formats = parse_formats(args.formats)
        for flag in ("results", "predictions", "detections"):
            if getattr(args, flag) and not Path(getattr(args, flag)).is_file():
                raise VizInputError(f"--{flag} {getattr(args, flag)}: no such file")
        if args.run:
            files_of_run(args)
        missing = [f"--{k}" for k in ("dataroot", "version", "results") if not getattr(args, k)]
        if missing:
            raise VizInputError(f"missing {', '.join(missing)} (or give --run RUN_ID)")
        from streammotp.viz.scene_figures import render_scene

        paths = render_scene(args.dataroot, args.version, args.results, args.out, predictions=args.predictions,
                             detections=args.detections, scene=args.scene, frames=args.frames, gif=args.gif, style=style,
                             formats=formats)
    except (InputError, ValueError) as err:
        return report("motp-viz", err)
    for p in paths:
        print(p)
    return 0


if __name__ == "__main__":
    sys.exit(main())
