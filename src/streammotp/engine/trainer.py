"""The training loop: streaming windows, optimisation, validation, checkpoints, stop/resume, DDP.

The loop knows nothing of nuScenes or of the model's insides. It drives three objects:

- ``objective``: an ``nn.Module`` whose ``forward(window, keep_prob)`` runs the model through a
  ``[B, k]`` window (state carried frame to frame, gradients through all k steps) and returns a dict
  with a differentiable ``"loss"`` plus detached statistics. One forward = one window, so DDP sees
  one forward per backward.
- ``batches``: ``WindowBatches`` (len = batches per epoch on this rank, ``iterate(epoch, start)``,
  ``state_dict``) - the data package's without-replacement window sampler behind it.
- ``validate``: ``callable(model) -> dict[str, float]`` (val losses, association accuracy, and the
  online evaluation's metrics once they exist).

``on_epoch_end`` hooks (:data:`EpochHook`) run after each epoch's checkpoint: how a test holds a real
training process at an exact point before it kills or stops it (``tests/pausing_train.py``).

Resume is exact on CPU: the checkpoint holds model, optimizer, scheduler, scaler, RNG states, the
per-rank sampler position and the partial sums of the epoch in progress.
"""

from __future__ import annotations

import logging
import math
import time
from collections.abc import Callable, Iterator, Mapping, Sequence
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any, Protocol

import torch
from torch import nn

from streammotp.engine import checkpoint as ckpt
from streammotp.engine import mlflow_store as ms
from streammotp.engine.distributed import DistContext, all_reduce_max, all_reduce_min, all_reduce_sum, gather_objects
from streammotp.engine.config import TrainConfig
from streammotp.engine.schedule import load_scheduler_state, make_scheduler, scheduler_state
from streammotp.engine.signals import StopRequest
from streammotp.progress import Progress

log = logging.getLogger("streammotp.train")


class WindowBatches(Protocol):
    def __len__(self) -> int: ...
    def iterate(self, epoch: int, start: int = 0) -> Iterator[Any]: ...
    def state_dict(self) -> dict: ...
    def load_state_dict(self, state: dict) -> None: ...


@dataclass
class TrainState:
    """What advances during training (all of it goes into checkpoints)."""

    epoch: int = 0          # completed epochs
    batch_in_epoch: int = 0  # optimizer steps done in the epoch in progress (mid-epoch checkpoints)
    step: int = 0           # optimizer steps in total (MLflow step axis for step metrics)
    sums: dict = field(default_factory=dict)  # partial sums of the epoch in progress
    best: float | None = None
    metrics: dict = field(default_factory=dict)


@dataclass
class FitResult:
    state: TrainState
    end_reason: str          # finished | time_limit | signal:SIGTERM | signal:SIGINT
    last_checkpoint: Path | None
    best_checkpoint: Path | None
    history: list[dict]


def _amp_settings(cfg: TrainConfig, device: torch.device) -> tuple[bool, torch.dtype, bool]:
    """(enabled, dtype, use GradScaler)."""
    wanted = cfg.amp
    enabled = device.type == "cuda" if wanted in ("auto", None) else bool(wanted) and wanted != "false"
    if not enabled:
        return False, torch.float32, False
    if device.type != "cuda":
        raise ValueError("train.amp=true needs CUDA; use train.amp=auto or false on CPU")
    if torch.cuda.is_bf16_supported():
        return True, torch.bfloat16, False
    return True, torch.float16, True


EpochHook = Callable[[int, StopRequest | None], None]
"""Called by :meth:`Trainer.fit` after each completed epoch's checkpoint with (epochs done, the stop request)."""


class Trainer:
    """Fits ``objective`` on ``batches``; rank 0 checkpoints into ``run_dir`` and logs to ``run``."""

    def __init__(self, cfg: TrainConfig, objective: nn.Module, batches: WindowBatches, *,
                 validate: Callable[[nn.Module], dict[str, float]] | None, ctx: DistContext,
                 run_dir: str | Path, run: ms.RunLogger | ms.NullRunLogger, config_dict: Mapping[str, Any],
                 extra_state: Mapping[str, Any] | None = None, on_epoch_end: Sequence[EpochHook] = ()):
        self.cfg = cfg
        self.on_epoch_end = tuple(on_epoch_end)
        self.ctx = ctx
        self.objective = objective.to(ctx.device)
        self.batches = batches
        self.validate_fn = validate
        self.run_dir = Path(run_dir)
        self.run = run
        self.config_dict = dict(config_dict)
        self.extra_state = dict(extra_state or {})
        self.steps_per_epoch = len(batches)
        if cfg.steps_per_epoch:
            self.steps_per_epoch = min(self.steps_per_epoch, int(cfg.steps_per_epoch))
        # Every rank must take the same number of steps, or DDP's all-reduce would hang.
        self.steps_per_epoch = int(all_reduce_min(ctx, self.steps_per_epoch))
        if self.steps_per_epoch < 1:
            raise ValueError("no training windows: the train split has fewer frames than data.slice_len, or "
                             "there are fewer windows than ranks x train.batch_size")
        if ctx.distributed:
            from torch.nn.parallel import DistributedDataParallel as DDP

            kwargs = {"device_ids": [ctx.device.index]} if ctx.device.type == "cuda" else {}
            # Frames without tracklets leave parts of the network unused in a window.
            self.module = DDP(self.objective, find_unused_parameters=True, **kwargs)
        else:
            self.module = self.objective
        params = [p for p in self.objective.parameters() if p.requires_grad]
        self.optimizer = torch.optim.AdamW(params, lr=cfg.lr, weight_decay=cfg.weight_decay, betas=cfg.betas)
        self.total_steps = cfg.epochs * self.steps_per_epoch
        self.scheduler = make_scheduler(self.optimizer, cfg.lr_schedule, self.total_steps)
        self.amp, self.amp_dtype, use_scaler = _amp_settings(cfg, ctx.device)
        self.scaler = torch.amp.GradScaler("cuda") if use_scaler else None
        self.state = TrainState()
        self.history: list[dict] = []

    # ---- checkpoints -------------------------------------------------------------------------
    def _checkpoint_state(self) -> dict[str, Any]:
        samplers = gather_objects(self.ctx, self.batches.state_dict())
        return {
            "format_version": ckpt.FORMAT_VERSION,
            "model": self.objective.model_state_dict(),
            "optimizer": self.optimizer.state_dict(),
            "scheduler": scheduler_state(self.scheduler),
            "scaler": self.scaler.state_dict() if self.scaler is not None else None,
            "epoch": self.state.epoch,
            "batch_in_epoch": self.state.batch_in_epoch,
            "step": self.state.step,
            "sums": dict(self.state.sums),
            "best": {"metric": self.cfg.best_metric, "mode": self.cfg.best_mode, "value": self.state.best},
            "metrics": dict(self.state.metrics),
            "history": list(self.history),
            "rng": ckpt.rng_state(),
            "sampler": samplers,
            "world_size": self.ctx.world_size,
            "config": self.config_dict,
            "mlflow_run_id": self.run.run_id,
            **self.extra_state,
        }

    def save(self, best: bool = False) -> Path | None:
        """Gather per-rank sampler states; rank 0 writes last.pt (and best.pt)."""
        state = self._checkpoint_state()  # collective: every rank calls it
        if self.ctx.distributed:
            state["ddp_max_param_diff"] = self.rank_divergence()
        if not self.ctx.is_main:
            return None
        path = ckpt.save_last(state, self.run_dir)
        if best:
            ckpt.save_atomic(state, self.run_dir / ckpt.BEST)
        return path

    def rank_divergence(self) -> float:
        """Largest |param_rank - param_rank0| over all ranks (0.0 when DDP kept them in sync); logged as an
        error when not zero, since it would mean the ranks trained different models."""
        import torch.distributed as dist

        worst = 0.0
        for p in self.objective.parameters():
            ref = p.detach().clone()
            dist.broadcast(ref, src=0)
            worst = max(worst, float((p.detach() - ref).abs().max()) if p.numel() else 0.0)
        worst = all_reduce_max(self.ctx, worst)
        if worst != 0.0 and self.ctx.is_main:
            log.error("DDP ranks hold different parameters (max |diff| = %g)", worst)
        return worst

    def load(self, state: Mapping[str, Any]) -> None:
        """Restore everything a checkpoint holds (on every rank; rank r takes sampler state r)."""
        saved_world = int(state.get("world_size", 1))
        if saved_world != self.ctx.world_size:
            raise ckpt.CheckpointError(
                f"checkpoint was written by a run of world size {saved_world}; resume it with the same number of "
                f"processes (launch/ddp.sh {saved_world}), not {self.ctx.world_size}")
        self.objective.load_model_state_dict(state["model"])
        self.optimizer.load_state_dict(state["optimizer"])
        load_scheduler_state(self.scheduler, state["scheduler"])
        if self.scaler is not None and state.get("scaler"):
            self.scaler.load_state_dict(state["scaler"])
        self.state = TrainState(epoch=int(state["epoch"]), batch_in_epoch=int(state.get("batch_in_epoch", 0)),
                                step=int(state["step"]), sums=dict(state.get("sums", {})),
                                best=(state.get("best") or {}).get("value"), metrics=dict(state.get("metrics", {})))
        self.history = list(state.get("history", []))
        samplers = state.get("sampler") or []
        if samplers:
            self.batches.load_state_dict(samplers[self.ctx.rank])
        ckpt.set_rng_state(state["rng"])

    # ---- one optimizer step ------------------------------------------------------------------
    def _epoch_float(self, batch_index: int) -> float:
        return self.state.epoch + batch_index / self.steps_per_epoch

    def _keep_prob(self, batch_index: int) -> float:
        return self.cfg.memory_sampling.keep_prob(self._epoch_float(batch_index))

    def _train_step(self, window, keep_prob: float, own_prob: float = 0.0) -> dict[str, float]:
        self.module.train()
        window = window.to(self.ctx.device)
        with torch.autocast(self.ctx.device.type, dtype=self.amp_dtype, enabled=self.amp):
            out = self.module(window, keep_prob, own_prob)
        loss = out["loss"]
        if not torch.isfinite(loss):
            raise FloatingPointError(f"non-finite training loss {loss.item()} at step {self.state.step}")
        self.optimizer.zero_grad(set_to_none=True)
        if self.scaler is not None:
            self.scaler.scale(loss).backward()
            self.scaler.unscale_(self.optimizer)
        else:
            loss.backward()
        grad_norm = float("nan")
        if self.cfg.grad_clip:
            grad_norm = float(torch.nn.utils.clip_grad_norm_(self.objective.parameters(), self.cfg.grad_clip))
        if self.scaler is not None:
            self.scaler.step(self.optimizer)
            self.scaler.update()
        else:
            self.optimizer.step()
        self.scheduler.step()
        stats = {k: float(v.detach()) if torch.is_tensor(v) else float(v) for k, v in out.items()}
        stats["grad_norm"] = grad_norm
        return stats

    # ---- the loop ----------------------------------------------------------------------------
    def _validate(self) -> dict[str, float]:
        if self.validate_fn is None:
            return {}
        self.module.eval()
        with torch.no_grad():
            metrics = self.validate_fn(self.objective)
        return {k: float(v) for k, v in metrics.items()}

    def _improved(self, value: float | None) -> bool:
        if value is None or not math.isfinite(value):
            return False
        if self.state.best is None:
            return True
        return value < self.state.best if self.cfg.best_mode == "min" else value > self.state.best

    def _finish_epoch(self, epoch_time: float, frames: float, final: bool) -> bool:
        """Epoch metrics, validation, checkpoint; returns whether best.pt was written."""
        sums = all_reduce_sum(self.ctx, self.state.sums)
        count = max(sums.pop("_count", 0.0), 1.0)
        correct, total = sums.pop("assoc_correct", 0.0), sums.pop("assoc_total", 0.0)
        metrics = {k: v / count for k, v in sums.items() if not k.startswith("_")}
        if total:
            metrics["train_assoc_acc"] = correct / total
        metrics["lr"] = self.optimizer.param_groups[0]["lr"]
        metrics["mem_keep_prob"] = self._keep_prob(self.steps_per_epoch)
        metrics["own_assoc_prob"] = self.cfg.own_assoc.prob(self._epoch_float(self.steps_per_epoch))
        metrics["epoch_time_s"] = epoch_time
        metrics["frames_per_s"] = all_reduce_sum(self.ctx, {"f": frames})["f"] / max(epoch_time, 1e-9)
        epoch_number = self.state.epoch + 1
        if final or epoch_number % self.cfg.val_every == 0:
            metrics.update(self._validate())
        self.state.epoch = epoch_number
        self.state.batch_in_epoch = 0
        self.state.sums = {}
        self.state.metrics = metrics
        value = metrics.get(self.cfg.best_metric)
        best = self._improved(value)
        if best:
            self.state.best = value
        self.history.append({"epoch": epoch_number, **metrics})
        if self.ctx.is_main:
            self.run.log_metrics({**metrics, "epoch": epoch_number}, step=epoch_number)
            shown = " ".join(f"{k}={metrics[k]:.4g}" for k in
                             ("loss", "loss_track", "loss_pred", "val_loss", "assoc_acc", "amota", "minade_k6_3s",
                              "mem_keep_prob", "frames_per_s") if k in metrics)
            log.info("epoch %d/%d %s%s", epoch_number, self.cfg.epochs, shown, " *best" if best else "")
        self.save(best=best)
        return best

    def fit(self, stop: StopRequest | None = None) -> FitResult:
        cfg = self.cfg
        deadline = None if cfg.max_minutes is None else time.monotonic() + 60.0 * float(cfg.max_minutes)
        end_reason = "finished"
        progress = cfg.progress and self.ctx.is_main
        # Off a terminal the epoch lines of _finish_epoch stand for the epoch bar.
        epoch_bar = Progress(cfg.epochs, "epochs", 0, log.info, enabled=progress, initial=self.state.epoch,
                             unit="epoch")
        while self.state.epoch < cfg.epochs:
            start = self.state.batch_in_epoch
            step_bar = Progress(self.steps_per_epoch, f"epoch {self.state.epoch + 1}/{cfg.epochs} step",
                                cfg.progress_every, log.info, enabled=progress, initial=start, position=1, leave=False)
            t0 = time.monotonic()
            frames = 0.0
            stopped = None
            iterator = self.batches.iterate(self.state.epoch, start)
            for batch_index in range(start, self.steps_per_epoch):
                window = next(iterator)
                keep = self._keep_prob(batch_index)
                own = self.cfg.own_assoc.prob(self._epoch_float(batch_index))
                stats = self._train_step(window, keep, own)
                frames += float(window.numel())
                self.state.step += 1
                self.state.batch_in_epoch = batch_index + 1
                for k, v in stats.items():
                    if math.isfinite(v):
                        self.state.sums[k] = self.state.sums.get(k, 0.0) + v
                self.state.sums["_count"] = self.state.sums.get("_count", 0.0) + 1.0
                if self.ctx.is_main and cfg.log_every and self.state.step % cfg.log_every == 0:
                    self.run.log_metrics({f"step_{k}": v for k, v in stats.items()}
                                         | {"step_mem_keep_prob": keep, "step_own_assoc_prob": own}, step=self.state.step)
                step_bar.update(1, loss=f"{stats['loss']:.3f}")
                # Every rank agrees on stopping after the same step (a signal may reach one rank only).
                want = 0.0
                if stop is not None and stop.requested:
                    want = 2.0
                elif deadline is not None and time.monotonic() >= deadline:
                    want = 1.0
                decided = all_reduce_max(self.ctx, want)
                if decided > 0:
                    stopped = "time_limit" if decided == 1.0 else f"signal:{stop.requested if stop and stop.requested else 'SIGTERM'}"
                    break
            step_bar.close()
            if stopped is None or self.state.batch_in_epoch == self.steps_per_epoch:
                self._finish_epoch(time.monotonic() - t0, frames, final=self.state.epoch + 1 == cfg.epochs or
                                   stopped == "time_limit")
                epoch_bar.update(1)
                for hook in self.on_epoch_end:
                    hook(self.state.epoch, stop)
            if stopped is not None:
                end_reason = stopped
                if self.state.batch_in_epoch:  # mid-epoch: checkpoint the exact position
                    self.save()
                if stopped == "time_limit" and self.state.batch_in_epoch:
                    self.state.metrics.update(self._validate())
                    if self.ctx.is_main:
                        self.run.log_metrics(self.state.metrics, step=self.state.epoch + 1)
                break
        epoch_bar.close()
        last = self.run_dir / ckpt.LAST if self.ctx.is_main else None
        best = self.run_dir / ckpt.BEST
        return FitResult(self.state, end_reason, last, best if self.ctx.is_main and best.exists() else None,
                         self.history)
