"""Training batches: a torchrl ``ReplayBuffer`` over the frame store yielding TensorDicts ``[B, k]``.

A *window* is ``k = data.slice_len`` consecutive keyframes of one scene; window starts are every
``data.window_stride`` frames (1 = the paper's sliding window). :class:`WindowSampler` visits every
window exactly once per epoch in a seeded random order (no ``SliceSampler``: it samples with
replacement, and its without-replacement variant takes one slice per scene per pass, docs/design.md).

Usage (the training engine)::

    store = load_frames(cfg.data, cfg.detector.path, cfg.paths.cache)
    rb = make_window_buffer(store, store.split_scene_ids(cfg.data.train_split),
                            slice_len=cfg.data.slice_len, batch_size=cfg.train.batch_size,
                            seed=cfg.seed, rank=rank, world_size=world_size)
    for batch in rb:              # one epoch; the next ``for`` runs the next epoch
        batch["det", "xyz"]       # [B, k, N, 3]; batch["is_init"][:, 0] is True
    ckpt["sampler"] = rb.sampler.state_dict()          # plain ints: weights_only-safe
    rb.sampler.load_state_dict(ckpt["sampler"])        # resume: the same remaining order

``batch_size`` of the torchrl buffer counts frames (``B * k``); the last batch of an epoch may have
fewer windows unless ``drop_last``. With ``world_size > 1`` each rank takes every ``world_size``-th
window of the epoch's permutation (padded by wrapping, like torch's DistributedSampler), so ranks
are disjoint within an epoch (except the padding) and all ranks run the same number of batches.

Several training sources (``data.sources``, :mod:`.sources`): :class:`WeightedWindowSampler` keeps
the epoch at the total number of windows and gives each source its weight's share of it, drawn from
that source's windows without replacement (a source smaller than its share goes round again, a larger
one shows a different subset each epoch), in a seeded order that depends only on (seed, epoch).
"""

from __future__ import annotations

import json
from collections.abc import Sequence
from typing import Any

import torch
from tensordict import TensorDictBase
from torchrl.data import ReplayBuffer
from torchrl.data.replay_buffers.samplers import Sampler
from torchrl.data.replay_buffers.storages import Storage, TensorStorage

from .errors import DataError
from .store import FrameStore


def window_starts(store: FrameStore, scene_ids: Sequence[int], slice_len: int, stride: int = 1) -> torch.Tensor:
    """Row of ``store.frames`` where each window begins, int64 ``[W]`` (scenes shorter than k give none)."""
    starts = []
    for sid in scene_ids:
        s = store.scenes[store.scene_id(sid)]
        starts.extend(range(s.start, s.stop - slice_len + 1, stride))
    return torch.tensor(starts, dtype=torch.int64)


class WindowSampler(Sampler):
    """Without-replacement sampler over fixed window ids; returns frame indices ``[B, k]``."""

    def __init__(self, starts: torch.Tensor, slice_len: int, seed: int = 0, shuffle: bool = True,
                 rank: int = 0, world_size: int = 1, drop_last: bool = False):
        if not 0 <= rank < world_size:
            raise DataError(f"rank {rank} is not in [0, world_size={world_size})")
        if len(starts) == 0:
            raise DataError(f"no window of slice_len={slice_len}: every scene is shorter")
        self.starts = torch.as_tensor(starts, dtype=torch.int64)
        self.slice_len, self.seed, self.shuffle = int(slice_len), int(seed), bool(shuffle)
        self.rank, self.world_size, self.drop_last = int(rank), int(world_size), bool(drop_last)
        self.epoch, self.cursor = 0, 0
        self._ran_out = False
        self._order = self.epoch_windows(0)

    @property
    def num_windows(self) -> int:
        return len(self.starts)

    def epoch_order(self, epoch: int) -> torch.Tensor:
        """Every rank's window ids for ``epoch`` in visiting order (before the ranks split them)."""
        if self.shuffle:
            return torch.randperm(self.num_windows, generator=torch.Generator().manual_seed(self.seed * 1_000_003 + epoch))
        return torch.arange(self.num_windows)

    def epoch_windows(self, epoch: int) -> torch.Tensor:
        """This rank's window ids for ``epoch``, in visiting order."""
        perm = self.epoch_order(epoch)
        w = len(perm)
        if self.world_size > 1:
            total = -(-w // self.world_size) * self.world_size
            perm = torch.cat([perm, perm[: total - w]]) if total > w else perm
            perm = perm[self.rank::self.world_size]
        return perm

    def batches_per_epoch(self, windows_per_batch: int) -> int:
        n = len(self._order)
        return n // windows_per_batch if self.drop_last else -(-n // windows_per_batch)

    def sample(self, storage: Storage, batch_size: int) -> tuple[torch.Tensor, dict]:
        if batch_size % self.slice_len:
            raise DataError(f"replay-buffer batch_size {batch_size} (frames) must be a multiple of "
                            f"slice_len {self.slice_len}")
        b = batch_size // self.slice_len
        if self.drop_last and len(self._order) < b:
            raise DataError(f"drop_last with {len(self._order)} windows per epoch < batch of {b} windows")
        ids = self._order[self.cursor:self.cursor + b]
        self.cursor += len(ids)
        left = len(self._order) - self.cursor
        if left == 0 or (self.drop_last and left < b):
            self._ran_out = True
            self.epoch += 1
            self.cursor = 0
            self._order = self.epoch_windows(self.epoch)
        else:
            self._ran_out = False
        index = self.starts[ids][:, None] + torch.arange(self.slice_len)[None, :]
        return index, {"window": ids}

    @property
    def ran_out(self) -> bool:
        return self._ran_out

    @ran_out.setter
    def ran_out(self, value: bool) -> None:
        self._ran_out = bool(value)

    def state_dict(self) -> dict[str, Any]:
        return {"epoch": self.epoch, "cursor": self.cursor, "seed": self.seed, "num_windows": self.num_windows,
                "rank": self.rank, "world_size": self.world_size, "slice_len": self.slice_len}

    def load_state_dict(self, state_dict: dict[str, Any]) -> None:
        for k in ("num_windows", "world_size", "slice_len"):
            if int(state_dict[k]) != getattr(self, k):
                raise DataError(f"sampler state has {k}={state_dict[k]} but this sampler has "
                                f"{getattr(self, k)}: the data or config changed since the checkpoint")
        self.seed, self.epoch, self.cursor = int(state_dict["seed"]), int(state_dict["epoch"]), int(state_dict["cursor"])
        self._order = self.epoch_windows(self.epoch)
        self._ran_out = False

    def _empty(self) -> None:
        self.epoch, self.cursor, self._ran_out = 0, 0, False
        self._order = self.epoch_windows(0)

    def dumps(self, path) -> None:
        with open(f"{path}/window_sampler.json", "w", encoding="utf-8") as f:
            json.dump(self.state_dict(), f)

    def loads(self, path) -> None:
        with open(f"{path}/window_sampler.json", encoding="utf-8") as f:
            self.load_state_dict(json.load(f))

    def __repr__(self) -> str:
        return (f"WindowSampler(windows={self.num_windows}, slice_len={self.slice_len}, epoch={self.epoch}, "
                f"cursor={self.cursor}, rank={self.rank}/{self.world_size})")


def source_quotas(weights: Sequence[float], total: int) -> list[int]:
    """Windows per source in an epoch of ``total``: proportional to the weights, largest remainder."""
    w = torch.as_tensor([float(x) for x in weights], dtype=torch.float64)
    exact = w / w.sum() * total
    quota = torch.floor(exact).long()
    short = total - int(quota.sum())
    quota[torch.argsort(-(exact - quota), stable=True)[:short]] += 1
    return quota.tolist()


class WeightedWindowSampler(WindowSampler):
    """Windows of several sources, each drawn at its weight: per epoch ``source_quotas(weights, W)`` of
    the W windows in all, each source's share taken from its own seeded permutations, interleaved."""

    def __init__(self, starts: Sequence[torch.Tensor], weights: Sequence[float], slice_len: int, seed: int = 0,
                 rank: int = 0, world_size: int = 1, drop_last: bool = False):
        if len(starts) != len(weights) or not starts:
            raise DataError(f"{len(starts)} sources but {len(weights)} weights")
        for i, (s, w) in enumerate(zip(starts, weights)):
            if len(s) == 0:
                raise DataError(f"data.sources[{i}] has no window of slice_len={slice_len}: every scene is shorter")
            if not float(w) > 0:
                raise DataError(f"data.sources[{i}].weight must be > 0, got {w!r}")
        self.source_windows = [len(s) for s in starts]
        self.weights = [float(w) for w in weights]
        self.offsets = torch.cumsum(torch.tensor([0, *self.source_windows[:-1]]), 0)
        self.quotas = source_quotas(self.weights, sum(self.source_windows))
        super().__init__(torch.cat([torch.as_tensor(s, dtype=torch.int64) for s in starts]), slice_len, seed=seed,
                         shuffle=True, rank=rank, world_size=world_size, drop_last=drop_last)

    def source_of(self, window_ids: torch.Tensor) -> torch.Tensor:
        """Source index of each window id."""
        return torch.bucketize(window_ids, self.offsets, right=True) - 1

    def epoch_order(self, epoch: int) -> torch.Tensor:
        g = torch.Generator().manual_seed(self.seed * 1_000_003 + epoch)
        parts = []
        for n, quota, offset in zip(self.source_windows, self.quotas, self.offsets.tolist()):
            rounds = [torch.randperm(n, generator=g) for _ in range(-(-quota // n))]
            parts.append(torch.cat([torch.zeros(0, dtype=torch.int64), *rounds])[:quota] + offset)
        order = torch.cat(parts)
        return order[torch.randperm(len(order), generator=g)]

    def state_dict(self) -> dict[str, Any]:
        return {**super().state_dict(), "source_windows": list(self.source_windows), "weights": list(self.weights)}

    def load_state_dict(self, state_dict: dict[str, Any]) -> None:
        for k in ("source_windows", "weights"):
            if list(state_dict.get(k, [])) != getattr(self, k):
                raise DataError(f"sampler state has {k}={state_dict.get(k)} but this sampler has {getattr(self, k)}: "
                                f"data.sources changed since the checkpoint")
        super().load_state_dict(state_dict)


def _mark_window_start(batch: TensorDictBase) -> TensorDictBase:
    """``is_init`` true at each window's first frame (the model resets its state there)."""
    is_init = batch["is_init"].clone()
    is_init[:, 0] = True
    batch["is_init"] = is_init
    return batch


def make_window_buffer(store: FrameStore, scene_ids: Sequence[int], slice_len: int, batch_size: int,
                       seed: int = 0, rank: int = 0, world_size: int = 1, stride: int = 1,
                       shuffle: bool = True, drop_last: bool = False, prefetch: int | None = None) -> ReplayBuffer:
    """A ReplayBuffer over ``store.frames`` whose iteration is one epoch of ``[B, k]`` windows."""
    if batch_size < 1:
        raise DataError(f"train.batch_size must be >= 1, got {batch_size}")
    sampler = WindowSampler(window_starts(store, scene_ids, slice_len, stride), slice_len, seed=seed,
                            shuffle=shuffle, rank=rank, world_size=world_size, drop_last=drop_last)
    return ReplayBuffer(storage=TensorStorage(store.frames), sampler=sampler, batch_size=batch_size * slice_len,
                        transform=_mark_window_start, prefetch=prefetch or None)


def make_source_buffer(store: FrameStore, source_scene_ids: Sequence[Sequence[int]], weights: Sequence[float],
                       slice_len: int, batch_size: int, seed: int = 0, rank: int = 0, world_size: int = 1,
                       stride: int = 1, drop_last: bool = False, prefetch: int | None = None) -> ReplayBuffer:
    """``make_window_buffer`` over several sources of one store, windows drawn at the sources' weights."""
    if batch_size < 1:
        raise DataError(f"train.batch_size must be >= 1, got {batch_size}")
    starts = [window_starts(store, ids, slice_len, stride) for ids in source_scene_ids]
    sampler = WeightedWindowSampler(starts, weights, slice_len, seed=seed, rank=rank, world_size=world_size,
                                    drop_last=drop_last)
    return ReplayBuffer(storage=TensorStorage(store.frames), sampler=sampler, batch_size=batch_size * slice_len,
                        transform=_mark_window_start, prefetch=prefetch or None)
