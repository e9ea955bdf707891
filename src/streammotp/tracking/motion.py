"""Constant-velocity / constant-turn-rate futures: the Kalman baseline's K prediction modes."""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np


@dataclass(frozen=True)
class MotionMode:
    """One future hypothesis: heading rate = omega * omega_scale + omega_offset, speed * speed_scale.

    omega_scale=0, omega_offset=0 is constant velocity (CV); omega_scale=1 is constant turn rate (CTRV).
    """

    omega_scale: float
    omega_offset: float
    speed_scale: float
    prob: float


def rollout_modes(xy: np.ndarray, speed: np.ndarray, heading: np.ndarray, omega: np.ndarray,
                  modes: list[MotionMode], steps: int, dt: float, substeps: int = 4) -> tuple[np.ndarray, np.ndarray]:
    """Integrate each mode from every agent's current state.

    xy [n,2], speed/heading/omega [n]. Returns modes [n,K,T,2] (global xy at t+dt ... t+T*dt) and
    probs [n,K] (normalised to sum 1).
    """
    n, k = xy.shape[0], len(modes)
    out = np.zeros((n, k, steps, 2))
    if n == 0 or k == 0:
        return out, np.zeros((n, k))
    om = np.stack([omega * m.omega_scale + m.omega_offset for m in modes], axis=1)
    sp = np.stack([speed * m.speed_scale for m in modes], axis=1)
    h = dt / substeps
    # heading at the midpoint of every substep, shape [n, K, T*substeps]
    t_mid = (np.arange(steps * substeps) + 0.5) * h
    psi = heading[:, None, None] + om[:, :, None] * t_mid[None, None, :]
    dx = sp[:, :, None] * h * np.cos(psi)
    dy = sp[:, :, None] * h * np.sin(psi)
    cx = np.cumsum(dx, axis=-1)[:, :, substeps - 1::substeps]
    cy = np.cumsum(dy, axis=-1)[:, :, substeps - 1::substeps]
    out[..., 0] = xy[:, None, None, 0] + cx
    out[..., 1] = xy[:, None, None, 1] + cy
    p = np.asarray([m.prob for m in modes], dtype=np.float64)
    p = p / p.sum()
    return out, np.broadcast_to(p, (n, k)).copy()
