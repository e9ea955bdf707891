"""Kalman baseline on plain arrays: id continuity through gaps, CV/CTRV futures, association gates."""

import numpy as np
import pytest

from streammotp.config_types import build
from streammotp.tracking.boxes import Detections
from streammotp.tracking.kalman import KalmanConfig, KalmanTracker
from streammotp.tracking.motion import MotionMode, rollout_modes


def _dets(xy, cls, vel=None, score=None):
    n = len(xy)
    xyz = np.zeros((n, 3))
    xyz[:, :2] = xy
    vel = np.zeros((n, 2), np.float32) if vel is None else np.asarray(vel, np.float32)
    yaw = np.arctan2(vel[:, 1], vel[:, 0]).astype(np.float64)
    return Detections(xyz, np.ones((n, 3), np.float32), yaw, vel, np.asarray(cls, np.int64),
                      np.full(n, 0.9, np.float32) if score is None else np.asarray(score, np.float32),
                      np.arange(n))


def _crossing_scene(gap_frames=(), steps=20, dt=0.5):
    """Three cars moving at 10 m/s, 4 m apart laterally; car 0 is missed during gap_frames."""
    v = np.array([[10.0, 0.0], [10.0, 0.0], [-8.0, 0.0]])
    p0 = np.array([[0.0, 0.0], [0.0, 4.0], [100.0, 8.0]])
    frames = []
    for t in range(steps):
        xy = p0 + v * t * dt
        keep = [i for i in range(3) if not (i == 0 and t in gap_frames)]
        frames.append((t * dt, _dets(xy[keep], [0] * len(keep), v[keep]), keep))
    return frames


def _ids_of_object(tracker, frames, obj):
    ids = []
    for t, det, keep in frames:
        out = tracker.step(det, t)
        if obj in keep:
            slot = keep.index(obj)
            hit = np.nonzero(out.slot == slot)[0]
            ids.append(int(out.track_id[hit[0]]) if hit.size else None)
    return ids


def test_ids_constant_without_gaps():
    trk = KalmanTracker(KalmanConfig(min_hits=1, max_age=2))
    for obj in range(3):
        trk.reset()
        ids = _ids_of_object(trk, _crossing_scene(), obj)
        assert None not in ids and len(set(ids)) == 1


def test_gap_needs_max_age():
    frames = _crossing_scene(gap_frames=(8, 9, 10))
    kept = _ids_of_object(KalmanTracker(KalmanConfig(max_age=3)), frames, 0)
    assert len(set(kept)) == 1
    broken = _ids_of_object(KalmanTracker(KalmanConfig(max_age=1)), frames, 0)
    assert len(set(broken)) == 2


def test_association_is_per_class_and_gated():
    trk = KalmanTracker(KalmanConfig(max_age=0))
    trk.step(_dets([[0, 0]], [0]), 0.0)
    out = trk.step(_dets([[0.1, 0]], [6]), 0.5)  # same place, other class: a new track
    assert out.track_id.tolist() == [1]
    out = trk.step(_dets([[0.1, 0], [50, 50]], [6, 6]), 1.0)
    assert out.track_id.tolist() == [1, 2]


def test_min_hits_suppresses_tentative_tracks():
    trk = KalmanTracker(KalmanConfig(min_hits=3, max_age=2))
    seen = [len(trk.step(_dets([[0, 0]], [0]), 0.0))]
    trk.step(_dets([[0, 0]], [0]), 0.5)
    trk.step(_dets([[0, 0]], [0]), 1.0)
    # frames before min_hits report everything (AB3DMOT's start-of-sequence rule)
    assert seen == [1]
    out = trk.step(_dets([[0, 0], [30, 30]], [0, 0]), 1.5)
    assert out.track_id.tolist() == [0]  # the newborn at (30, 30) has 1 hit < 3


def test_cv_and_ctrv_modes_follow_their_motion():
    dt, steps = 0.5, 12
    cv = MotionMode(0.0, 0.0, 1.0, 0.5)
    ctrv = MotionMode(1.0, 0.0, 1.0, 0.5)
    omega, speed, r = 0.3, 6.0, 20.0
    modes, probs = rollout_modes(np.array([[r, 0.0]]), np.array([speed]), np.array([np.pi / 2]),
                                 np.array([omega]), [cv, ctrv], steps, dt)
    t = dt * np.arange(1, steps + 1)
    circle = np.stack([r * np.cos(omega * t), r * np.sin(omega * t)], -1)  # radius v / omega = 20
    line = np.stack([np.full_like(t, r), speed * t], -1)
    assert np.abs(modes[0, 0] - line).max() < 1e-9
    assert np.abs(modes[0, 1] - circle).max() < 0.05
    assert probs.tolist() == [[0.5, 0.5]]


def test_turning_track_gets_a_turn_rate():
    trk = KalmanTracker(KalmanConfig(max_age=1), horizon_steps=6)
    omega, speed, r = 0.25, 5.0, 20.0
    for i in range(12):
        a = omega * 0.5 * i
        xy = [[r * np.cos(a), r * np.sin(a)]]
        v = [[-speed * np.sin(a), speed * np.cos(a)]]
        out = trk.step(_dets(xy, [0], v), 0.5 * i)
    assert trk.omega[0] == pytest.approx(omega, abs=0.05)
    a = omega * 0.5 * (11 + np.arange(1, 7))
    future = np.stack([r * np.cos(a), r * np.sin(a)], -1)
    ctrv_err = np.linalg.norm(out.modes[0, 0] - future, axis=-1).max()
    cv_err = np.linalg.norm(out.modes[0, 1] - future, axis=-1).max()
    assert ctrv_err < 0.5 < cv_err


def test_config_rejects_unknown_class():
    with pytest.raises(ValueError, match="barrier"):
        build(KalmanConfig, {"match_distance": {"barrier": 1.0}}, "eval.kalman")
