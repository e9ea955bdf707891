"""One process or DDP (``engine.spawn`` on one machine, ``torchrun`` across machines): who am I, which
device, and collective helpers.

The launcher sets ``RANK``/``WORLD_SIZE``/``LOCAL_RANK``; without them this is a single process. The ranks
meet through the file ``engine.spawn`` names in each rank's process (:func:`meet_at`, no port), else
torchrun's ``env://`` rendezvous.
Backend: NCCL when the process owns a CUDA device, gloo on CPU. On CPU each rank gets
``threads_per_rank`` threads (0 = torch's default in one process, 1 per rank under DDP) so N ranks
do not oversubscribe the cores.
"""

from __future__ import annotations

import os
from collections.abc import Callable
from dataclasses import dataclass
from datetime import timedelta
from typing import NoReturn

import torch
import torch.distributed as dist

_rendezvous: str | None = None
"""The ``init_method`` of this process's group: set by :func:`meet_at`; None = torchrun's ``env://``."""


def meet_at(init_method: str) -> None:
    """Join the other ranks at ``init_method`` (``engine.spawn``'s ``file://`` URL) instead of ``env://``."""
    global _rendezvous
    _rendezvous = init_method


@dataclass
class DistContext:
    rank: int = 0
    world_size: int = 1
    local_rank: int = 0
    device: torch.device = torch.device("cpu")

    @property
    def is_main(self) -> bool:
        return self.rank == 0

    @property
    def distributed(self) -> bool:
        return self.world_size > 1


def init_distributed(device: str = "auto", threads_per_rank: int = 0, timeout_s: float = 600) -> DistContext:
    """Read the launcher's environment, pick the device, init the process group (when world_size > 1)."""
    world = int(os.environ.get("WORLD_SIZE", "1"))
    rank = int(os.environ.get("RANK", "0"))
    local = int(os.environ.get("LOCAL_RANK", "0"))
    use_cuda = torch.cuda.is_available() if device == "auto" else device.startswith("cuda")
    if use_cuda and not torch.cuda.is_available():
        raise RuntimeError(f"train.device={device} but CUDA is not available")
    if use_cuda:
        torch.cuda.set_device(local)
        dev = torch.device("cuda", local)
    else:
        dev = torch.device("cpu")
        threads = int(threads_per_rank) if threads_per_rank > 0 else (1 if world > 1 else 0)
        if threads > 0:
            torch.set_num_threads(threads)
    if world > 1 and not dist.is_initialized():
        dist.init_process_group("nccl" if use_cuda else "gloo", init_method=_rendezvous,
                                rank=rank, world_size=world, timeout=timedelta(seconds=timeout_s))
    return DistContext(rank, world, local, dev)


def all_reduce_max(ctx: DistContext, value: float) -> float:
    if not ctx.distributed:
        return value
    t = torch.tensor([float(value)], dtype=torch.float64, device=ctx.device)
    dist.all_reduce(t, op=dist.ReduceOp.MAX)
    return float(t.item())


def all_reduce_min(ctx: DistContext, value: float) -> float:
    return -all_reduce_max(ctx, -value)


def all_reduce_sum(ctx: DistContext, values: dict[str, float]) -> dict[str, float]:
    """Sum of each value over ranks (keys must be identical on every rank)."""
    if not ctx.distributed or not values:
        return dict(values)
    keys = sorted(values)
    t = torch.tensor([float(values[k]) for k in keys], dtype=torch.float64, device=ctx.device)
    dist.all_reduce(t, op=dist.ReduceOp.SUM)
    return dict(zip(keys, t.tolist()))


def gather_objects(ctx: DistContext, obj):
    """List of ``obj`` from every rank (index = rank); ``[obj]`` in a single process."""
    if not ctx.distributed:
        return [obj]
    out = [None] * ctx.world_size
    dist.all_gather_object(out, obj)
    return out


def broadcast_object(ctx: DistContext, obj):
    if not ctx.distributed:
        return obj
    box = [obj]
    dist.broadcast_object_list(box, src=0)
    return box[0]


def barrier(ctx: DistContext) -> None:
    if ctx.distributed:
        dist.barrier()


_ended_groups: list = []
"""Process groups :func:`shutdown` destroyed, kept referenced until :func:`end_rank`."""


def shutdown(ctx: DistContext) -> None:
    """Destroy the default group, but keep the object alive: when its last reference goes (often DDP's
    reducer, freed as ``run_training`` returns), gloo's destructor joins its worker threads while holding
    the GIL, and a worker still freeing a finished collective's Python tensors waits for that GIL forever.
    A rank therefore ends through :func:`end_rank`, which never runs that destructor."""
    if ctx.distributed and dist.is_initialized():
        _ended_groups.append(dist.group.WORLD)
        dist.destroy_process_group()


def run_rank(main: Callable[[], object]) -> NoReturn:
    """Run a DDP rank's ``main`` and end the process with its exit code (``SystemExit``'s, 1 after any other
    error, whose traceback goes to stderr) through :func:`end_rank`."""
    import sys
    import traceback

    code = 0
    try:
        main()
    except SystemExit as stop:
        code = stop.code
        if not isinstance(code, int):
            if code is not None:
                print(code, file=sys.stderr)
            code = int(code is not None)
    except BaseException:  # noqa: BLE001 - the rank still ends without the interpreter's teardown
        traceback.print_exc()
        code = 1
    end_rank(code)


def end_rank(code: int) -> NoReturn:
    """End a DDP rank with ``code`` once its work is done: exit handlers, logs and standard streams flushed,
    then ``os._exit``, skipping the interpreter's teardown of the groups :func:`shutdown` kept."""
    import atexit
    import logging
    import sys

    try:
        atexit._run_exitfuncs()
        logging.shutdown()
        sys.stdout.flush()
        sys.stderr.flush()
    finally:
        os._exit(code)
