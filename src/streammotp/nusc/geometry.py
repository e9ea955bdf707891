"""Quaternion <-> yaw in the nuScenes convention (quaternions are [w, x, y, z]), and the match distance."""

import numpy as np

MATCH_DIST_M = 2.0
"""Centre distance (metres) within which a box matches a GT box: the nuScenes 2 m threshold, used for the
model's input association, the prediction metrics' box matching and the detector realism figures."""


def yaw_to_quaternion(yaw: np.ndarray | float) -> np.ndarray:
    """Rotation about z as [w, x, y, z]; shape (..., 4)."""
    half = 0.5 * np.asarray(yaw, dtype=np.float64)
    return np.stack([np.cos(half), np.zeros_like(half), np.zeros_like(half), np.sin(half)], axis=-1)


def quaternion_to_yaw(q: np.ndarray) -> np.ndarray:
    """Yaw of [w, x, y, z] quaternions, equal to pyquaternion's ``yaw_pitch_roll[0]``; shape (...)."""
    q = np.asarray(q, dtype=np.float64)
    w, x, y, z = q[..., 0], q[..., 1], q[..., 2], q[..., 3]
    return np.arctan2(2.0 * (w * z + x * y), 1.0 - 2.0 * (y * y + z * z))


def wrap_angle(a: np.ndarray | float) -> np.ndarray:
    """Angle wrapped to [-pi, pi)."""
    return (np.asarray(a) + np.pi) % (2.0 * np.pi) - np.pi
