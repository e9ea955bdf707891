"""``motp-runs``: query the MLflow history, as lists, paper-style tables, or the best run.

Examples::

    motp-runs                                   # recent runs with their status
    motp-runs --filter "params.detector = 'centerpoint' and metrics.amota > 0.5"
    motp-runs --sweep ablation                  # that sweep's table, mean +- std over seeds
    motp-runs --group-by model.memory_len,data.slice_len --format markdown
    motp-runs --best minade_k6_3s --sweep slice_memory
    motp-runs --kind eval --where dataset=synth --where detector=gt --best amota

Runs show what they computed on (method, dataset, split, setting, detector, and the class set and
tp_recall of their prediction metrics). ``--best`` and ``--group-by`` refuse runs that were scored on
different things (experiments/selection.py) unless ``--where`` narrows them or ``--all`` is given.
"""

from __future__ import annotations

import argparse
import json
import sys
import time
from pathlib import Path

from streammotp.engine.mlflow_store import add_store_arguments, existing_store
from streammotp.experiments import history, selection, tables, tags

LIST_METRICS = ("amota", "mota", "minade_k6_3s", "minade_k6_6s", "loss")
LIST_IDENTITY = ("method", "dataset", "split", "setting", "detector", "classes", "tp_recall")


def build_parser() -> argparse.ArgumentParser:
    p = argparse.ArgumentParser(prog="motp-runs", description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    add_store_arguments(p)
    p.add_argument("--experiment", action="append", help="experiment name (repeatable; default: all)")
    p.add_argument("--filter", default="", help="MLflow filter string, e.g. \"params.seed = '0' and metrics.amota > 0.5\" "
                                                "(params as first logged; --where sees a resume's edits)")
    p.add_argument("--where", action="append", metavar="KEY=VALUE",
                   help="only runs whose KEY reads VALUE (repeatable): method, dataset, split, setting, detector, "
                        "classes, tp_recall, or any param or tag")
    p.add_argument("--all", action="store_true",
                   help="with --best / --group-by: compare runs of different datasets, splits, settings or detectors")
    p.add_argument("--sweep", help="the table of the named sweep (its latest parent run unless --sweep-run)")
    p.add_argument("--sweep-run", help="a sweep parent run id (with --sweep: which of its runs)")
    p.add_argument("--scale", help="with --sweep: the latest sweep run at this scale (small, paper)")
    p.add_argument("--kind", help="only runs whose tag streammotp.kind is this (train, eval, cell, sweep)")
    p.add_argument("--group-by", help="comma-separated config keys forming the rows (params, then tags)")
    p.add_argument("--metrics", help="comma-separated metric keys (default: the paper's columns present)")
    p.add_argument("--horizon", type=float, help="horizon (s) of the default prediction columns")
    p.add_argument("--best", metavar="METRIC", help="name the best finished run by METRIC and its checkpoint")
    direction = p.add_mutually_exclusive_group()
    direction.add_argument("--max", action="store_true", help="with --best: higher is better")
    direction.add_argument("--min", action="store_true", help="with --best: lower is better")
    p.add_argument("--format", choices=("text", "markdown", "csv", "json"), default="text")
    p.add_argument("--digits", type=int, default=3)
    p.add_argument("--status", help="only runs with this effective status (finished, failed, killed, dead, running)")
    p.add_argument("--max-results", type=int, default=5000)
    p.add_argument("--stale-after", type=float, default=history.DEFAULT_STALE_AFTER_S,
                   help="seconds without heartbeat after which a RUNNING run is shown as dead")
    return p


def connect(args: argparse.Namespace):
    """The client of an existing store; NoStore (a ValueError) where there is none."""
    from streammotp.engine.mlflow_store import connect as engine_connect

    return engine_connect(existing_store(args.root, args.tracking_uri))


def _and(*parts: str) -> str:
    return " and ".join(p for p in parts if p)


def find_sweep_run(client, name: str, *, scale: str | None = None, run_id: str | None = None,
                   experiments=None) -> history.RunRecord:
    """The sweep's parent run: ``run_id`` if given, else the latest one named ``name`` (at ``scale``)."""
    if run_id:
        runs = history.search(client, experiments=experiments, filter_string=f"attributes.run_id = '{run_id}'")
        if not runs:
            raise ValueError(f"no run with id {run_id!r}")
        return runs[0]
    flt = _and(f"tags.`{tags.TAG_KIND}` = '{tags.KIND_SWEEP}'", f"tags.`{tags.TAG_SWEEP}` = '{name}'",
               f"tags.`{tags.SWEEP_SCALE}` = '{scale}'" if scale else "")
    runs = history.search(client, experiments=experiments, filter_string=flt, order_by=["attributes.start_time DESC"])
    if not runs:
        raise ValueError(f"no sweep named {name!r}" + (f" at scale {scale!r}" if scale else "") +
                         " in this MLflow store; run it with `make sweep SWEEP=" + name + "`")
    return runs[0]


def sweep_cells(client, sweep_run: history.RunRecord, *, extra_filter: str = "", experiments=None) -> list[history.RunRecord]:
    flt = _and(f"tags.`{tags.PARENT}` = '{sweep_run.run_id}'", f"tags.`{tags.TAG_KIND}` = '{tags.KIND_CELL}'", extra_filter)
    return history.search(client, experiments=experiments, filter_string=flt)


def sweep_table(client, sweep_run: history.RunRecord, *, metrics: list[str] | None = None, extra_filter: str = "",
                experiments=None) -> tables.Table:
    """The paper-style table of one sweep: rows and columns as its file declared them."""
    rows = json.loads(sweep_run.tags.get(tags.SWEEP_ROWS, "[]"))
    cols = metrics or json.loads(sweep_run.tags.get(tags.SWEEP_METRICS, "[]"))
    cells = sweep_cells(client, sweep_run, extra_filter=extra_filter, experiments=experiments)
    grid = json.loads(sweep_run.tags.get(tags.SWEEP_GRID, "{}"))
    order = [tuple(r) for r in grid.get("row_order", [])]
    title = f"sweep {sweep_run.tags.get(tags.TAG_SWEEP)} ({sweep_run.tags.get(tags.SWEEP_SCALE, '?')} scale, run {sweep_run.run_id})"
    if grid.get("table"):
        title += f": {grid['table']}"
    return tables.group(cells, rows, cols or tables.default_metrics(cells), row_order=order, title=title,
                        scope=selection.scope_line(cells))


def _fmt_time(t: float | None) -> str:
    return time.strftime("%Y-%m-%d %H:%M", time.localtime(t)) if t else "-"


def _clip(text: str, fmt: str, width: int) -> str:
    return text[:width - 3] + "..." if fmt == "text" and len(text) > width else text


def render_list(runs: list[history.RunRecord], metrics: list[str], fmt: str, digits: int) -> str:
    """One line per run: what it is, what it computed on, the settings a resume edited, its metrics."""
    header = ["run_id", "experiment", "kind", "name", "status", "started", *LIST_IDENTITY, "sweep", "resumed_with",
              *metrics]
    body = []
    for r in runs:
        vals = []
        for m in metrics:
            v = r.metrics.get(m)
            vals.append("-" if v is None else (f"{v:.{digits}f}" if r.is_result else f"({v:.{digits}f})"))
        edits = " ".join(f"{k}={now}" for k, (_, now) in sorted(r.changed.items())) or "-"
        body.append([r.run_id, r.experiment, r.tags.get(tags.TAG_KIND, "-"), _clip(r.name or "-", fmt, 72), r.status,
                     _fmt_time(r.start_time), *(r.value(k) or "-" for k in LIST_IDENTITY),
                     r.tags.get(tags.TAG_SWEEP, "-"), _clip(edits, fmt, 32), *vals])
    if fmt == "csv":
        import csv
        import io

        buf = io.StringIO()
        w = csv.writer(buf)
        w.writerow(header)
        fixed = len(header) - len(metrics)
        for r, row in zip(runs, body):
            w.writerow([*row[:fixed], *(r.metrics.get(m, "") for m in metrics)])
        return buf.getvalue()
    if fmt == "markdown":
        lines = ["| " + " | ".join(header) + " |", "|" + "---|" * len(header)]
        lines += ["| " + " | ".join(row) + " |" for row in body]
        return "\n".join(lines) + "\n"
    widths = [max(len(x[i]) for x in [header, *body]) for i in range(len(header))]
    lines = ["  ".join(c.ljust(w) for c, w in zip(row, widths)).rstrip() for row in [header, *body]]
    note = "\n(values in parentheses belong to runs that did not finish: not results)\n" if any(
        not r.is_result and any(m in r.metrics for m in metrics) for r in runs) else "\n"
    return "\n".join(lines) + note


def checkpoint_of(client, run: history.RunRecord, root: str | Path) -> tuple[str | None, str | None]:
    """(training run id, checkpoint path) behind a run: itself if it trained, else the run it evaluated;
    a recorded path relative to the project ``root`` is given under it."""
    from streammotp.engine.rootpath import from_root

    train_id = run.run_id if run.tags.get(tags.TAG_KIND) == "train" else run.tags.get(tags.TAG_TRAIN_RUN)
    ckpt = run.tags.get(tags.TAG_CHECKPOINT)
    if train_id and train_id != run.run_id:
        try:
            ckpt = client.get_run(train_id).data.tags.get(tags.TAG_CHECKPOINT, ckpt)
        except Exception:  # noqa: BLE001 - the training run may live in another store
            pass
    if not ckpt:
        return train_id, ckpt
    path = from_root(ckpt, root)
    if path.is_dir():
        for name in ("best.pt", "last.pt"):
            if (path / name).exists():
                return train_id, str(path / name)
    return train_id, str(path)


def candidates(runs: list[history.RunRecord], metric: str) -> list[history.RunRecord]:
    """The runs ``--best`` ranks: finished, with a value (not NaN) of ``metric``."""
    return [r for r in runs if r.is_result and metric in r.metrics and r.metrics[metric] == r.metrics[metric]]


def best_run(runs: list[history.RunRecord], metric: str, higher_is_better: bool) -> history.RunRecord | None:
    """The finished run with the best value of ``metric`` (failed/killed/dead runs never qualify)."""
    ranked = candidates(runs, metric)
    if not ranked:
        return None
    return (max if higher_is_better else min)(ranked, key=lambda r: r.metrics[metric])


def main(argv: list[str] | None = None) -> int:
    args = build_parser().parse_args(argv)
    try:
        return _run(args)
    except ValueError as err:
        print(f"motp-runs: {err}", file=sys.stderr)
        return 2


def _run(args: argparse.Namespace) -> int:
    from streammotp.engine.mlflow_store import TrackingUnreachable

    try:
        client = connect(args)
    except TrackingUnreachable as err:
        print(f"motp-runs: {err}", file=sys.stderr)
        return 2
    metrics = [m.strip() for m in args.metrics.split(",") if m.strip()] if args.metrics else None
    conditions = selection.parse_where(args.where)
    extra = _and(args.filter, f"tags.`{tags.TAG_KIND}` = '{args.kind}'" if args.kind else "")

    if args.sweep or args.sweep_run:
        sweep_run = find_sweep_run(client, args.sweep or "", scale=args.scale, run_id=args.sweep_run,
                                   experiments=args.experiment)
        cells = _narrow(sweep_cells(client, sweep_run, extra_filter=args.filter, experiments=args.experiment),
                        conditions, metrics, args)
        if args.best:
            return _print_best(client, cells, args)
        table = sweep_table(client, sweep_run, metrics=metrics, extra_filter=args.filter, experiments=args.experiment)
        if conditions:
            table = tables.group(cells, table.group_by, table.metrics, row_order=[r.key for r in table.rows],
                                 title=table.title, scope=selection.scope_line(cells))
        return _print_table(table, args)

    try:
        runs = history.search(client, experiments=args.experiment, filter_string=extra, max_results=args.max_results,
                              stale_after_s=args.stale_after)
    except Exception as err:  # noqa: BLE001 - MLflow reports a bad filter string as a generic exception
        if type(err).__name__ == "MlflowException":
            raise ValueError(f"MLflow rejected the query (--filter {args.filter!r}): {err}") from None
        raise
    if args.status:
        runs = [r for r in runs if r.status == args.status]
    runs = _narrow(runs, conditions, metrics, args)
    if args.best:
        return _print_best(client, runs, args)
    if args.group_by:
        keys = [k.strip() for k in args.group_by.split(",") if k.strip()]
        runs = [r for r in runs if r.tags.get(tags.TAG_KIND) != tags.KIND_SWEEP]
        selection.check_keys(keys, selection.known_keys(runs), "--group-by")
        table = tables.group(runs, keys, metrics or tables.default_metrics(runs, horizon=args.horizon),
                             scope=selection.scope_line(runs))
        if not args.all:
            for row in table.rows:
                label = ", ".join(f"{k}={v}" for k, v in zip(keys, row.key))
                selection.check_one_combination(row.runs, selection.AVERAGED, f"--group-by row {label}")
        return _print_table(table, args)
    if args.format == "json":
        print(json.dumps([r.__dict__ for r in runs], indent=1, default=str))
        return 0
    cols = metrics or [m for m in LIST_METRICS if any(m in r.metrics for r in runs)]
    print(render_list(runs, cols, args.format, args.digits), end="")
    return 0


def _narrow(runs: list[history.RunRecord], conditions, metrics: list[str] | None,
            args: argparse.Namespace) -> list[history.RunRecord]:
    """``runs`` kept by ``--where``, after refusing keys and metrics no run has."""
    selection.check_keys([k for k, _ in conditions], selection.known_keys(runs), "--where")
    known = selection.known_metrics(runs)
    selection.check_keys(metrics or [], known, "--metrics")
    if args.best:
        selection.check_keys([args.best], known, "--best")
    return selection.where(runs, conditions)


def _print_table(table: tables.Table, args: argparse.Namespace) -> int:
    if args.format == "json":
        runs = [r for row in table.rows for r in row.runs]
        print(json.dumps({"group_by": table.group_by, "metrics": table.metrics, "scope": selection.scope(runs),
                          "rows": [
            {"key": list(r.key), "n": r.n_results, "not_finished": [x.run_id for x in r.not_results],
             "mean": {m: (c.mean if c.n else None) for m, c in r.cells.items()},
             "std": {m: (c.std if c.n > 1 else None) for m, c in r.cells.items()}} for r in table.rows]}, indent=1))
    else:
        print(tables.render(table, args.format, args.digits), end="")
    return 0


def _print_best(client, runs: list[history.RunRecord], args: argparse.Namespace) -> int:
    higher = args.max or (not args.min and not tables.lower_is_better(args.best))
    if not args.all:
        selection.check_one_combination(candidates(runs, args.best), selection.RANKED, f"--best {args.best}")
    best = best_run(runs, args.best, higher)
    if best is None:
        print(f"motp-runs: no finished run has metric {args.best!r}", file=sys.stderr)
        return 1
    train_id, ckpt = checkpoint_of(client, best, args.root)
    info = {"run_id": best.run_id, "name": best.name, "kind": best.tags.get(tags.TAG_KIND), "metric": args.best,
            "value": best.metrics[args.best], "direction": "max" if higher else "min",
            **{k: best.value(k) for k in LIST_IDENTITY}, "train_run_id": train_id, "checkpoint": ckpt}
    if args.format == "json":
        print(json.dumps(info, indent=1))
        return 0
    print(f"best run by {args.best} ({'higher' if higher else 'lower'} is better): {best.run_id} "
          f"({best.name or '-'}, {info['kind'] or '-'}) {args.best} = {best.metrics[args.best]:.{args.digits}f}")
    if selection.scope_line([best]):
        print(f"  on {selection.scope_line([best])}" + (f", method {best.value('method')}" if best.value("method") else ""))
    if train_id:
        print(f"training run: {train_id}")
        print(f"  continue:  motp-train resume={train_id}")
        print(f"  evaluate:  motp-eval ckpt={train_id}")
    if ckpt:
        print(f"checkpoint: {ckpt}" + ("" if Path(ckpt).exists() else "  (not on this machine)"))
    return 0


if __name__ == "__main__":
    sys.exit(main())
