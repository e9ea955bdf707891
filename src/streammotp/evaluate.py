"""``motp-eval``: online tracking + prediction over whole scenes of a split (Hydra app on conf/config.yaml).

    motp-eval ckpt=<mlflow run id | run folder | checkpoint file> [eval.setting=one_step|multi_step] [...]
    motp-eval baseline=kalman [detector=...] [...]

Writes ``tracking_results.json``, ``predictions.json`` (and ``predictions_devkit.json``) into
``eval.out_dir`` (default: this run's Hydra folder), scores them with ``streammotp.evaluation`` and
logs an MLflow eval run (tag ``streammotp.train_run_id`` = the training run evaluated) with the
metrics and the files as artifacts. With ``ckpt=``, data and detector default to the training run's
(command-line overrides win); ``eval.*`` is always this command's.
"""

from __future__ import annotations

import json
import logging
import math
from pathlib import Path
from typing import Any

from streammotp.cli_errors import ConfigError

log = logging.getLogger("streammotp.evaluate")

SUMMARY_KEYS = ("amota", "amotp", "mota", "ids", "recall", "minade_k6_3s", "minfde_k6_3s", "mr_k6_3s",
                "minade_k6_6s", "minfde_k6_6s", "mr_k6_6s", "tc_3s", "ms_per_frame")


def _hydra_overrides() -> list[str]:
    try:
        from hydra.core.hydra_config import HydraConfig

        return list(HydraConfig.get().overrides.task)
    except Exception:  # noqa: BLE001 - called as a library
        return []


def _hydra_run_dir() -> Path:
    try:
        from hydra.core.hydra_config import HydraConfig

        return Path(HydraConfig.get().runtime.output_dir)
    except Exception:  # noqa: BLE001
        return Path.cwd()


def load_checkpoint_model(path: Path):
    """(model in eval mode, saved state) from a checkpoint file."""
    from streammotp.engine import checkpoint as ckpt
    from streammotp.model import build_model

    state = ckpt.load(path)
    model = build_model(state["config"]["model"])
    try:
        model.load_state_dict(state["model"])
    except RuntimeError as err:
        first = str(err).strip().splitlines()[:3]
        raise ckpt.CheckpointError(f"{path}: its weights do not fit the model this code builds from its own "
                                   f"model config (written by another version of streammotp.model?): "
                                   f"{' '.join(first)[:600]}") from None
    return model.eval(), state


def _resolve_ckpt(ref: str, client, root) -> Path:
    from streammotp.engine import checkpoint as ckpt

    try:
        return ckpt.resolve_checkpoint(ref, which="best", client=client, root=root)
    except ckpt.CheckpointError:
        return ckpt.resolve_checkpoint(ref, which="last", client=client, root=root)


def _knob_file(choice, ckpt_path: Path | None, cfg) -> Path | None:
    """``eval.knobs``: ``auto`` = the knob file of this detector beside the checkpoint, when there is one
    (tracking.tune writes it); a path; null = none (conf/ and the command line only)."""
    from omegaconf import OmegaConf

    from streammotp.tracking.knobs import knobs_path

    if choice in (None, "", "none", "null"):
        return None
    if choice != "auto":
        path = Path(str(choice))
        if not path.is_file():
            raise ConfigError(f"eval.knobs={choice}: no such tracker knob file (a path, auto or null)")
        return path
    if ckpt_path is None:
        return None
    path = knobs_path(ckpt_path.parent, str(OmegaConf.select(cfg, "detector.name", default="json")))
    return path if path.is_file() else None


def _check_request(cfg) -> None:
    if bool(cfg.ckpt) == bool(cfg.baseline):
        raise ConfigError("motp-eval needs exactly one of ckpt=<run id | run folder | checkpoint> or baseline=kalman")
    if cfg.baseline and cfg.baseline != "kalman":
        raise ConfigError(f"baseline={cfg.baseline!r}: the only baseline is 'kalman'")


def _check_setting(eval_cfg, detector: str) -> None:
    if eval_cfg.setting == "one_step" and detector != "gt":
        raise ConfigError(f"eval.setting=one_step (paper Setting 1) uses GT detections: add detector=gt "
                          f"(got detector={detector})")


def check_config(cfg) -> None:
    """What ``motp-eval`` refuses before Hydra makes a run folder or anything loads (``hydra_app``): the
    request, a value of the wrong type or choice in ``eval.*``, a checkpoint that is not there, and (for
    the baseline: with ``ckpt=`` data and detector are the training run's) an absent dataset."""
    from omegaconf import OmegaConf

    _check_request(cfg)
    eval_map = OmegaConf.to_container(cfg.eval, resolve=True)
    if not cfg.ckpt:  # the data first: its check needs no torch
        from streammotp.data.inputs import check_inputs_from_cfg

        check_inputs_from_cfg(cfg, [str(eval_map.get("split") or cfg.data.val_split)])
    _knob_file(eval_map.get("knobs", "auto"), None, cfg)
    from streammotp.engine.checkpoint import check_reference
    from streammotp.engine.mlflow_store import resolve_store
    from streammotp.config_types import build
    from streammotp.tracking.config import EvalConfig, KalmanConfig

    eval_cfg = build(EvalConfig, eval_map, "eval")
    if cfg.ckpt:
        check_reference(cfg.ckpt, "ckpt", resolve_store(cfg.paths.root, cfg.logger.tracking_uri)
                        if cfg.logger.enabled else None)
    else:
        build(KalmanConfig, eval_cfg.kalman, "eval.kalman")  # a per-class gate is typed only here
        _check_setting(eval_cfg, str(OmegaConf.select(cfg, "detector.name", default="json")))


def run_eval(cfg, overrides: list[str] | None = None) -> dict[str, Any]:
    """Evaluate ``cfg.ckpt`` or ``cfg.baseline`` on ``cfg.eval.split``; returns metrics + file paths + run id.

    ``overrides``: the ``key=value`` list ``cfg`` was composed with (they win over a checkpoint's config and
    name the run); None = read them from the running Hydra app."""
    import torch
    from omegaconf import OmegaConf

    from streammotp.data import load_frames_from_cfg
    from streammotp.engine import mlflow_store as ms
    from streammotp.engine.rootpath import relative_to_root
    from streammotp.config_types import build
    from streammotp.engine.run_identity import checkpoint_origin
    from streammotp.evaluation.api import prediction_scope
    from streammotp.tracking.config import EvalConfig
    from streammotp.tracking.evaluate import evaluate_tracker, make_kalman_tracker, make_model_tracker, prediction_classes

    _check_request(cfg)
    torch.set_num_threads(max(1, int(OmegaConf.select(cfg, "train.threads", default=1) or 1)))
    given = _hydra_overrides() if overrides is None else list(overrides)

    client = store = None
    if cfg.logger.enabled:
        store = ms.resolve_store(cfg.paths.root, cfg.logger.tracking_uri)
        client = ms.connect(store, timeout_s=float(cfg.logger.connect_timeout_s))

    model = saved = None
    train_run_id = None
    ckpt_path = None
    if cfg.ckpt:
        from streammotp.train import merge_resume_config

        ckpt_path = _resolve_ckpt(str(cfg.ckpt), client, cfg.paths.root)
        model, saved = load_checkpoint_model(ckpt_path)
        train_run_id = saved.get("mlflow_run_id")
        merged = merge_resume_config(saved["config"], cfg, given)
        merged.eval = cfg.eval
        merged.paths = cfg.paths
        merged.logger = cfg.logger
        merged.ckpt = str(cfg.ckpt)
        cfg = merged
    eval_map = OmegaConf.to_container(cfg.eval, resolve=True)
    knob_file = _knob_file(eval_map.pop("knobs", "auto"), ckpt_path, cfg)
    if knob_file is not None:
        from streammotp.tracking.knobs import apply_knobs, load_knobs

        eval_map = apply_knobs(eval_map, load_knobs(knob_file), given)
        log.info("tracker knobs from %s (command-line eval.* still win)", knob_file)
    eval_cfg = build(EvalConfig, eval_map, "eval")
    split = eval_cfg.split or str(cfg.data.val_split)
    detector = str(OmegaConf.select(cfg, "detector.name", default="json"))
    _check_setting(eval_cfg, detector)

    if eval_cfg.setting == "one_step":  # Setting 1: GT past, i.e. the GT's own tracklets of t-1
        OmegaConf.update(cfg, "data.tracklets.mode", "previous", force_add=True)
    frames = load_frames_from_cfg(cfg, splits=[split])
    out_dir = Path(eval_cfg.out_dir) if eval_cfg.out_dir else _hydra_run_dir()
    out_dir.mkdir(parents=True, exist_ok=True)
    if model is not None:
        tracker, method = make_model_tracker(model, frames, eval_cfg), "streammotp"
    else:
        tracker, method = make_kalman_tracker(eval_cfg), "kalman"
    log.info("%s on split %s (%d scenes, setting %s) -> %s", method, split, len(frames.split_scene_ids(split)),
             eval_cfg.setting, out_dir)

    identity = eval_identity(eval_cfg, method, str(cfg.data.dataroot), split, detector)
    run = ms.NullRunLogger()
    if client is not None:
        tags = ms.standard_tags(repo_dir=Path(__file__).parent, data_hash=frames.data_hash, detection_hash=frames.index.get("detections_sha256"),
                                detector=detector, sweep=cfg.logger.sweep, kind="eval",
                                velocity_known=frames.index.get("velocity_known"))
        tags.update(identity.tags())
        if train_run_id:
            tags[ms.TAG_TRAIN_RUN] = train_run_id
        if ckpt_path:
            tags[ms.TAG_CHECKPOINT] = relative_to_root(ckpt_path, cfg.paths.root)
        exp = ms.experiment_id(client, store, str(cfg.logger.experiment))
        name = cfg.logger.run_name or identity.name(given, label=cfg.logger.get("run_label"),
                                                    origin=checkpoint_origin(train_run_id, ckpt_path))
        run = ms.RunLogger(client, exp, run_name=name, tags=tags, heartbeat_s=float(cfg.logger.heartbeat_s))
        config_dict = {k: v for k, v in OmegaConf.to_container(cfg, resolve=True).items() if k != "hydra"}
        run.log_params(ms.flatten_config(config_dict, skip=("hydra", "sweep")))
        run.log_text(OmegaConf.to_yaml(OmegaConf.create(config_dict)), "config/resolved.yaml")
    status = "FAILED"
    try:
        metrics, files = evaluate_tracker(tracker, frames, split, eval_cfg, out_dir, method=method)
        run.log_metrics(metrics, step=0)
        for path in files.values():
            run.log_artifact(path, "results")
        if client is not None and int(eval_cfg.figures.get("frames_per_scene", 0)) > 0:
            _log_figures(client, run.run_id, cfg.data, eval_cfg.figures, files)
        status = "FINISHED"
    finally:
        run.close(status)
    scope = prediction_scope(prediction_classes(eval_cfg), eval_cfg.tp_recall) if identity.pred_classes else {}
    (out_dir / "metrics.json").write_text(json.dumps({**{k: (None if isinstance(v, float) and math.isnan(v) else v)
                                                         for k, v in metrics.items()}, **scope}, indent=1))
    return {"metrics": metrics, "files": {k: str(v) for k, v in files.items()}, "run_id": run.run_id,
            "train_run_id": train_run_id, "method": method, "split": split, "out_dir": str(out_dir),
            "identity": identity, "scope": scope}


def eval_identity(eval_cfg, method: str, dataroot: str, split: str, detector: str):
    """The :class:`RunIdentity` of an evaluation: the prediction scope only where prediction is scored."""
    from streammotp.engine.run_identity import RunIdentity, dataset_label
    from streammotp.nusc.classes import class_set_label
    from streammotp.tracking.evaluate import prediction_classes

    scored = eval_cfg.predictions and eval_cfg.score
    return RunIdentity("eval", method, dataset_label(dataroot), split, detector, eval_cfg.setting,
                       class_set_label(prediction_classes(eval_cfg)) if scored else None,
                       eval_cfg.tp_recall if scored else None)


def _log_figures(client, run_id: str, data_cfg, fig_cfg, files: dict[str, Path]) -> None:
    """A few bird's-eye-view figures of the evaluated scenes on the eval run (``figures/``); pictures are a
    convenience, the metrics are the result, so a drawing failure is logged, never raised."""
    if "tracking" not in files:
        return
    try:
        from streammotp.viz.bev import BevStyle, paper_width, parse_formats
        from streammotp.viz.scene_figures import log_figures

        log_figures(client, run_id, str(data_cfg.dataroot), str(data_cfg.version), files["tracking"],
                    predictions=files.get("predictions"), scenes=int(fig_cfg.get("scenes", 1)),
                    frames_per_scene=int(fig_cfg["frames_per_scene"]),
                    style=BevStyle(width_in=paper_width(fig_cfg.get("width", "one"))),
                    formats=parse_formats(",".join(fig_cfg.get("formats", ["png"]))))
    except Exception as err:  # noqa: BLE001
        log.warning("could not log figures to eval run %s: %s", run_id, err)


def format_summary(result: dict[str, Any]) -> str:
    m = result["metrics"]
    rows = [f"{k:>14s}  {m[k]:.4f}" for k in SUMMARY_KEYS if k in m and not math.isnan(float(m[k]))]
    scope = result.get("scope") or {}
    scored = (f", prediction on classes {scope['pred_classes']}, tp_recall "
              f"{'none' if scope['tp_recall'] is None else scope['tp_recall']}") if scope else ""
    head = f"{result['method']} on {result['split']}{scored}  (files in {result['out_dir']})"
    tail = f"MLflow eval run {result['run_id']}" + (f", training run {result['train_run_id']}" if result["train_run_id"] else "")
    return "\n".join([head, *rows, tail if result["run_id"] else "MLflow off (logger=none)"])


def _task(cfg):
    logging.getLogger("streammotp").setLevel(logging.INFO)
    result = run_eval(cfg)
    print(format_summary(result), flush=True)
    return result["metrics"].get("amota")


def main() -> None:
    from streammotp.hydra_app import run_app

    run_app("motp-eval", __doc__, _task, check_config)


if __name__ == "__main__":
    main()
