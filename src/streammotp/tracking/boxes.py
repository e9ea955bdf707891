"""Plain-array views of one frame's detections and of the tracker's output boxes.

Trackers work on these (numpy, unpadded) so the Kalman baseline and the model's online tracker share
the writers and the scene loop. `frame_detections` turns a frame record (docs/KEYS.md) into one.
"""

from __future__ import annotations

from dataclasses import dataclass, field, fields, replace
from typing import Self

import numpy as np


@dataclass
class Boxes:
    """n boxes of one frame, global frame: xyz [n,3] f64, wlh [n,3] f32, yaw [n] f64, vel [n,2] f32 (NaN
    allowed), cls [n] int64 (index into TRACKING_CLASSES), score [n] f32."""

    xyz: np.ndarray
    wlh: np.ndarray
    yaw: np.ndarray
    vel: np.ndarray
    cls: np.ndarray
    score: np.ndarray

    def __len__(self) -> int:
        return int(self.xyz.shape[0])

    def subset(self, keep: np.ndarray) -> Self:
        """The boxes ``keep`` picks (mask or indices) from every per-box field; None stays None, a dict is copied."""
        def pick(value):
            return None if value is None else dict(value) if isinstance(value, dict) else value[keep]

        return replace(self, **{f.name: pick(getattr(self, f.name)) for f in fields(self)})


@dataclass
class Detections(Boxes):
    """The valid detections of one frame (the fields of :class:`Boxes`), and slot [n] int64: the frame
    record's detection slot of each box."""

    slot: np.ndarray

    @staticmethod
    def empty() -> "Detections":
        return Detections(np.zeros((0, 3)), np.zeros((0, 3), np.float32), np.zeros(0), np.zeros((0, 2), np.float32),
                          np.zeros(0, np.int64), np.zeros(0, np.float32), np.zeros(0, np.int64))


@dataclass
class TrackedBoxes(Boxes):
    """What a tracker reports for one frame: n boxes (the fields of :class:`Boxes`) with ids and,
    optionally, K predicted modes.

    track_id [n] int64; `slot` [n] int64 is the detection slot each box came from (-1 = coasted / not a
    detection); modes [n,K,T,2] global xy at t+dt ... t+T*dt and probs [n,K] are None when the tracker does
    not predict.
    """

    track_id: np.ndarray
    slot: np.ndarray
    modes: np.ndarray | None = None
    probs: np.ndarray | None = None
    extra: dict = field(default_factory=dict)


def concat_boxes(a: TrackedBoxes, b: TrackedBoxes) -> TrackedBoxes:
    """The boxes of ``a`` then ``b`` (both with modes and probs)."""
    names = ("xyz", "wlh", "yaw", "vel", "cls", "score", "track_id", "slot", "modes", "probs")
    return TrackedBoxes(**{n: np.concatenate([getattr(a, n), getattr(b, n)]) for n in names})


def _np(x) -> np.ndarray:
    return x.detach().cpu().numpy() if hasattr(x, "detach") else np.asarray(x)


def frame_detections(frame) -> Detections:
    """The masked detections of one frame record (a TensorDict or mapping with batch shape []).

    A frame whose detector has no velocities (``vel_known`` false) gives NaN velocities: unknown, not
    zero, so a tracker does not read a stopped object into every box."""
    mask = _np(frame["det", "mask"] if _has_nested(frame) else frame["det/mask"]).astype(bool)
    get = (lambda k: _np(frame["det", k])) if _has_nested(frame) else (lambda k: _np(frame[f"det/{k}"]))
    slot = np.nonzero(mask)[0].astype(np.int64)
    vel = get("vel")[mask].astype(np.float32)
    known = frame.get("vel_known", None) if hasattr(frame, "get") else None
    if known is not None and not bool(_np(known).reshape(-1)[0]):
        vel = np.full_like(vel, np.nan)
    return Detections(
        xyz=get("xyz")[mask].astype(np.float64),
        wlh=get("wlh")[mask].astype(np.float32),
        yaw=get("yaw")[mask].astype(np.float64),
        vel=vel,
        cls=get("cls")[mask].astype(np.int64),
        score=get("score")[mask].astype(np.float32),
        slot=slot,
    )


def _has_nested(frame) -> bool:
    try:
        frame["det", "mask"]
        return True
    except (KeyError, TypeError):
        return False
