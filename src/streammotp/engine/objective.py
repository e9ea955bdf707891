"""One training window = one forward: the model streams through k frames, losses over all of them.

``WindowObjective(model)(window [B, k], keep_prob)`` returns ``{"loss", "loss_track", "loss_pred",
"assoc_correct", "assoc_total"}`` (``loss`` differentiable, gradients through all k steps; the rest
detached). Wrapping the whole window in this module's ``forward`` is what lets DDP see exactly one
forward per backward.

``train.memory_warmup`` decides the memory before the window's first frame:

- ``none`` (default, the paper's reading): every training slice starts with an empty state, so a
  slice of k frames can only remember k-1 frames and the paper's slice x memory comparison
  (Table 'Slice/Mem') keeps its meaning.
- ``burn_in`` (extension): the model first runs without gradients over the ``burn_in_frames``
  frames of the scene that precede the window (fewer at a scene start), and the window starts from
  that state (``is_init`` cleared at its first frame unless it is the scene's first frame).
"""

from __future__ import annotations

import torch
from tensordict import TensorDictBase
from torch import nn

from streammotp.engine.assoc_metrics import association_counts


class WindowObjective(nn.Module):
    def __init__(self, model: nn.Module, memory_warmup: str = "none", burn_in_frames: int = 4,
                 frames: TensorDictBase | None = None, own_birth_score: float = 0.3, own_max_age: int = 3):
        super().__init__()
        if memory_warmup not in ("none", "burn_in"):
            raise ValueError(f"train.memory_warmup={memory_warmup!r}; expected none or burn_in")
        if memory_warmup == "burn_in" and frames is None:
            raise ValueError("train.memory_warmup=burn_in needs the frame store (preceding frames)")
        self.model = model
        self.memory_warmup = memory_warmup
        self.burn_in_frames = int(burn_in_frames)
        self._frames = frames  # not a submodule: the memmap frame store [num_frames]
        self.own_birth_score, self.own_max_age = float(own_birth_score), int(own_max_age)

    def model_state_dict(self) -> dict:
        return self.model.state_dict()

    def load_model_state_dict(self, state: dict) -> None:
        self.model.load_state_dict(state)

    def _burn_in(self, window: TensorDictBase, keep_prob: float | None) -> TensorDictBase:
        """Window with ``state`` set from a gradient-free pass over the preceding frames."""
        from streammotp.model.streaming import final_state

        w = self.burn_in_frames
        row0 = window.get("sample_idx")[:, 0].long().cpu()
        first = row0 - window.get("frame_idx")[:, 0].long().cpu()
        idx = torch.maximum(row0[:, None] - w + torch.arange(w)[None, :], first[:, None])
        prefix = self._frames[idx.reshape(-1)].reshape(*idx.shape).to(window.device)
        prefix.set("is_init", (idx == first[:, None]).unsqueeze(-1).to(window.device))
        with torch.no_grad():
            state = final_state(self.model, prefix, keep_prob)
        window = window.clone(recurse=False)
        is_init = window.get("is_init").clone()
        is_init[:, 0] = (window.get("frame_idx")[:, 0] == 0).reshape(-1, *is_init.shape[2:])
        window.set("is_init", is_init)
        k = window.batch_size[1]
        window.set("state", state.unsqueeze(1).expand(state.batch_size[0], k).clone())
        return window

    def forward(self, window: TensorDictBase, keep_prob: float | None = None,
                own_prob: float = 0.0) -> dict[str, torch.Tensor]:
        from streammotp.model import window_loss
        from streammotp.model.losses import tracklet_labels
        from streammotp.model.streaming import OwnAssociation

        if self.memory_warmup == "burn_in":
            window = self._burn_in(window, keep_prob)
        losses, out = window_loss(self.model, window, keep_prob, own_prob,
                                  OwnAssociation(self.own_birth_score, self.own_max_age))
        with torch.no_grad():
            correct, total = association_counts(
                out.get(("out", "log_plan")), out.get(("trk", "mask")).bool(), out.get(("det", "mask")).bool(),
                tracklet_labels(out), out.get(("det", "gt_inst")).long())
        return {**losses, "assoc_correct": correct.float(), "assoc_total": total.float()}

