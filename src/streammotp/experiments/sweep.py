"""``make sweep SWEEP=<name> ARGS=...`` = ``python -m streammotp.experiments.sweep <name> [args]``.

Runs one sweep file (``sweeps/<name>.yaml``) as a Hydra multirun of sweep cells
(``streammotp.experiments.cell``), records it in MLflow (one parent run with the name, scale and
grid; one child run per cell), and prints/saves its paper-style table and plot.

Arguments: ``sweep.scale=small|paper`` (default small), ``sweep.seeds=[0,1,2]`` (default: the
scale's), ``sweep.nproc=N`` (DDP processes per cell, via ``streammotp.engine.spawn``), ``sweep.new=true`` (a fresh
sweep run instead of continuing the last one at this scale), ``sweep.dry_run=true`` (print the
command only), ``sweep.stop_timeout_s=300`` (on SIGTERM or Ctrl-C every cell is sent SIGTERM,
checkpoints and exits; the sweep waits this long for them, then kills what is left; a second Ctrl-C
kills them at once); everything else is a Hydra override for every cell, e.g.
``hydra/launcher=parallel``, ``train.epochs=3``.

Re-running a sweep (same file, scale and overrides; seeds and launcher may differ) continues its
parent run: finished cells (same config hash) are skipped, interrupted ones resume from their
checkpoints.
"""

from __future__ import annotations

import json
import os
import signal
import subprocess
import sys
import time
from dataclasses import dataclass, fields
from pathlib import Path

from streammotp.experiments import spec as spec_mod
from streammotp.experiments import tags
from streammotp.experiments.cell import SweepContext
from streammotp.resources import sweeps_dir

PARALLEL_LAUNCHERS = ("parallel", "joblib", "local_jobs", "submitit_local")
CLUSTER_LAUNCHERS = ("slurm", "submitit_slurm")


@dataclass
class SweepOptions:
    """Schema of the sweep command's own ``sweep.*`` arguments (OmegaConf checks names and types)."""

    scale: str = "small"
    seeds: list[int] | None = None
    nproc: int = 1
    new: bool = False
    dry_run: bool = False
    stop_timeout_s: float = 300.0  # after SIGTERM/Ctrl-C: how long the cells may take to checkpoint and exit


@dataclass(kw_only=True)
class SweepArgs(SweepOptions):
    """A parsed command line: the sweep's name, its ``sweep.*`` options and the cells' Hydra overrides."""

    name: str
    overrides: tuple[str, ...] = ()

    @property
    def launcher(self) -> str:
        for o in self.overrides:
            if o.startswith(("hydra/launcher=", "override hydra/launcher=")):
                return o.split("=", 1)[1]
        return "basic"

    def override(self, key: str) -> str | None:
        for o in reversed(self.overrides):
            if o.lstrip("+").split("=", 1)[0] == key:
                return o.split("=", 1)[1]
        return None


def parse_args(argv: list[str]) -> SweepArgs:
    """``<name> [sweep.key=value ...] [cell overrides ...]``; a wrong ``sweep.*`` is one line naming it."""
    from omegaconf import OmegaConf
    from omegaconf.errors import ConfigKeyError, OmegaConfBaseException

    if not argv or argv[0].startswith("-") or "=" in argv[0]:
        known = sorted(p.stem for p in sweeps_dir().glob("*.yaml"))
        raise ValueError(f"usage: python -m streammotp.experiments.sweep <name> [sweep.key=value] [overrides]; "
                         f"sweeps: {known}")
    opts = OmegaConf.structured(SweepOptions)
    rest = []
    for a in argv[1:]:
        if not a.startswith("sweep."):
            rest.append(a)
            continue
        if "=" not in a:
            raise ValueError(f"{a}: expected sweep.key=value")
        try:
            opts = OmegaConf.merge(opts, OmegaConf.from_dotlist([a[len("sweep."):]]))
        except ConfigKeyError:
            known = ", ".join(f"sweep.{f.name}" for f in fields(SweepOptions))
            raise ValueError(f"unknown sweep argument {a.split('=', 1)[0]!r}; known: {known}") from None
        except OmegaConfBaseException as err:
            raise ValueError(f"{a}: {str(err).splitlines()[0]} (e.g. sweep.seeds=[0,1,2], sweep.nproc=2, "
                             f"sweep.new=true)") from None
    if opts.seeds is not None and not opts.seeds:
        raise ValueError("sweep.seeds=[]: no seeds")
    return SweepArgs(name=argv[0], overrides=tuple(rest), **OmegaConf.to_container(opts))


def project_root() -> Path:
    return Path(os.environ.get("STREAMMOTP_HOME") or os.getcwd()).resolve()


def cell_command(spec: spec_mod.SweepSpec, args: SweepArgs, seeds: tuple[int, ...], sweep_dir: Path) -> list[str]:
    scale = spec.scale(args.scale)
    merged = spec_mod.merge_overrides(spec.sweep_overrides(seeds), spec.overrides, scale.overrides, args.overrides,
                                      [f"hydra.sweep.dir={sweep_dir}"])
    return [sys.executable, "-m", "streammotp.experiments.cell", "-m", *merged]


def sweep_key(spec: spec_mod.SweepSpec, args: SweepArgs) -> str:
    """What makes two invocations the same sweep: the file's grid and settings, the scale's and the
    user's overrides. Seeds and how it runs (``hydra.*``, launchers) are not part of it, so a re-run
    with more seeds or another launcher continues the same sweep run; any other change starts a new
    one (so a table never mixes cells of different settings in one row)."""
    import hashlib

    what = {**spec.describe(), "scale": args.scale, "scale_overrides": list(spec.scale(args.scale).overrides),
            "user": [o for o in args.overrides if not spec_mod.override_key(o).startswith("hydra")]}
    what.pop("table", None)
    return hashlib.sha256(json.dumps(what, sort_keys=True).encode()).hexdigest()[:16]


def _find_parent(client, experiment_id: str, name: str, scale: str, key: str):
    runs = client.search_runs([experiment_id], filter_string=(
        f"tags.`{tags.TAG_KIND}` = '{tags.KIND_SWEEP}' and tags.`{tags.TAG_SWEEP}` = '{name}' "
        f"and tags.`{tags.SWEEP_SCALE}` = '{scale}' and tags.`{tags.SWEEP_KEY}` = '{key}'"),
        order_by=["attributes.start_time DESC"], max_results=1)
    return runs[0] if runs else None


def _is_sweep_value(override: str) -> bool:
    value = override.split("=", 1)[1] if "=" in override else ""
    return "," in value.replace("\\,", "") and not value.startswith("[") or value.startswith(
        ("choice(", "range(", "interval(", "tag(", "glob("))


def ensure_data(root: Path, overrides: list[str]) -> None:
    """Compose one cell's config: its dataroot must exist. The embedded synthetic default
    (``<root>/data/synth``) is synthesized on first use; any other missing dataroot is an error."""
    from omegaconf import OmegaConf

    from streammotp.hydra_app import compose

    fixed = [o for o in overrides if not spec_mod.override_key(o).startswith("hydra") and not _is_sweep_value(o)]
    cfg = compose(overrides=[*fixed, f"paths.root={root}"])  # no Hydra app here
    if OmegaConf.is_missing(cfg.data, "dataroot"):
        raise ValueError("data.dataroot is required at this scale (e.g. data.dataroot=/data/nuscenes)")
    dataroot = Path(str(cfg.data.dataroot))
    if (dataroot / str(cfg.data.version)).is_dir():
        return
    if dataroot.resolve() == (root / "data" / "synth").resolve():
        print(f"  the synthetic dataset {dataroot} is absent: synthesizing it (motp-data synth out={dataroot})")
        rc = subprocess.run([sys.executable, "-m", "streammotp.data.cli", "synth", f"out={dataroot}"]).returncode
        if rc != 0:
            raise ValueError(f"motp-data synth out={dataroot} failed with exit code {rc}")
        return
    raise ValueError(f"data.dataroot={dataroot} has no {cfg.data.version}/ table folder")


def run(argv: list[str]) -> int:
    from streammotp.engine import mlflow_store as ms
    from streammotp.experiments.mlflow_server import LocalMlflowServer

    args = parse_args(argv)
    spec = spec_mod.load(args.name)
    scale = spec.scale(args.scale)
    seeds = tuple(args.seeds or scale.seeds)
    root = project_root()
    stamp = time.strftime("%Y-%m-%d_%H-%M-%S")
    sweep_dir = root / "multirun" / "sweeps" / spec.name / f"{args.scale}_{stamp}"
    cmd = cell_command(spec, args, seeds, sweep_dir)
    n = spec.n_cells(seeds)
    for o in cmd:
        if spec.search and o.startswith("hydra.sweeper.n_trials="):
            n = int(o.split("=", 1)[1])
    print(f"sweep {spec.name} ({spec.table or spec.description}) at scale {args.scale!r}: {n} cells "
          f"({len(seeds)} seed(s)), launcher {args.launcher}")
    if scale.description:
        print(f"  scale: {scale.description}")
    print(f"  time per cell: {scale.minutes_per_cell:g} min, measured" if scale.minutes_per_cell else
          f"  time per cell: not measured (scales.{args.scale}.minutes_per_cell of {spec.path or spec.name})")
    if args.dry_run:
        print(" ".join(cmd))
        return 0
    os.environ["STREAMMOTP_HOME"] = str(root)  # every cell and launcher agrees on the project folder
    ensure_data(root, cmd[cmd.index("-m", 2) + 1:])

    store = ms.resolve_store(root, args.override("logger.tracking_uri"))
    client = ms.connect(store)
    exp_name = args.override("logger.experiment") or "streammotp"
    exp = ms.experiment_id(client, store, exp_name)  # created by the embedded store: file artifact location
    if args.launcher in CLUSTER_LAUNCHERS and store.is_embedded:
        raise ValueError(f"hydra/launcher={args.launcher}: compute nodes cannot write this machine's sqlite store "
                         f"or reach a 127.0.0.1 server; set MLFLOW_TRACKING_URI to a shared `mlflow server`")
    if (args.launcher in PARALLEL_LAUNCHERS or (spec.search and spec.search.n_jobs > 1)) and store.is_embedded:
        with LocalMlflowServer(store.tracking_uri, store.artifact_root, log_path=sweep_dir / "mlflow_server.log") as url:
            print(f"  parallel cells log through mlflow server {url} (owns {store.tracking_uri})")
            return _run_sweep(spec, args, seeds, cmd, sweep_dir, ms.connect(ms.TrackingStore(url)), exp,
                              dict(os.environ, MLFLOW_TRACKING_URI=url))
    return _run_sweep(spec, args, seeds, cmd, sweep_dir, client, exp, dict(os.environ))


def _run_sweep(spec: spec_mod.SweepSpec, args: SweepArgs, seeds: tuple[int, ...], cmd: list[str], sweep_dir: Path,
               client, exp: str, env: dict[str, str]) -> int:
    """Open (or continue) the sweep run, run the cells, then table, plot and close."""
    from streammotp.engine import mlflow_store as ms
    from streammotp.experiments import plots, runs_cli, tables

    scale = spec.scale(args.scale)

    key = sweep_key(spec, args)
    parent_tags = {tags.TAG_KIND: tags.KIND_SWEEP, tags.TAG_SWEEP: spec.name, tags.SWEEP_SCALE: args.scale,
                   tags.SWEEP_KEY: key,
                   tags.SWEEP_ROWS: json.dumps(list(spec.rows)), tags.SWEEP_METRICS: json.dumps(list(spec.metrics)),
                   tags.SWEEP_GRID: json.dumps({**spec.describe(), "seeds": list(seeds), "scale": args.scale,
                                                "scale_overrides": list(scale.overrides),
                                                "user_overrides": list(args.overrides),
                                                "row_order": [list(r) for r in spec.row_order()]})}
    old = None if args.new else _find_parent(client, exp, spec.name, args.scale, key)
    if old is not None:
        parent = ms.RunLogger(client, run_id=old.info.run_id, tags=parent_tags)
        print(f"  continuing sweep run {parent.run_id} (finished cells are skipped)")
    else:
        parent = ms.RunLogger(client, exp, run_name=f"sweep:{spec.name}:{args.scale}", tags=parent_tags)
        print(f"  sweep run {parent.run_id}")
    swept = (["experiment"] if spec.cells else []) + list(spec.grid) + list(spec.search.params if spec.search else []) + ["seed"]
    context = SweepContext(spec.name, parent.run_id, args.nproc, spec.search.objective if spec.search else None,
                           tuple(swept))
    cmd = [*cmd, *context.overrides()]  # config overrides cross every launcher to the cells
    sweep_dir.mkdir(parents=True, exist_ok=True)
    (sweep_dir / "command.txt").write_text(" ".join(cmd) + "\n")

    status = "FAILED"
    proc = subprocess.Popen(cmd, env=env)
    stopping: list = []  # the processes a stop was sent to

    def forward(signum, _frame):  # SIGTERM (SLURM, kill) or Ctrl-C: every cell checkpoints and ends KILLED
        again = signum == signal.SIGINT and stopping  # a second Ctrl-C: out now
        stopping.extend(_signal_tree(proc.pid, signal.SIGKILL if again else signal.SIGTERM))

    previous = {sig: signal.signal(sig, forward) for sig in (signal.SIGTERM, signal.SIGINT)}
    try:
        rc = proc.wait()
        if stopping:
            _wait_for(stopping, args.stop_timeout_s)
        status = "KILLED" if stopping else ("FINISHED" if rc == 0 else "FAILED")
    finally:
        for sig, handler in previous.items():
            signal.signal(sig, handler)
    try:
        parent_rec = runs_cli.find_sweep_run(client, spec.name, run_id=parent.run_id)
        table = runs_cli.sweep_table(client, parent_rec)
        text = tables.render_text(table)
        print()
        print(text, end="")
        for fmt, ext in (("text", "txt"), ("markdown", "md"), ("csv", "csv")):
            path = sweep_dir / f"table.{ext}"
            path.write_text(tables.render(table, fmt))
            parent.log_artifact(path, "table")
        if spec.plot:
            png = plots.sweep_plot(table, spec.plot, sweep_dir / f"{spec.name}.png")
            if png:
                parent.log_artifact(png, "plots")
                print(f"plot: {png}")
        bad = [r for r in table.not_results]
        if bad and status == "FINISHED":
            status = "FAILED"
        print(f"sweep folder: {sweep_dir}")
        print(f"table again: motp-runs --sweep {spec.name} --scale {args.scale}")
    finally:
        parent.close(status)
    if status != "FINISHED":
        print(f"sweep {spec.name}: {status.lower()} (rc {rc}); re-run the same command to finish it", file=sys.stderr)
        return 1
    return 0


def _signal_tree(pid: int, signum: int) -> list:
    """Send ``signum`` to the multirun process ``pid`` and every process below it: a launcher's workers
    (loky, submitit) are its children and outlive it, so a signal to it alone would leave them training."""
    import psutil

    try:
        root = psutil.Process(pid)
        procs = [root, *root.children(recursive=True)]
    except psutil.NoSuchProcess:
        return []
    for p in procs:
        try:
            p.send_signal(signum)
        except psutil.NoSuchProcess:
            pass
    return procs


def _wait_for(procs: list, timeout_s: float) -> None:
    """Wait until the stopped processes are gone (their checkpoints written); past ``timeout_s`` they are
    killed (their cells resume from their last periodic checkpoint)."""
    import psutil

    print(f"  stopping: waiting up to {timeout_s:.0f} s for the cells to checkpoint", file=sys.stderr)
    _, alive = psutil.wait_procs(procs, timeout=timeout_s)
    if alive:
        print(f"  {len(alive)} processes still running after {timeout_s:.0f} s: killed (sweep.stop_timeout_s)",
              file=sys.stderr)
        for p in alive:
            try:
                p.kill()
            except psutil.NoSuchProcess:
                pass


def main(argv: list[str] | None = None) -> int:
    try:
        return run(sys.argv[1:] if argv is None else argv)
    except (ValueError, FileNotFoundError) as err:
        print(f"sweep: {err}", file=sys.stderr)
        return 2


if __name__ == "__main__":
    sys.exit(main())
