"""Wire the data package and the model into what ``Trainer`` drives (objective, batches, validation).

Training on several sources (``data.sources``, ``data/sources.py``): one frame store, windows drawn at
the sources' weights (``WeightedWindowSampler``, its state in the checkpoint), anchors fitted on the
endpoints of every source's training scenes together, validation on the main dataroot.

Anchors: k-means of training future endpoints (agent frame at the Tf horizon, matched detections
with a full future), cached under ``paths.cache/anchors`` keyed by the frame store's hash; a resume
and a fine-tuning run (``train.init_from``) keep the checkpoint's anchors (they are a model buffer).
"""

from __future__ import annotations

import hashlib
import json
import logging
from dataclasses import dataclass, field
from pathlib import Path
from typing import TYPE_CHECKING, Any, Callable

import torch
from torch import nn

from streammotp.engine.batches import WindowBatches
from streammotp.engine.config import TrainConfig
from streammotp.engine.distributed import DistContext, all_reduce_sum, broadcast_object
from streammotp.engine.objective import WindowObjective

if TYPE_CHECKING:
    from streammotp.data import DataConfig
    from streammotp.data.sources import Source
    from streammotp.engine.finetune import InitWeights
    from streammotp.tracking.config import EvalConfig

log = logging.getLogger("streammotp.train")


@dataclass(frozen=True)
class TrainInputs:
    """What the components read of the composed config besides ``train.*``, typed (:meth:`from_config`)."""

    data: DataConfig
    sources: list[Source]  # data.sources (empty: the main dataroot alone)
    detections: str  # detector.path
    detector: str | None  # the detector's name (tag streammotp.detector)
    cache_dir: str  # paths.cache
    model: dict[str, Any]  # the resolved model section: what build_model reads and a checkpoint records
    eval: EvalConfig | None  # the online evaluation's; None with train.online_eval off
    seed: int

    @classmethod
    def from_config(cls, cfg) -> TrainInputs:
        """From the composed root config (``data``, ``detector``, ``paths``, ``model``, ``eval``, ``seed``)."""
        from omegaconf import OmegaConf

        from streammotp.config_types import build
        from streammotp.data.config import data_config
        from streammotp.data.inputs import detection_path
        from streammotp.data.sources import parse_sources
        from streammotp.tracking.config import EvalConfig

        data = data_config(cfg.data)
        sources = parse_sources(data.sources, data, str(OmegaConf.select(cfg, "detector.path", default="")))
        detections = detection_path(cfg)
        detector = None
        if "detector" in cfg and cfg.detector is not None:
            detector = cfg.detector.get("name", None) if hasattr(cfg.detector, "get") else str(cfg.detector)
        online = OmegaConf.select(cfg, "train.online_eval", default="auto") not in (False, "false", "off", None)
        model = OmegaConf.to_container(cfg.model, resolve=True)
        return cls(data, sources, detections, detector, cfg.paths.cache, model,
                   build(EvalConfig, cfg.eval, "eval") if online else None, int(cfg.seed))


class Validator:
    """The trainer's validation: val window losses + association accuracy (summed over ranks), then the
    online evaluation (``online``: model -> metrics, or None)."""

    def __init__(self, batches: WindowBatches, train_cfg: TrainConfig, ctx: DistContext,
                 online: Callable[[nn.Module], dict[str, float]] | None):
        self.batches, self.train_cfg, self.ctx, self.online = batches, train_cfg, ctx, online

    def __call__(self, obj: nn.Module) -> dict[str, float]:
        n = len(self.batches)
        if self.train_cfg.val_max_windows:
            n = min(n, max(1, self.train_cfg.val_max_windows // self.train_cfg.batch_size))
        sums = {"loss": 0.0, "loss_track": 0.0, "loss_pred": 0.0, "assoc_correct": 0.0, "assoc_total": 0.0, "n": 0.0}
        it = self.batches.iterate(0, 0)
        obj.eval()
        for _ in range(n):
            window = next(it).to(self.ctx.device)
            out = obj(window, None)
            b = float(window.batch_size[0])
            for key in ("loss", "loss_track", "loss_pred"):
                sums[key] += float(out[key]) * b
            sums["assoc_correct"] += float(out["assoc_correct"])
            sums["assoc_total"] += float(out["assoc_total"])
            sums["n"] += b
        sums = all_reduce_sum(self.ctx, sums)
        count = max(sums["n"], 1.0)
        metrics = {f"val_{k}": sums[k] / count for k in ("loss", "loss_track", "loss_pred")}
        metrics["assoc_acc"] = sums["assoc_correct"] / max(sums["assoc_total"], 1.0)
        if self.online is not None:
            metrics.update(self.online(obj.model))
        return metrics


@dataclass
class Components:
    objective: WindowObjective
    batches: WindowBatches
    validate: Validator
    store: Any
    detection_hash: str
    detector: str | None
    extra_state: dict = field(default_factory=dict)


def training_endpoints(store, scene_ids: list[int], future_len: int, limit: int, seed: int,
                       prior_dt: float | None = None,
                       prior_shrink: float | None = None) -> tuple[torch.Tensor, torch.Tensor | None]:
    """Agent-frame GT endpoints ``[n, 2]`` at step Tf of matched training detections (at most ``limit``)
    and, with ``prior_dt`` (a motion prior), the CV prior's endpoints of the same detections (its velocity
    shrunk by ``prior_shrink``, :func:`~streammotp.model.motion_prior.cv_path`)."""
    from streammotp.model import global_to_agent
    from streammotp.model.motion_prior import prior_endpoints

    rows = torch.cat([torch.arange(store.scenes[s].start, store.scenes[s].stop) for s in scene_ids])
    frames = store.frames[rows]
    det = frames.get("det")
    ok = det.get("mask") & (det.get("gt_inst") >= 0) & det.get("gt_future_mask")[..., future_len - 1]
    xy = det.get("xyz")[..., :2].to(torch.float64)
    end = global_to_agent(det.get("gt_future")[..., future_len - 1:future_len, :].to(torch.float64), xy,
                          det.get("yaw").to(torch.float64))[..., 0, :]
    points = end[ok]
    prior = None if prior_dt is None else prior_endpoints(frames, future_len, prior_dt, prior_shrink).to(end.dtype)[ok]
    if points.shape[0] > limit:
        g = torch.Generator().manual_seed(seed)
        pick = torch.randperm(points.shape[0], generator=g)[:limit]
        points = points[pick]
        prior = None if prior is None else prior[pick]
    return points, prior


def fit_anchors(store, train_ids: list[int], model_cfg, train_cfg: TrainConfig, seed: int, cache_dir: Path,
                split: str) -> torch.Tensor | None:
    """k-means anchors ``[K, 2]``: the first (all but ``model.free_modes``) of the residuals over the motion prior,
    the rest of the absolute endpoints (cached per frame store); None when too few endpoints."""
    from streammotp.model import load_or_compute_anchors

    k, m = model_cfg.num_modes, model_cfg.n_prior_modes
    points, prior = training_endpoints(store, train_ids, model_cfg.future_len, train_cfg.anchor_endpoints, seed,
                                       model_cfg.dt if m else None, model_cfg.prior_shrink_mps)
    if torch.unique(points, dim=0).shape[0] < 4 * k:
        log.warning("only %d training detections have a full %d-step GT future: keeping the model's default "
                    "anchors instead of k-means ones", points.shape[0], model_cfg.future_len)
        return None
    key = {"frames": store.key, "split": split, "tf": model_cfg.future_len, "limit": train_cfg.anchor_endpoints}
    parts = []
    if m:
        over = "cv" if model_cfg.prior_shrink_mps is None else f"cv-shrink{model_cfg.prior_shrink_mps:g}"
        parts.append(load_or_compute_anchors(cache_dir / f"{store.key}-k{m}-residual-{over}.pt", {**key, "over": over},
                                             lambda: points - prior, m, seed))
    if k - m:
        parts.append(load_or_compute_anchors(cache_dir / f"{store.key}-k{k - m}.pt", key, lambda: points, k - m, seed))
    return torch.cat(parts)


def build_components(inputs: TrainInputs, train_cfg: TrainConfig, ctx: DistContext, saved_state: dict | None,
                     run_dir: Path | None = None, init: InitWeights | None = None) -> Components:
    """``init``: the model weights to start from (fine-tuning, ``train.init_from``), else None."""
    from streammotp.data import load_frames, make_window_buffer
    from streammotp.data.sampler import make_source_buffer
    from streammotp.data.sources import load_with_sources
    from streammotp.model import build_model

    data, sources, seed = inputs.data, inputs.sources, inputs.seed
    # validation and model selection never run on the split motp-eval reports (DataConfig.selection_split)
    select_split = data.selection_split
    if sources:  # training windows from the sources at their weights; validation on the main dataroot
        store = load_with_sources(data, inputs.detections, sources, inputs.cache_dir, [select_split])
        groups = [store.split_scene_ids(s.split_name(i)) for i, s in enumerate(sources)]
        train_ids = [sid for g in groups for sid in g]
        buffer = make_source_buffer(store, groups, [s.weight for s in sources], slice_len=data.slice_len,
                                    batch_size=train_cfg.batch_size, seed=seed, rank=ctx.rank,
                                    world_size=ctx.world_size, stride=data.window_stride)
    else:
        store = load_frames(data, inputs.detections, inputs.cache_dir)
        train_ids = store.split_scene_ids(data.train_split)
        buffer = make_window_buffer(store, train_ids, slice_len=data.slice_len,
                                    batch_size=train_cfg.batch_size, seed=seed, rank=ctx.rank,
                                    world_size=ctx.world_size, stride=data.window_stride)
    val_ids = store.split_scene_ids(select_split)
    if not val_ids:
        raise ValueError(f"split {select_split!r} (data.tune_split, else data.val_split) has no scene to validate on")
    batches = WindowBatches(buffer, train_cfg.batch_size)

    model = build_model(inputs.model)
    if init is not None:
        from streammotp.engine.checkpoint import CheckpointError

        try:
            model.load_state_dict(init.model)
        except RuntimeError as err:
            raise CheckpointError(f"train.init_from={init.path}: its weights do not fit this model "
                                  f"({' '.join(str(err).split())[:400]})") from None
    elif saved_state is None:
        anchors = None
        if ctx.is_main:
            anchors = fit_anchors(store, train_ids, model.cfg, train_cfg, seed, Path(inputs.cache_dir) / "anchors",
                                  "sources" if sources else data.train_split)
            if anchors is None:
                anchors = model.core.anchors.detach().clone()
        anchors = broadcast_object(ctx, anchors)
        model.set_anchors(anchors)
    model = model.to(ctx.device)
    objective = WindowObjective(model, train_cfg.memory_warmup, train_cfg.burn_in_frames,
                                frames=store.frames if train_cfg.memory_warmup == "burn_in" else None,
                                own_birth_score=train_cfg.own_assoc.birth_score, own_max_age=train_cfg.own_assoc.max_age)

    val_buffer = make_window_buffer(store, val_ids, slice_len=data.slice_len, batch_size=train_cfg.batch_size,
                                    seed=seed, rank=ctx.rank, world_size=ctx.world_size, stride=data.window_stride,
                                    shuffle=False)
    online = _online_evaluator(inputs.eval, train_cfg, store, select_split, ctx,
                               None if run_dir is None else Path(run_dir) / "val")
    validate = Validator(WindowBatches(val_buffer, train_cfg.batch_size), train_cfg, ctx, online)

    index = store.index
    det_hash = str(index.get("detections_sha256", ""))
    if sources:  # every detection file the model trains or validates on
        shas = [det_hash, *(s["detections_sha256"] for s in index["sources"])]
        det_hash = hashlib.sha256(json.dumps(shas).encode()).hexdigest()
    extra = {"data_hash": store.data_hash, "detection_hash": det_hash}
    return Components(objective, batches, validate, store, det_hash, inputs.detector, extra)


def _online_evaluator(eval_cfg: EvalConfig | None, train_cfg: TrainConfig, store, split: str, ctx: DistContext,
                      out_dir: Path | None):
    """``streammotp.tracking.evaluate_model`` over whole val scenes (rank 0; metrics shared), if it exists."""
    if eval_cfg is None:
        return None
    try:
        from streammotp.tracking import evaluate_model  # the tracking engineer's evaluation path
    except ImportError:
        if train_cfg.online_eval not in ("auto",):
            raise
        log.info("streammotp.tracking.evaluate_model is not available: validation logs losses and "
                 "association accuracy only")
        return None

    def run(model: nn.Module) -> dict[str, float]:
        metrics = None
        if ctx.is_main:
            metrics = {k: float(v) for k, v in evaluate_model(model, store, split, eval_cfg,
                                                                 out_dir).items()}
        return broadcast_object(ctx, metrics) or {}

    return run
