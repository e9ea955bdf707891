"""Epochs of training windows from the data package's replay buffer (``make_window_buffer``).

``WindowBatches.iterate(epoch, start)`` positions the without-replacement ``WindowSampler`` at
``(epoch, start batch)`` explicitly, so an epoch capped by ``train.steps_per_epoch`` and a resume in
the middle of an epoch both continue from exactly the right window.
"""

from __future__ import annotations

from collections.abc import Iterator

from tensordict import TensorDictBase


class WindowBatches:
    """``len`` = batches per epoch on this rank; ``iterate`` yields ``[B, k]`` window TensorDicts."""

    def __init__(self, buffer, windows_per_batch: int):
        self.buffer = buffer
        self.sampler = buffer.sampler
        self.windows_per_batch = int(windows_per_batch)

    def __len__(self) -> int:
        return self.sampler.batches_per_epoch(self.windows_per_batch)

    def _seek(self, epoch: int, start: int) -> None:
        state = self.sampler.state_dict()
        state.update(epoch=int(epoch), cursor=int(start) * self.windows_per_batch)
        self.sampler.load_state_dict(state)

    def iterate(self, epoch: int, start: int = 0) -> Iterator[TensorDictBase]:
        self._seek(epoch, start)
        for _ in range(start, len(self)):
            yield self.buffer.sample()

    def state_dict(self) -> dict:
        return self.sampler.state_dict()

    def load_state_dict(self, state: dict) -> None:
        self.sampler.load_state_dict(state)
