"""One sweep cell as a Hydra app: train (unless a baseline), evaluate, record, skip when done.

``python -m streammotp.experiments.cell -m key=a,b seed=0,1 ...`` is what ``motp-sweep`` runs
(through any ``hydra/launcher``). Per cell (one resolved config):

1. hash the resolved config (``cellkey.cell_hash``); if the sweep already has a FINISHED cell run
   with this hash, skip it (return its objective);
2. otherwise open the cell run (a child of the sweep's parent run; an interrupted cell's run is
   reopened), then train: a training run whose name starts with ``cell-<hash>`` (``logger.run_label``)
   that FINISHED is reused, one that was interrupted (killed, dead, preempted, or cut short by the
   safety cap ``train.max_minutes``) is continued with ``resume=<its run id>``; a cell whose training
   is cut short fails (it does not count: a scale's budget is its steps) until a re-run has trained
   all its steps;
3. evaluate the trained model (``motp-eval ckpt=<training run>``, or ``baseline=...``) and copy the
   evaluation metrics and identity tags (method, dataset, split, ...) onto the cell run, which links
   both runs (they are re-parented under it).

The sweep context is the config node ``sweep`` (conf/config.yaml), set by the sweep command as overrides
on every cell's command line, so it crosses every launcher (joblib workers, submitit jobs, SLURM): its
name, parent run id, DDP processes per cell (via ``streammotp.engine.spawn``), the metric returned to an
Optuna sweeper and the swept keys. It is not part of the cell hash.
"""

from __future__ import annotations

import logging
import math
import os
import subprocess
import sys
from dataclasses import dataclass
from pathlib import Path
from typing import Any

from streammotp.experiments import tags
from streammotp.experiments.cellkey import cell_hash

log = logging.getLogger("streammotp.experiments.cell")


def _quote(value: str | None) -> str:
    """A Hydra override value: ``null``, or the string quoted (a name may hold ``,``, ``=`` or spaces)."""
    return "null" if value is None else "'" + value.replace("'", "\\'") + "'"


class CellInterrupted(RuntimeError):
    """Training stopped on a signal (preemption, Ctrl-C): the cell stays resumable."""


@dataclass(frozen=True)
class SweepContext:
    """The sweep a cell belongs to (config node ``sweep``): how the cell runs and where it is recorded."""

    name: str | None
    parent_run_id: str | None
    nproc: int
    objective: str | None
    swept: tuple[str, ...] = ()

    @staticmethod
    def from_config(node) -> "SweepContext":
        """From the cell's ``sweep`` config node (all null outside a sweep)."""
        return SweepContext(node.name or None, node.run or None, int(node.nproc), node.objective or None,
                            tuple(str(k) for k in node.swept))

    def overrides(self) -> list[str]:
        """This context as the overrides of a cell's command line (read back by :meth:`from_config`)."""
        quoted = ",".join(_quote(k) for k in self.swept)
        return [f"sweep.name={_quote(self.name)}", f"sweep.run={_quote(self.parent_run_id)}",
                f"sweep.nproc={self.nproc}", f"sweep.objective={_quote(self.objective)}", f"sweep.swept=[{quoted}]"]

    def label(self, overrides: list[str]) -> str:
        """The cell's swept settings (``key=value`` of the sweep's dimensions), for names and logs."""
        from streammotp.experiments.spec import override_key

        picked = [o for o in overrides if not o.startswith("hydra") and (not self.swept or override_key(o) in self.swept)]
        return " ".join(picked)[:200] or "(defaults)"


def _hydra_job() -> tuple[list[str], Path, str | None]:
    """(this job's overrides, its output folder, its experiment= choice)."""
    from hydra.core.hydra_config import HydraConfig

    hc = HydraConfig.get()
    return list(hc.overrides.task), Path(hc.runtime.output_dir), hc.runtime.choices.get("experiment")


def _search(client, experiment_id: str, flt: str):
    return client.search_runs([experiment_id], filter_string=flt, order_by=["attributes.start_time DESC"], max_results=50)


def find_cells(client, experiment_id: str, h: str, parent: str | None):
    flt = f"tags.`{tags.TAG_KIND}` = '{tags.KIND_CELL}' and tags.`{tags.CELL_HASH}` = '{h}'"
    if parent:
        flt += f" and tags.`{tags.PARENT}` = '{parent}'"
    return _search(client, experiment_id, flt)


def find_training(client, experiment_id: str, h: str):
    """Training runs of this cell (named ``cell-<hash> ...``; older stores: exactly ``cell-<hash>``), newest first."""
    return _search(client, experiment_id, f"attributes.run_name LIKE 'cell-{h}%' and tags.`{tags.TAG_KIND}` = 'train'")


def _objective(metrics: dict[str, float], key: str | None) -> float | None:
    if key is None:
        return None
    v = metrics.get(key)
    return float(v) if v is not None else math.nan


def _train_in_process(cfg) -> dict[str, Any]:
    from streammotp.train import run_training

    return run_training(cfg)


def _train_ddp(overrides: list[str], extra: list[str], nproc: int, run_dir: Path) -> None:
    """DDP on this machine through ``streammotp.engine.spawn`` (no port beyond loopback)."""
    cmd = [sys.executable, "-m", "streammotp.engine.spawn", str(nproc), *overrides, *extra, f"hydra.run.dir={run_dir}"]
    log.info("training with DDP: %s", " ".join(cmd))
    proc = subprocess.run(cmd)
    if proc.returncode != 0:
        raise RuntimeError(f"DDP training exited with {proc.returncode}")


def _evaluate(cfg) -> tuple[dict[str, float], str | None, dict[str, str]]:
    """Run ``motp-eval`` in this process; returns (DESIGN.md metrics, eval run id, its identity tags)."""
    from streammotp import evaluate

    out = evaluate.run_eval(cfg)
    metrics = {k: float(v) for k, v in out["metrics"].items()
               if isinstance(v, (int, float)) and not isinstance(v, bool) and math.isfinite(float(v))}
    return metrics, out.get("run_id"), out["identity"].tags()


def open_cell_run(client, experiment_id: str, resume_id: str | None, run_name: str, cell_tags: dict[str, str],
                  params: dict[str, Any], parent_run_id: str | None):
    """The cell's MLflow run: a new one with ``params``, or the interrupted ``resume_id`` with the params it
    lacks (a cell killed between creating its run and logging them has none; the cell hash fixes their values)."""
    from streammotp.engine import mlflow_store as ms

    if resume_id is None:
        cell = ms.RunLogger(client, experiment_id, run_name=run_name, tags=cell_tags, parent_run_id=parent_run_id)
        cell.log_params(params)
        return cell
    cell = ms.RunLogger(client, run_id=resume_id, tags=cell_tags)
    logged = cell.logged_params()
    cell.log_params({k: v for k, v in params.items() if k not in logged})
    return cell


def run_cell(cfg) -> float | None:
    """The body of one Hydra job; returns the objective metric (Optuna) or None."""
    from omegaconf import OmegaConf, open_dict

    from streammotp.engine import mlflow_store as ms

    logging.getLogger("alembic").setLevel(logging.WARNING)  # store schema checks, not the cell's news
    if not cfg.logger.enabled:
        raise ValueError("sweep cells are found again through MLflow (skip/resume, tables): logger=none cannot sweep")
    ctx = SweepContext.from_config(cfg.sweep)
    overrides, out_dir, choice = _hydra_job()
    config = {k: v for k, v in OmegaConf.to_container(cfg, resolve=True).items() if k not in ("hydra", "sweep")}
    h = cell_hash(config)
    store = ms.resolve_store(cfg.paths.root, cfg.logger.tracking_uri)
    client = ms.connect(store, timeout_s=float(cfg.logger.connect_timeout_s))
    exp = ms.experiment_id(client, store, str(cfg.logger.experiment))
    label = ctx.label(overrides)

    prior = find_cells(client, exp, h, ctx.parent_run_id)
    done = [r for r in prior if r.info.status == "FINISHED"]
    if done:
        log.info("cell %s [%s] already finished in run %s: skipped", h, label, done[0].info.run_id)
        return _objective(dict(done[0].data.metrics), ctx.objective)

    cell_tags = {tags.TAG_KIND: tags.KIND_CELL, tags.CELL_HASH: h, tags.STAGE: "train"}
    if ctx.name:
        cell_tags[tags.TAG_SWEEP] = ctx.name
    params = ms.flatten_config(config)
    params["experiment"] = choice or "none"
    cell = open_cell_run(client, exp, prior[0].info.run_id if prior else None, f"{ctx.name or 'cell'}:{label}",
                         cell_tags, params, ctx.parent_run_id)
    log.info("cell %s [%s]: %s run %s", h, label, "resuming interrupted cell" if prior else "new", cell.run_id)
    try:
        with open_dict(cfg):
            cfg.logger.sweep = ctx.name
            cfg.logger.run_name = None
            cfg.logger.run_label = f"cell-{h}"
        train_id = None
        if not cfg.get("baseline"):
            train_id = _train_stage(cfg, client, exp, h, overrides, out_dir, ctx)
            ckpt_path = client.get_run(train_id).data.tags.get(tags.TAG_CHECKPOINT, "")
            cell.set_tags({tags.TAG_TRAIN_RUN: train_id, tags.TAG_CHECKPOINT: ckpt_path, tags.STAGE: "eval"})
            client.set_tag(train_id, tags.PARENT, cell.run_id)
        with open_dict(cfg):
            cfg.ckpt = train_id
            cfg.eval.out_dir = str(out_dir / "eval")
        metrics, eval_id, identity = _evaluate(cfg)
        if eval_id:
            client.set_tag(eval_id, tags.PARENT, cell.run_id)
            cell.set_tags({tags.EVAL_RUN: eval_id})
        cell.set_tags(identity)
        cell.log_metrics(metrics, step=0)
        cell.set_tags({tags.STAGE: "done"})
        cell.close("FINISHED")
        log.info("cell %s [%s] finished: %s", h, label,
                 ", ".join(f"{k}={metrics[k]:.4f}" for k in ("amota", "mota") if k in metrics))
        return _objective(metrics, ctx.objective)
    except (CellInterrupted, KeyboardInterrupt) as err:
        cell.close("KILLED")
        _end_process(130 if isinstance(err, KeyboardInterrupt) or "SIGINT" in str(err) else 143)
    except Exception as err:  # noqa: BLE001 - one failed cell must not stop the sweep; it is recorded FAILED
        log.exception("cell %s [%s] failed: %s", h, label, err)
        try:
            cell.set_tags({"streammotp.error": f"{type(err).__name__}: {err}"[:5000]})
        finally:
            cell.close("FAILED")
        return math.nan if ctx.objective else None


def _end_process(code: int) -> None:
    """End the cell's process after a stop request (exit status 128 + signal). Not an exception:
    Hydra's launchers record one as a failed job and go on with the next cell, and a launcher's pool
    worker (loky) would wait on for work after its stopped multirun process is gone."""
    logging.shutdown()
    sys.stdout.flush()
    sys.stderr.flush()
    os._exit(code)


def _has_checkpoint(run, root) -> bool:
    from streammotp.engine import checkpoint as ckpt
    from streammotp.engine.rootpath import from_root

    recorded = run.data.tags.get(tags.TAG_CHECKPOINT)
    return bool(recorded) and any((from_root(recorded, root) / n).exists() for n in (ckpt.LAST, ckpt.PREVIOUS))


def _train_stage(cfg, client, exp: str, h: str, overrides: list[str], out_dir: Path, ctx: SweepContext) -> str:
    """Reuse, resume or start this cell's training run; returns its MLflow run id."""
    from omegaconf import open_dict

    runs = find_training(client, exp, h)
    if runs and runs[0].info.status == "FINISHED" and not cut_short(runs[0]):
        log.info("cell %s: training run %s already finished: reused", h, runs[0].info.run_id)
        return runs[0].info.run_id
    resume = runs[0].info.run_id if runs else None
    if resume and not _has_checkpoint(runs[0], cfg.paths.root):
        log.info("cell %s: interrupted training run %s left no checkpoint: training again", h, resume)
        if runs[0].info.status == "RUNNING":
            client.set_terminated(resume, "KILLED")
        resume = None
    if resume:
        log.info("cell %s: continuing interrupted training run %s (%s)", h, resume, runs[0].info.status)
    if ctx.nproc > 1:
        extra = ["logger.run_name=null", f"logger.run_label=cell-{h}"] + ([f"logger.sweep={_quote(ctx.name)}"] if ctx.name else [])
        extra += [f"resume={resume}"] if resume else []
        _train_ddp(overrides, extra, ctx.nproc, out_dir / "train")
    else:
        with open_dict(cfg):
            cfg.resume = resume
        result = _train_in_process(cfg)
        if str(result.get("end_reason", "")).startswith("signal"):
            raise CellInterrupted(f"training of cell {h} stopped by {result['end_reason']}; re-run the sweep to resume")
    runs = find_training(client, exp, h)
    if not runs or runs[0].info.status != "FINISHED":
        status = runs[0].info.status if runs else "missing"
        raise RuntimeError(f"training run cell-{h} did not finish (status {status})")
    check_full_budget(runs[0], cfg.train.max_minutes)
    return runs[0].info.run_id


def cut_short(train_run) -> bool:
    """Training that ended on ``train.max_minutes`` (FINISHED, end reason ``time_limit``) before its steps."""
    from streammotp.engine import mlflow_store as ms

    return train_run.data.tags.get(ms.TAG_END_REASON) == "time_limit"


def check_full_budget(train_run, max_minutes) -> None:
    """A scale's budget is its steps: training cut short by the safety cap ``train.max_minutes`` is no
    cell of that scale, so the cell fails instead of entering the table (a re-run resumes the training)."""
    if cut_short(train_run):
        raise RuntimeError(f"training run {train_run.info.run_id} hit the safety cap train.max_minutes={max_minutes} "
                           f"before its steps were done: this cell does not count; re-run the sweep to continue "
                           f"its training where it stopped")


def main() -> None:
    import hydra

    from streammotp.config_types import register
    from streammotp.resources import conf_dir

    register()

    @hydra.main(config_path=str(conf_dir()), config_name="config", version_base="1.3")
    def _app(cfg):
        return run_cell(cfg)

    _app()


if __name__ == "__main__":
    main()
