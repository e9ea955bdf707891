"""A constant-velocity motion prior for the predictor (extension, ``model.motion_prior=cv``).

The decoder's modes become residuals over the path the agent would take at constant velocity, so a
mode that learns nothing is a CV guess, not an arbitrary anchor: the most probable mode cannot fall
behind physics for lack of training. The velocity is the detector's where it reports velocities
(``vel_known``); otherwise it comes from the track: for a tracklet, its own history (oldest to newest
box); for a proposal, the association-weighted mean over tracklets of the average of that history
velocity and the displacement from the tracklet's box to the proposal. A proposal no tracklet claims
(a birth) gets zero velocity there. All velocities are global float64 and detached: the prior is an
input, not a path for gradients into the association.
"""

import torch
from torch import Tensor

from .geo_affinity import history_velocity
from .geometry import rotate
from .objects import Objects


def tracklet_velocity(trk: Objects, vel_known: Tensor, hist_xy: Tensor, hist_t: Tensor, hist_mask: Tensor) -> Tensor:
    """``[B, M, 2]``: the detector's velocity of the tracklet's box where known, else its history's."""
    own = history_velocity(trk, hist_xy, hist_t, hist_mask)
    return torch.where(vel_known[:, None, None], trk.vel.to(torch.float64), own)


def proposal_velocity(det: Objects, trk: Objects, assoc: Tensor, vel_known: Tensor, trk_vel: Tensor,
                      dt: float) -> Tensor:
    """``[B, N, 2]`` velocity of each proposal: the detector's where known, else from the tracks
    (``assoc [B, M, N]``: plan probabilities or 0/1 matches; ``trk_vel [B, M, 2]``)."""
    gap = (det.t.unsqueeze(1) - trk.t.unsqueeze(2)).clamp_min(dt / 2).unsqueeze(-1)  # [B, M, N, 1]
    disp = (det.xy.unsqueeze(1) - trk.xy.unsqueeze(2)) / gap
    est = 0.5 * (disp + trk_vel.unsqueeze(2))
    a = (assoc.detach().to(torch.float64) * trk.mask.unsqueeze(-1)).unsqueeze(-1)
    from_tracks = (a * est).sum(1)
    return torch.where(vel_known[:, None, None], det.vel.to(torch.float64), from_tracks)


def cv_path(velocity: Tensor, yaw: Tensor, steps: int, dt: float, shrink: float | None = None) -> Tensor:
    """The CV path in each agent's frame, ``[B, A, steps, 2]`` float32: step s is (s+1) dt ahead. With
    ``shrink`` (m/s) the velocity ``[B, A, 2]`` is scaled by |v|^2 / (|v|^2 + shrink^2) first: speeds of the
    order of a detector's velocity noise (a parked car's) shrink towards zero, fast ones barely change."""
    v = velocity.detach().to(torch.float64)
    if shrink is not None:
        speed2 = v.square().sum(-1, keepdim=True)
        v = v * speed2 / (speed2 + shrink ** 2)
    v = rotate(v, -yaw.to(torch.float64))
    t = dt * torch.arange(1, steps + 1, dtype=torch.float64, device=v.device)
    return (v.unsqueeze(-2) * t[:, None]).float()


def prior_endpoints(frames, future_len: int, dt: float, shrink: float | None = None, chunk: int = 64) -> Tensor:
    """The CV prior's endpoint (agent frame, step ``future_len``) of every detection slot of stored
    frame records ``frames [F]``, ``[F, N, 2]``, with the GT association standing in for the plan
    (what the residual anchors are fitted on)."""
    from .losses import gt_association, tracklet_labels
    from .objects import read_objects

    out = []
    for a in range(0, frames.shape[0], chunk):
        td = frames[a:a + chunk]
        det, trk = read_objects(td, "det"), read_objects(td, "trk")
        b = det.mask.shape[0]
        known = td.get("vel_known", None)
        known = torch.ones(b, dtype=torch.bool) if known is None else known.reshape(b).bool()
        hist = [td.get(("trk", k)) for k in ("hist_xy", "hist_t", "hist_mask")]
        trk_vel = tracklet_velocity(trk, known, hist[0].to(torch.float64), hist[1].to(torch.float64), hist[2].bool())
        assoc = gt_association(tracklet_labels(td), trk.mask, td.get(("det", "gt_inst")).long(), det.mask)[:, :-1, :-1]
        v = proposal_velocity(det, trk, assoc, known, trk_vel, dt)
        out.append(cv_path(v, det.yaw, future_len, dt, shrink)[..., -1, :])
    return torch.cat(out) if out else torch.zeros(0, frames.get(("det", "mask")).shape[-1], 2)
