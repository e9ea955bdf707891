"""``motp-train``: train StreamMOTP (Hydra app on conf/config.yaml).

    motp-train [key=value ...]                      one process
    launch/ddp.sh N [key=value ...]                 DDP on this machine (gloo on CPU, NCCL on CUDA), no open port
    torchrun --nnodes=M --nproc_per_node=N ... -m streammotp.train   DDP across machines (launch/SLURM.md)
    motp-train resume=<mlflow run id | run folder | checkpoint file> [edits]
    motp-train train.init_from=<mlflow run id | run folder | checkpoint file> [overrides]

A resume continues the same MLflow run and run folder from the newest good checkpoint, with the
checkpoint's config plus the overrides given on this command line (changes recorded as a tag). A resume
from a file that is not its folder's newest checkpoint (``resume=<run>/best.pt``), or from outside
``paths.root`` (a lone ``model.pt``, a downloaded artifact), starts a new run folder under ``paths.root``
and a new MLflow run tagged ``streammotp.resumed_from``, so no later epoch is overwritten and no MLflow
step is logged twice. Either way the run claims its folder first (``engine/rundir.py``).
``train.init_from`` (fine-tuning) starts a new run from another checkpoint's model weights only
(``engine/finetune.py``). Bad input (data, splits, checkpoints) ends with one line on stderr, exit 2.
"""

from __future__ import annotations

import functools
import json
import logging
import os
import signal
import traceback
from collections.abc import Sequence
from dataclasses import dataclass
from pathlib import Path
from typing import TYPE_CHECKING, Any

from streammotp.engine.config import LoggerConfig, TrainConfig

if TYPE_CHECKING:  # torch and the engine load only once a run starts (a bad command line fails fast)
    from streammotp.engine.components import Components, TrainInputs
    from streammotp.engine.distributed import DistContext
    from streammotp.engine.finetune import InitWeights
    from streammotp.engine.run_identity import RunIdentity
    from streammotp.engine.trainer import EpochHook, Trainer

log = logging.getLogger("streammotp.train")

# Config keys that say how to run, not what is trained: never params, never "changes".
_NOT_PARAMS = ("resume", "ckpt", "baseline", "sweep", "demo")


def _setup_logging(rank: int) -> None:
    level = logging.INFO if rank == 0 else logging.WARNING
    logging.getLogger("streammotp").setLevel(level)
    if not logging.getLogger().handlers:
        logging.basicConfig(level=level, format="[%(asctime)s][%(name)s][%(levelname)s] - %(message)s")


def _command_line_overrides() -> list[str]:
    try:
        from hydra.core.hydra_config import HydraConfig

        return list(HydraConfig.get().overrides.task)
    except Exception:  # noqa: BLE001 - not under Hydra (library use)
        return []


def _run_dir(runs: str) -> Path:
    """Hydra's run folder; composed without the Hydra app (demo, library use): ``<paths.runs>/<time>``."""
    try:
        from hydra.core.hydra_config import HydraConfig

        return Path(HydraConfig.get().runtime.output_dir)
    except Exception:  # noqa: BLE001
        from datetime import datetime

        now = datetime.now()
        return Path(runs) / now.strftime("%Y-%m-%d") / now.strftime("%H-%M-%S-%f")


def merge_resume_config(saved: dict, cfg, overrides: list[str], *, keep_paths: bool = False):
    """The checkpoint's config with this command line's overrides applied (group choices included).

    Paths under the checkpoint's ``paths.root`` (data, cache, detections of a project folder) move to
    this command's root, so a copied or moved project reads and writes its own folder. ``keep_paths``:
    with this command's ``paths`` (a checkpoint from elsewhere writes under this root)."""
    from omegaconf import OmegaConf

    from streammotp.engine.rootpath import reroot

    saved_root = (saved.get("paths") or {}).get("root")
    merged = OmegaConf.create(reroot(saved, saved_root, str(cfg.paths.root)) if saved_root else saved)
    if keep_paths:
        OmegaConf.update(merged, "paths", OmegaConf.to_container(cfg.paths, resolve=True), merge=False, force_add=True)
    for item in overrides:
        key = item.split("=", 1)[0].lstrip("+~")
        if key in _NOT_PARAMS or key.startswith("hydra"):
            continue
        value = OmegaConf.select(cfg, key, default=None)
        OmegaConf.update(merged, key, value, merge=False, force_add=True)
    return merged


def check_config(cfg) -> None:
    """What ``motp-train`` refuses before Hydra makes a run folder or anything loads (``hydra_app``): a value
    of the wrong type or choice, an absent dataset or detection file, a checkpoint that is not there."""
    from omegaconf import OmegaConf

    from streammotp.engine import mlflow_store as ms

    if not cfg.resume:  # the data first: its check needs no torch (a resume trains on the checkpoint's data)
        from streammotp.data.inputs import check_inputs_from_cfg

        split = [str(cfg.data.tune_split or cfg.data.val_split)] if cfg.data.get("sources") else None
        check_inputs_from_cfg(cfg, split)
    from streammotp.config_types import build
    from streammotp.engine import checkpoint as ckpt
    from streammotp.model import ModelConfig
    from streammotp.tracking.config import EvalConfig

    build(TrainConfig, cfg.train, "train")
    store = ms.resolve_store(cfg.paths.root, cfg.logger.tracking_uri) if cfg.logger.enabled else None
    if cfg.resume:  # the checkpoint's config trains, this command's values only edit it: checked when merged
        ckpt.check_reference(cfg.resume, "resume", store)
        return
    build(ModelConfig, cfg.model, "model")
    build(EvalConfig, cfg.eval, "eval")
    if cfg.train.get("init_from"):
        ckpt.check_reference(cfg.train.init_from, "train.init_from", store)


def _seed_everything(seed: int, deterministic: bool) -> None:
    import random

    import numpy as np
    import torch

    random.seed(seed)
    np.random.seed(seed % (2**32))
    torch.manual_seed(seed)
    if deterministic:
        torch.use_deterministic_algorithms(True, warn_only=True)
        if torch.cuda.is_available():
            os.environ.setdefault("CUBLAS_WORKSPACE_CONFIG", ":4096:8")


@dataclass(frozen=True)
class Tracking:
    """Rank 0's MLflow connection (``logger.enabled``); both None on other ranks and without tracking."""

    store: Any = None
    client: Any = None


@dataclass(frozen=True)
class Claim:
    """Rank 0's plan, shared with every rank: the run folder it claimed and the checkpoint the run resumes."""

    run_dir: Path
    checkpoint: Path | None = None  # None: a fresh run
    in_place: bool = False  # the run goes on in the checkpoint's folder and MLflow run

    @property
    def resumed_from(self) -> Path | None:
        """The checkpoint a new run folder (and MLflow run) continues from."""
        return None if self.in_place else self.checkpoint


def run_training(cfg, overrides: list[str] | None = None, *, on_epoch_end: Sequence[EpochHook] = ()) -> dict[str, Any]:
    """Train from a composed config; returns the last metrics (plus ``run_id``, ``run_dir``).

    ``overrides``: the ``key=value`` list ``cfg`` was composed with; a resume applies those on top of
    the checkpoint's config. None = read them from the running Hydra app (none outside one).
    ``on_epoch_end``: called after each epoch's checkpoint (:data:`engine.trainer.EpochHook`).
    """
    from omegaconf import OmegaConf

    from streammotp.config_types import build
    from streammotp.engine import mlflow_store as ms
    from streammotp.engine.components import TrainInputs, build_components
    from streammotp.engine.distributed import init_distributed
    from streammotp.engine.rundir import release_run_dir
    from streammotp.engine.trainer import Trainer

    build(TrainConfig, cfg.train, "train")  # fail on bad keys first
    ctx = init_distributed(str(cfg.train.device), int(cfg.train.threads))
    _setup_logging(ctx.rank)
    root = cfg.paths.root
    cfg_logger = cfg.logger
    tracking = _connect(build(LoggerConfig, cfg_logger, "logger"), root, ctx)
    init_ref = None if cfg.resume else OmegaConf.select(cfg, "train.init_from", default=None)
    init = (_init_weights(str(init_ref), root, OmegaConf.to_container(cfg.model, resolve=True), ctx, tracking.client)
            if init_ref else None)  # on every rank, before the claim: a refused checkpoint claims no run folder
    claim, saved_state = _claim_run(cfg.resume, root, _run_dir(str(cfg.paths.runs)), ctx, tracking.client)
    given = _command_line_overrides() if overrides is None else list(overrides)
    try:
        if claim.checkpoint is not None:
            saved_state = _resume_state(claim, saved_state, ctx)
            cfg = merge_resume_config(saved_state["config"], cfg, given, keep_paths=not claim.in_place)
        config = {k: v for k, v in OmegaConf.to_container(cfg, resolve=True).items() if k != "hydra"}
        train_cfg = build(TrainConfig, config["train"], "train")
        _seed_everything(int(config["seed"]), train_cfg.deterministic)
        inputs = TrainInputs.from_config(cfg)
        parts = build_components(inputs, train_cfg, ctx, saved_state, claim.run_dir, init=init)
        # logger.* says how to record, not what is trained: a key an older checkpoint's config lacks is this command's
        logger = build(LoggerConfig, {**OmegaConf.to_container(cfg_logger, resolve=True), **config["logger"]}, "logger")
        if ctx.is_main and tracking.client is not None:
            identity = train_identity(inputs, parts)
            tags = _run_tags(logger, identity, parts, claim, saved_state, init, cfg.paths.root)
            name = logger.run_name or identity.name(given, label=logger.run_label)
            run = _open_run(tracking, logger, config, tags, name, claim, saved_state)
        else:
            run = ms.NullRunLogger(saved_state.get("mlflow_run_id") if claim.in_place else None)
        trainer = Trainer(train_cfg, parts.objective, parts.batches, validate=parts.validate, ctx=ctx,
                          run_dir=claim.run_dir, run=run, config_dict=config, extra_state=parts.extra_state,
                          on_epoch_end=on_epoch_end)
        if saved_state:
            trainer.load(saved_state)
        return _fit(trainer, run, ctx, claim.run_dir, logger.log_checkpoints)
    finally:
        if ctx.is_main:
            release_run_dir(claim.run_dir)


def _connect(logger: LoggerConfig, root: str, ctx: DistContext) -> Tracking:
    """Rank 0 reaches the MLflow store first: an unreachable server fails fast and clearly."""
    from streammotp.engine import mlflow_store as ms

    if not (ctx.is_main and logger.enabled):
        return Tracking()
    store = ms.resolve_store(root, logger.tracking_uri)
    return Tracking(store, ms.connect(store, timeout_s=float(logger.connect_timeout_s)))


def _init_weights(ref: str, root: str, model: dict[str, Any], ctx: DistContext, client) -> InitWeights:
    """``train.init_from``'s model weights (``engine.finetune.InitWeights``), checked against ``model``."""
    from streammotp.engine import checkpoint as ckpt
    from streammotp.engine.distributed import broadcast_object
    from streammotp.engine.finetune import load_init_weights, resolve_init

    found = None
    if ctx.is_main:
        try:
            found = str(resolve_init(ref, client, root=root))
        except ckpt.CheckpointError as err:
            found = err
    found = broadcast_object(ctx, found)
    if isinstance(found, ckpt.CheckpointError):
        raise found
    init = load_init_weights(found, model)
    log.info("fine-tuning from the model weights of %s (epoch %d, step %d)", init.path, init.epoch, init.step)
    return init


def _claim_run(resume: str | None, root: str, fresh_dir: Path, ctx: DistContext,
               client) -> tuple[Claim, dict | None]:
    """Rank 0 resolves ``resume`` (``ckpt.plan_resume``) and claims the run folder (``engine/rundir.py``);
    every rank gets the :class:`Claim` (or its error), rank 0 also the checkpoint it loaded."""
    from streammotp.engine import checkpoint as ckpt
    from streammotp.engine.distributed import broadcast_object
    from streammotp.engine.rundir import RunDirTaken, claim_run_dir

    plan = state = None
    if ctx.is_main:
        try:
            if resume:
                state, used, in_place = ckpt.plan_resume(resume, root, client=client)
                plan = Claim(claim_run_dir(used.parent if in_place else fresh_dir, resume=in_place), used, in_place)
            else:
                plan = Claim(claim_run_dir(fresh_dir))
        except (RunDirTaken, ckpt.CheckpointError) as err:
            plan = err
    plan = broadcast_object(ctx, plan)
    if isinstance(plan, Exception):
        raise plan
    return plan, state


def _resume_state(claim: Claim, state: dict | None, ctx: DistContext) -> dict:
    """The checkpoint the run resumes (read here on ranks > 0), refused when written by another number of ranks."""
    from streammotp.engine import checkpoint as ckpt

    state = state or ckpt.load(claim.checkpoint)
    log.info("resuming from %s (epoch %d, step %d)%s", claim.checkpoint, state["epoch"], state["step"],
             "" if claim.in_place else f" into the new run folder {claim.run_dir}")
    if int(state.get("world_size", 1)) != ctx.world_size:
        raise ckpt.CheckpointError(
            f"{claim.checkpoint} was written by a run of {state.get('world_size', 1)} processes; resume it with the "
            f"same number (launch/ddp.sh {state.get('world_size', 1)} or torchrun "
            f"--nproc_per_node={state.get('world_size', 1)}), not {ctx.world_size}: each rank's sampler "
            f"position is restored")
    return state


def _run_tags(logger: LoggerConfig, identity: RunIdentity, parts: Components, claim: Claim, saved_state: dict | None,
              init: InitWeights | None, root: str) -> dict[str, str]:
    """The MLflow tags of a training run: standard ones, its identity, run folder, sources and origin."""
    from streammotp.engine import mlflow_store as ms
    from streammotp.engine.rootpath import relative_to_root

    tags = ms.standard_tags(repo_dir=Path(__file__).parent, data_hash=parts.store.data_hash, detection_hash=parts.detection_hash,
                            detector=parts.detector, sweep=logger.sweep, kind="train",
                            velocity_known=parts.store.index.get("velocity_known"))
    tags.update(identity.tags())
    tags[ms.TAG_CHECKPOINT] = relative_to_root(claim.run_dir, root)
    if parts.store.index.get("sources"):
        tags[ms.TAG_SOURCES] = json.dumps([{k: s[k] for k in ("dataroot", "version", "split", "detections",
                                                              "weight", "scenes", "frames")}
                                           for s in parts.store.index["sources"]])
    if init is not None:
        tags[ms.TAG_INIT_FROM] = init.tag()
    if claim.resumed_from is not None:
        tags[ms.TAG_RESUMED_FROM] = json.dumps({"checkpoint": str(claim.resumed_from), "epoch": saved_state["epoch"],
                                                "step": saved_state["step"],
                                                "run_id": saved_state.get("mlflow_run_id")})
    return tags


def _open_run(tracking: Tracking, logger: LoggerConfig, config: dict, tags: dict[str, str], name: str, claim: Claim,
              saved_state: dict | None):
    """Rank 0's MLflow run: a resume in place goes on in the checkpoint's run (new params logged, changed ones
    in tag ``streammotp.resume.<n>``), any other run starts one named ``name``; the resolved config as text."""
    from omegaconf import OmegaConf

    from streammotp.engine import mlflow_store as ms

    client = tracking.client
    params = {k: v for k, v in ms.flatten_config(config).items() if k.split(".")[0] not in _NOT_PARAMS}
    if saved_state and saved_state.get("mlflow_run_id") and claim.resumed_from is None:
        run = ms.RunLogger(client, run_id=saved_state["mlflow_run_id"], tags=tags,
                           heartbeat_s=float(logger.heartbeat_s))
        logged = run.logged_params()
        changed = {k: [logged[k], v] for k, v in params.items() if k in logged and logged[k] != v}
        new = {k: v for k, v in params.items() if k not in logged}
        if new:
            run.log_params(new)
        n = sum(1 for k in client.get_run(run.run_id).data.tags if k.startswith(ms.TAG_RESUME + ".")) + 1
        run.set_tags({f"{ms.TAG_RESUME}.{n}": json.dumps({"from_epoch": saved_state["epoch"],
                                                            "from_step": saved_state["step"],
                                                            "changed": changed})})
        if changed:
            log.warning("resume with a changed config (recorded in tag streammotp.resume.%d): %s", n, changed)
    else:
        exp = ms.experiment_id(client, tracking.store, str(logger.experiment))
        run = ms.RunLogger(client, exp, run_name=name, tags=tags, heartbeat_s=float(logger.heartbeat_s))
        run.log_params(params)
    run.log_text(OmegaConf.to_yaml(OmegaConf.create(config)), "config/resolved.yaml")
    log.info("MLflow run %s in %s", run.run_id, tracking.store.tracking_uri)
    return run


def _fit(trainer: Trainer, run, ctx: DistContext, run_dir: Path, log_checkpoints: bool) -> dict[str, Any]:
    """``trainer.fit`` until done or stopped by a signal; end reason, checkpoints, curves and val submissions
    to the run; the last metrics (plus ``run_id``, ``run_dir``, ``end_reason``, ``epoch``, ``step``)."""
    from streammotp.engine import checkpoint as ckpt
    from streammotp.engine import mlflow_store as ms
    from streammotp.engine.distributed import barrier, shutdown
    from streammotp.engine.signals import StopRequest

    status, result = "FAILED", None
    try:
        with StopRequest() as stop:
            result = trainer.fit(stop)
        resumable = result.end_reason != "finished"
        status = "KILLED" if result.end_reason.startswith("signal") else "FINISHED"
        if ctx.is_main:
            run.set_tags({ms.TAG_END_REASON: result.end_reason, ms.TAG_RESUMABLE: str(resumable).lower()})
            if log_checkpoints:
                for name in (ckpt.BEST, ckpt.LAST):
                    if (run_dir / name).exists():
                        run.log_artifact(run_dir / name, "checkpoints")
            _log_curves(run, result.history, run_dir)
            if (run_dir / "val").is_dir():
                run.log_artifacts(run_dir / "val", "submissions/val")
            log.info("%s after epoch %d (step %d); checkpoints in %s; run %s", result.end_reason, result.state.epoch,
                     result.state.step, run_dir, run.run_id)
        barrier(ctx)  # rank 0 logs artifacts meanwhile; a group torn down by one rank alone can hang the other
    except BaseException as err:
        if ctx.is_main:
            try:
                run.set_tags({ms.TAG_END_REASON: f"error:{type(err).__name__}",
                              ms.TAG_RESUMABLE: str((run_dir / ckpt.LAST).exists()).lower()})
                run.log_text(traceback.format_exc(), "logs/error.txt")
            except Exception:  # noqa: BLE001 - keep the original error
                pass
        raise
    finally:
        run.close(status)
        shutdown(ctx)
    out = dict(result.state.metrics)
    out.update(run_id=run.run_id, run_dir=str(run_dir), end_reason=result.end_reason, epoch=result.state.epoch,
               step=result.state.step)
    return out


def train_identity(inputs: TrainInputs, parts: Components) -> RunIdentity:
    """The :class:`RunIdentity` of a training run: trained on; its validation's prediction scope when it has one."""
    from streammotp.engine.run_identity import RunIdentity, dataset_label
    from streammotp.nusc.classes import class_set_label
    from streammotp.tracking.evaluate import prediction_classes

    sources = parts.store.index.get("sources") or []
    split = "+".join(dict.fromkeys(str(s["split"]) for s in sources)) or inputs.data.train_split
    ev = inputs.eval
    scored = ev is not None and ev.predictions and ev.score
    return RunIdentity("train", "streammotp", dataset_label(inputs.data.dataroot, sources), split,
                       str(parts.detector or "-"), ev.setting if ev else None,
                       class_set_label(prediction_classes(ev)) if scored else None, ev.tp_recall if scored else None)


def _log_curves(run, history: list[dict], run_dir: Path) -> None:
    """Loss curves as a PNG artifact (matplotlib without a display)."""
    if not history or run.run_id is None:
        return
    try:
        import matplotlib

        matplotlib.use("Agg")
        import matplotlib.pyplot as plt
    except ImportError:
        return
    fig, ax = plt.subplots(figsize=(6, 4))
    epochs = [h["epoch"] for h in history]
    for key in ("loss", "loss_track", "loss_pred", "val_loss"):
        ys = [h.get(key) for h in history]
        if any(y is not None for y in ys):
            ax.plot(epochs, [float("nan") if y is None else y for y in ys], label=key, marker=".")
    ax.set_xlabel("epoch")
    ax.set_ylabel("loss")
    ax.legend()
    ax.grid(alpha=0.3)
    path = run_dir / "loss_curves.png"
    fig.tight_layout()
    fig.savefig(path, dpi=100)
    plt.close(fig)
    run.log_artifact(path, "plots")


def task(cfg, on_epoch_end: Sequence[EpochHook] = ()):
    """The Hydra job of ``motp-train``: train, tidy the run folder, exit 128 + N when stopped by signal N."""
    from streammotp.hydra_app import leave_output_dir

    metrics = run_training(cfg, on_epoch_end=on_epoch_end)
    if os.environ.get("RANK", "0") == "0":  # a resume went on in its own folder: the one Hydra made goes
        leave_output_dir(Path(str(cfg.paths.root)).resolve(), move_log_to=Path(metrics["run_dir"]))
    if metrics["end_reason"].startswith("signal:"):
        # Stopped cleanly with a resumable checkpoint, but not done: schedulers must not count it finished.
        raise SystemExit(128 + int(getattr(signal, metrics["end_reason"].split(":", 1)[1], signal.SIGTERM)))
    value = metrics.get(cfg.train.best_metric)
    return float(value) if value is not None else None


def main() -> None:
    """``motp-train``; a DDP rank (``WORLD_SIZE`` > 1) ends through ``distributed.run_rank`` with the same code."""
    from streammotp.hydra_app import run_app

    app = functools.partial(run_app, "motp-train", __doc__, task, check_config)
    if int(os.environ.get("WORLD_SIZE", "1")) > 1:
        from streammotp.engine.distributed import run_rank

        run_rank(app)
    app()


if __name__ == "__main__":
    main()
