"""The non-learned baseline: AB3DMOT-style 3D constant-velocity Kalman tracker + CV/CTRV futures.

State per track: [x, y, z, vx, vy, vz] (global frame), white-acceleration process noise, measurement
the detection centre (and, optionally, the detector's velocity). Association per class by Hungarian
matching between the predicted tracks and the detections, gated per class, on one of:

- ``center``: 2D centre distance < ``match_distance`` (the baseline as it was);
- ``giou_bev``: generalized IoU of the footprints of the predicted box (KF centre, last size and yaw)
  and the detection > ``giou_min`` (AB3DMOT's association, in bird's-eye view); a box-overlap measure
  scales with the object, and still matches a track born without velocity to its next detection a car
  length ahead;
- ``mahalanobis``: distance in standard deviations of the KF's predicted position < ``mahalanobis_gate``
  (Chiu et al.), so a young track's gate is as wide as its velocity is unknown.

``unknown_velocity_speed`` (``center`` only): a track born without a velocity (a detector without
velocities) and not matched since has its gate widened by that class's speed x the frame gap, so its
second detection, a car length ahead, is still its own.

``second_stage_score``: detections below it are matched only to the tracks the others left unmatched
(ByteTrack's two stages), so a weak duplicate never takes a track from a confident detection.
Every gate is one value or one per class. Tracks are vectorised over arrays, so a frame costs a few
small matrix products.
"""

from __future__ import annotations

import numpy as np

from streammotp.nusc.classes import TRACKING_CLASSES
from streammotp.nusc.geometry import wrap_angle
from streammotp.tracking.association import (center_distance, giou, giou_candidates, hungarian_per_class,
                                             mahalanobis)
from streammotp.tracking.boxes import Detections, TrackedBoxes, concat_boxes
from streammotp.tracking.config import KalmanConfig
from streammotp.tracking.motion import rollout_modes


def _class_array(values: dict[str, float]) -> np.ndarray:
    return np.asarray([float(values[c]) for c in TRACKING_CLASSES])


def kalman_preset(name: str) -> dict:
    """The ``eval.kalman`` mapping of the preset conf/eval/kalman/<name>.yaml, every field, as ``motp-eval
    eval/kalman=<name>`` composes it (the schema's defaults, the presets it names, its own values)."""
    from omegaconf import OmegaConf
    from omegaconf.errors import OmegaConfBaseException

    from streammotp.cli_errors import ConfigError
    from streammotp.config_types import config_error_message
    from streammotp.hydra_app import compose
    from streammotp.resources import conf_dir

    presets_dir = conf_dir() / "eval" / "kalman"
    path = presets_dir / f"{name}.yaml"
    if not path.is_file():
        known = sorted(q.stem for q in presets_dir.glob("*.yaml"))
        raise ValueError(f"no Kalman preset {name!r} ({path}); known: {known}")
    try:
        cfg = compose(overrides=[f"eval/kalman={name}"])
    except Exception as err:
        cause = err.__cause__ or err.__context__
        if isinstance(cause, OmegaConfBaseException):  # a value the schema refuses
            raise ConfigError(f"{path}: {config_error_message(cause)}") from None
        raise
    return OmegaConf.to_container(cfg.eval.kalman, resolve=True)


class KalmanTracker:
    """Online tracker over one scene at a time: `reset()` at scene start, `step()` per keyframe."""

    def __init__(self, cfg: KalmanConfig, horizon_steps: int = 12, dt: float = 0.5):
        self.cfg = cfg
        self.horizon_steps = horizon_steps
        self.dt = dt
        self.gate = {"center": _class_array(cfg.match_distance), "mahalanobis": _class_array(cfg.mahalanobis_gate),
                     "giou": 1.0 - _class_array(cfg.giou_min)}  # GIoU as a cost: 1 - GIoU < 1 - giou_min
        self.unknown_speed = None if cfg.unknown_velocity_speed is None else _class_array(cfg.unknown_velocity_speed)
        self.reset()

    def reset(self) -> None:
        self.x = np.zeros((0, 6))
        self.P = np.zeros((0, 6, 6))
        self.ids = np.zeros(0, np.int64)
        self.cls = np.zeros(0, np.int64)
        self.wlh = np.zeros((0, 3), np.float32)
        self.yaw = np.zeros(0)
        self.heading = np.zeros(0)
        self.omega = np.zeros(0)
        self.hits = np.zeros(0, np.int64)
        self.misses = np.zeros(0, np.int64)
        self.score = np.zeros(0, np.float32)
        self.vel_seen = np.zeros(0, bool)  # born with a velocity, or matched since birth
        self.next_id = 0
        self.dt = 0.0
        self.prev_t: float | None = None
        self.frame_count = 0

    @property
    def num_tracks(self) -> int:
        return int(self.ids.shape[0])

    def _predict(self, dt: float) -> None:
        if self.num_tracks == 0 or dt <= 0:
            return
        F = np.eye(6)
        F[0, 3] = F[1, 4] = F[2, 5] = dt
        q = self.cfg.accel_std ** 2
        g = np.array([0.5 * dt * dt, dt])
        Q1 = q * np.outer(g, g)
        Q = np.zeros((6, 6))
        for a in range(3):
            Q[np.ix_([a, a + 3], [a, a + 3])] = Q1
        self.x = self.x @ F.T
        self.P = F @ self.P @ F.T + Q

    def _update(self, ti: np.ndarray, det: Detections) -> None:
        if ti.size == 0:
            return
        cfg = self.cfg
        use_vel = cfg.use_det_velocity
        z = det.xyz
        H = np.zeros((5 if use_vel else 3, 6))
        H[0, 0] = H[1, 1] = H[2, 2] = 1.0
        r = np.full((ti.size, H.shape[0]), cfg.pos_std ** 2)
        if use_vel:
            H[3, 3] = H[4, 4] = 1.0
            v = det.vel.astype(np.float64)
            bad = ~np.isfinite(v)
            z = np.concatenate([z, np.where(bad, 0.0, v)], axis=1)
            r[:, 3:] = np.where(bad, 1e8, cfg.vel_std ** 2)
        P = self.P[ti]
        S = H @ P @ H.T + np.eye(H.shape[0])[None] * r[:, None, :]
        K = P @ H.T @ np.linalg.inv(S)
        innov = z - self.x[ti] @ H.T
        self.x[ti] = self.x[ti] + np.einsum("nij,nj->ni", K, innov)
        self.P[ti] = (np.eye(6)[None] - K @ H) @ P

    def _headings(self, ti: np.ndarray, det_yaw: np.ndarray) -> np.ndarray:
        """Heading of motion: the box yaw (sharper than the lagging KF velocity), flipped by pi when
        it points against the estimated velocity (detector yaw flips); the yaw itself when slow."""
        v = self.x[ti, 3:5]
        spd = np.linalg.norm(v, axis=1)
        from_vel = np.arctan2(v[:, 1], v[:, 0])
        flip = np.abs(wrap_angle(det_yaw - from_vel)) > np.pi / 2
        aligned = wrap_angle(det_yaw + np.where(flip, np.pi, 0.0))
        return np.where(spd >= self.cfg.heading_min_speed, aligned, det_yaw)

    def step(self, det: Detections, t: float) -> TrackedBoxes:
        """Advance to time t (seconds since scene start) with this frame's detections."""
        cfg = self.cfg
        dt = 0.0 if self.prev_t is None else float(t - self.prev_t)
        self.prev_t = float(t)
        self.dt = dt
        self._predict(dt)

        ti, di = self._associate(det)
        matched_det = det.subset(di)
        self._update(ti, matched_det)
        new_heading = self._headings(ti, matched_det.yaw)
        if ti.size and dt > 0:
            rate = wrap_angle(new_heading - self.heading[ti]) / dt
            # a heading jump beyond omega_max is a yaw flip or a slow-speed artefact, not a turn
            rate = np.where(np.abs(rate) <= 2 * cfg.omega_max, rate, 0.0)
            a = cfg.omega_smoothing
            self.omega[ti] = np.clip((1 - a) * self.omega[ti] + a * rate, -cfg.omega_max, cfg.omega_max)
        self.heading[ti] = new_heading
        self.yaw[ti] = matched_det.yaw
        self.wlh[ti] = matched_det.wlh
        self.score[ti] = matched_det.score
        self.hits[ti] += 1
        self.vel_seen[ti] = True
        self.misses += 1
        self.misses[ti] = 0

        # births
        unmatched = np.ones(len(det), bool)
        unmatched[di] = False
        born = np.nonzero(unmatched & (det.score >= cfg.birth_score))[0]
        nb = born.size
        if nb:
            b = det.subset(born)
            x = np.zeros((nb, 6))
            x[:, :3] = b.xyz
            P = np.tile(np.diag([cfg.pos_std ** 2] * 3 + [10.0 ** 2] * 3), (nb, 1, 1))
            ok = np.zeros(nb, bool)
            if cfg.use_det_velocity:
                v = b.vel.astype(np.float64)
                ok = np.isfinite(v).all(axis=1)
                x[ok, 3:5] = v[ok]
                P[ok, 3, 3] = P[ok, 4, 4] = cfg.vel_std ** 2
            self.vel_seen = np.concatenate([self.vel_seen, ok])
            self.x = np.concatenate([self.x, x])
            self.P = np.concatenate([self.P, P])
            self.ids = np.concatenate([self.ids, np.arange(self.next_id, self.next_id + nb)])
            self.next_id += nb
            self.cls = np.concatenate([self.cls, b.cls])
            self.wlh = np.concatenate([self.wlh, b.wlh])
            self.yaw = np.concatenate([self.yaw, b.yaw])
            spd = np.linalg.norm(x[:, 3:5], axis=1)
            from_vel = np.arctan2(x[:, 4], x[:, 3])
            flip = np.abs(wrap_angle(b.yaw - from_vel)) > np.pi / 2
            hd = np.where(spd >= cfg.heading_min_speed, wrap_angle(b.yaw + np.where(flip, np.pi, 0.0)), b.yaw)
            self.heading = np.concatenate([self.heading, hd])
            self.omega = np.concatenate([self.omega, np.zeros(nb)])
            self.hits = np.concatenate([self.hits, np.ones(nb, np.int64)])
            self.misses = np.concatenate([self.misses, np.zeros(nb, np.int64)])
            self.score = np.concatenate([self.score, b.score])

        # which tracks report a box this frame: updated now, confirmed (or the scene just started)
        rows = np.concatenate([ti, np.arange(self.num_tracks - nb, self.num_tracks)])
        src = np.concatenate([di, born])
        confirmed = (self.hits[rows] >= cfg.min_hits) | (self.frame_count < cfg.min_hits)
        rows, src = rows[confirmed], src[confirmed]
        out = self._boxes(rows, det, src)
        if cfg.report_coasted:
            lost = np.flatnonzero((self.misses > 0) & (self.misses <= cfg.max_age) & (self.hits >= cfg.min_hits))
            out = concat_boxes(out, self._coasted(lost))

        # deaths
        alive = self.misses <= cfg.max_age
        if not alive.all():
            for name in ("x", "P", "ids", "cls", "wlh", "yaw", "heading", "omega", "hits", "misses", "score",
                         "vel_seen"):
                setattr(self, name, getattr(self, name)[alive])
        self.frame_count += 1
        return out

    def _cost(self, det: Detections) -> tuple[np.ndarray, np.ndarray]:
        """Track x detection cost [n, m] of ``association`` and its per-class gate (a pair matches below it)."""
        kind = self.cfg.association
        if kind == "center":
            cost = center_distance(self.x[:, :2], det.xyz[:, :2])
            if self.unknown_speed is not None:  # distance scaled so that the class gate reaches gate + speed * dt
                g = self.gate["center"][self.cls]
                cost = cost * (g / (g + ~self.vel_seen * self.unknown_speed[self.cls] * self.dt))[:, None]
            return cost, self.gate["center"]
        if kind == "mahalanobis":
            cov = self.P[:, :2, :2] + np.eye(2)[None] * self.cfg.pos_std ** 2
            return mahalanobis(self.x[:, :2], cov, det.xyz), self.gate["mahalanobis"]
        gate = self.gate["giou"]
        pairs = (self.cls[:, None] == det.cls[None, :]) & giou_candidates(
            self.x[:, :2], self.wlh[:, :2].astype(np.float64), det.xyz, det.wlh[:, :2].astype(np.float64),
            1.0 - gate[self.cls])
        return 1.0 - giou(self.x[:, :2], self.wlh[:, :2], self.yaw, det.xyz[:, :2], det.wlh[:, :2], det.yaw, pairs), gate

    def _associate(self, det: Detections) -> tuple[np.ndarray, np.ndarray]:
        """(track rows, detection rows) matched this frame: one Hungarian pass per class, or two with
        ``second_stage_score`` (confident detections first, the rest against the tracks left over)."""
        cost, gate = self._cost(det)
        if self.cfg.second_stage_score is None:
            return hungarian_per_class(cost, self.cls, det.cls, gate)
        first = np.flatnonzero(det.score >= self.cfg.second_stage_score)
        rest = np.flatnonzero(det.score < self.cfg.second_stage_score)
        t1, d1 = hungarian_per_class(cost[:, first], self.cls, det.cls[first], gate)
        left = np.setdiff1d(np.arange(self.num_tracks), t1)
        t2, d2 = hungarian_per_class(cost[np.ix_(left, rest)], self.cls[left], det.cls[rest], gate)
        return np.concatenate([t1, left[t2]]), np.concatenate([first[d1], rest[d2]])

    def _track_score(self, score: np.ndarray, rows: np.ndarray) -> np.ndarray:
        h = self.cfg.track_score_hits
        return score if h <= 0 else (score * (1.0 - np.exp(-self.hits[rows] / h))).astype(np.float32)

    def _boxes(self, rows: np.ndarray, det: Detections, src: np.ndarray) -> TrackedBoxes:
        x = self.x[rows]
        xyz = det.xyz[src] if self.cfg.report_detection else x[:, :3]
        speed = np.linalg.norm(x[:, 3:5], axis=1)
        modes, probs = rollout_modes(x[:, :2], speed, self.heading[rows], self.omega[rows], self.cfg.modes,
                                     self.horizon_steps, self.dt)
        return TrackedBoxes(
            xyz=np.array(xyz, dtype=np.float64), wlh=self.wlh[rows].copy(), yaw=self.yaw[rows].copy(),
            vel=x[:, 3:5].astype(np.float32), cls=self.cls[rows].copy(),
            score=self._track_score(det.score[src].copy(), rows),
            track_id=self.ids[rows].copy(), slot=det.slot[src].copy(), modes=modes, probs=probs)

    def _coasted(self, rows: np.ndarray) -> TrackedBoxes:
        """Lost tracks at their KF prediction (slot -1: no detection, so no predicted future is written)."""
        x = self.x[rows]
        k = len(self.cfg.modes)
        score = self._track_score(self.score[rows], rows) * self.cfg.coast_score_decay ** self.misses[rows]
        return TrackedBoxes(
            xyz=x[:, :3].astype(np.float64), wlh=self.wlh[rows].copy(), yaw=self.yaw[rows].copy(),
            vel=x[:, 3:5].astype(np.float32), cls=self.cls[rows].copy(), score=score.astype(np.float32),
            track_id=self.ids[rows].copy(), slot=np.full(rows.size, -1, np.int64),
            modes=np.zeros((rows.size, k, self.horizon_steps, 2)), probs=np.full((rows.size, k), 1.0 / k))
