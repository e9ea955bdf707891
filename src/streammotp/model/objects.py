"""The boxes of one side of the association (proposals or tracklets), read from a frame TensorDict."""

from dataclasses import dataclass

import torch
from tensordict import TensorDictBase
from torch import Tensor


@dataclass
class Objects:
    """Boxes of ``B`` frames, ``S`` slots each. Poses and times stay float64 (global)."""

    mask: Tensor   # bool [B, S]
    xy: Tensor     # float64 [B, S, 2]
    yaw: Tensor    # float64 [B, S]
    t: Tensor      # float64 [B, S], seconds since scene start
    wlh: Tensor    # float32 [B, S, 3]
    vel: Tensor    # float32 [B, S, 2], global frame
    cls: Tensor    # int64 [B, S]
    score: Tensor  # float32 [B, S]

    def take(self, idx: Tensor) -> "Objects":
        """The slots ``idx [B, S']`` of every field (see :func:`valid_slots`)."""
        return Objects(**{f: take_slots(getattr(self, f), idx) for f in self.__dataclass_fields__})

    @property
    def pose(self) -> Tensor:
        """``[B, S, 3]`` float64 (x, y, yaw)."""
        return torch.cat([self.xy, self.yaw.unsqueeze(-1)], dim=-1)


def _get(td: TensorDictBase, prefix: str, name: str) -> Tensor:
    try:
        return td.get((prefix, name))
    except KeyError:
        raise KeyError(f"model input is missing key {prefix}/{name} (see docs/KEYS.md)") from None


def read_objects(td: TensorDictBase, prefix: str) -> Objects:
    """Read ``det/*`` (time = the frame's ``timestamp``) or ``trk/*`` (time = ``trk/t``)."""
    mask = _get(td, prefix, "mask")
    f64 = torch.float64
    if prefix == "det":
        t = td.get("timestamp").to(f64).unsqueeze(-1).expand(mask.shape)
    else:
        t = _get(td, prefix, "t").to(f64)
    return Objects(
        mask=mask.bool(),
        xy=_get(td, prefix, "xyz")[..., :2].to(f64),
        yaw=_get(td, prefix, "yaw").to(f64),
        t=t,
        wlh=_get(td, prefix, "wlh").float(),
        vel=_get(td, prefix, "vel").float(),
        cls=_get(td, prefix, "cls").long(),
        score=_get(td, prefix, "score").float(),
    )


def valid_slots(mask: Tensor) -> Tensor | None:
    """``[B, S']`` indices of the valid slots of ``mask [B, S]``, in slot order, padded with invalid
    ones to the largest valid count ``S'`` of the batch (at least 1); None when that is ``S`` already.

    The model runs on these compacted slots: padding costs nothing and changes no output (every
    masked slot's outputs are zeros, its plan entries -inf), so online frames padded to a fixed
    capacity cost what their real objects cost."""
    s = mask.shape[1]
    keep = max(int(mask.sum(1).max()), 1) if mask.numel() else 1
    if keep >= s:
        return None
    return torch.argsort((~mask).to(torch.int8), dim=1, stable=True)[:, :keep]


def take_slots(x: Tensor, idx: Tensor) -> Tensor:
    """Rows ``idx [B, S']`` of ``x [B, S, ...]`` -> ``[B, S', ...]``."""
    return torch.gather(x, 1, idx.view(*idx.shape, *([1] * (x.dim() - 2))).expand(*idx.shape, *x.shape[2:]))


def scatter_slots(x: Tensor, idx: Tensor | None, slots: int, fill: float = 0.0) -> Tensor:
    """Inverse of :func:`take_slots`: ``x [B, S', ...]`` placed at rows ``idx`` of a ``[B, slots, ...]``
    tensor filled with ``fill`` (``idx=None``: ``x`` as is)."""
    if idx is None:
        return x
    out = x.new_full((x.shape[0], slots, *x.shape[2:]), fill)
    return out.scatter(1, idx.view(*idx.shape, *([1] * (x.dim() - 2))).expand_as(x), x)
