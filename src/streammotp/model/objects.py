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
