"""What the ego's sensors see of a scene: which objects are annotated, how much of each is visible
from the lidar (ray casting against other objects and buildings, in bird's-eye view), and the lidar /
radar point counts that follow. Fully hidden boxes get 0 points, as in nuScenes.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from streammotp.nusc.geometry import wrap_angle
from streammotp.world.config import EgoConfig, LidarConfig
from streammotp.world.scene import SceneData

# sample points on a box footprint, in units of (half length, half width)
_FOOTPRINT = np.array([[0, 0], [0.9, 0.9], [0.9, -0.9], [-0.9, 0.9], [-0.9, -0.9],
                       [0.9, 0], [-0.9, 0], [0, 0.9], [0, -0.9]], dtype=np.float64)


@dataclass
class Sensed:
    annotated: np.ndarray     # [N, T] bool: the object has an annotation in this keyframe
    visible: np.ndarray       # [N, T] visible fraction of the footprint from the lidar, 0..1
    num_lidar: np.ndarray     # [N, T] int
    num_radar: np.ndarray     # [N, T] int
    visibility: np.ndarray    # [N, T] nuScenes visibility level 1..4


def _segments_hit_boxes(p0: np.ndarray, p1: np.ndarray, centre: np.ndarray, yaw: np.ndarray,
                        half: np.ndarray) -> np.ndarray:
    """Whether segments p0 -> p1 [R, 2] cross oriented boxes (centre [B, 2], yaw [B], half [B, 2] =
    half length, half width) strictly before their end; returns [R, B]."""
    c, s = np.cos(yaw), np.sin(yaw)
    def to_box(p):  # [R, B, 2] in each box's frame
        d = p[:, None, :] - centre[None]
        return np.stack([d[..., 0] * c + d[..., 1] * s, -d[..., 0] * s + d[..., 1] * c], axis=-1)
    a, b = to_box(p0), to_box(p1)
    d = b - a
    with np.errstate(divide="ignore", invalid="ignore"):
        inv = 1.0 / d
        t1 = (-half[None] - a) * inv
        t2 = (half[None] - a) * inv
    lo = np.where(np.isnan(t1), -np.inf, np.minimum(t1, t2))
    hi = np.where(np.isnan(t2), np.inf, np.maximum(t1, t2))
    # a zero direction component: inside the slab -> unconstrained, outside -> never
    zero = d == 0
    inside = np.abs(a) <= half[None]
    lo = np.where(zero, np.where(inside, -np.inf, np.inf), lo)
    hi = np.where(zero, np.where(inside, np.inf, -np.inf), hi)
    t_in = np.maximum(lo[..., 0], lo[..., 1])
    t_out = np.minimum(hi[..., 0], hi[..., 1])
    return (t_in < t_out) & (t_out > 0.0) & (t_in < 0.98)


def sense(scene: SceneData, lidar: LidarConfig, ego: EgoConfig, annotation_range_m: float,
          rng: np.random.Generator) -> Sensed:
    N, T = scene.xy.shape[:2]
    dist = np.linalg.norm(scene.xy - scene.ego_xy[None], axis=-1)          # [N, T]
    in_range = dist < annotation_range_m
    annotated = np.zeros((N, T), bool)
    any_r = in_range.any(axis=1)
    first = np.argmax(in_range, axis=1)
    last = T - 1 - np.argmax(in_range[:, ::-1], axis=1)
    tt = np.arange(T)[None]
    annotated[any_r] = ((tt >= first[:, None]) & (tt <= last[:, None]))[any_r]

    visible = np.zeros((N, T))
    half = scene.size[:, [1, 0]] / 2.0                                      # [N, 2] half l, half w
    heights = scene.size[:, 2]
    occl_ok = heights[None, :] >= lidar.occluder_height_frac * np.minimum(heights[:, None], 1.8)  # [tgt, occ]
    b = scene.buildings
    if len(b):
        b_centre = b.mean(axis=1)
        e1, e2 = b[:, 1] - b[:, 0], b[:, 3] - b[:, 0]
        b_yaw = np.arctan2(e1[:, 1], e1[:, 0])
        b_half = np.stack([np.linalg.norm(e1, axis=1), np.linalg.norm(e2, axis=1)], axis=1) / 2
    for t in range(T):
        idx = np.nonzero(annotated[:, t])[0]
        if len(idx) == 0:
            continue
        ey = scene.ego_yaw[t]
        sensor = scene.ego_xy[t] + ego.lidar_forward_m * np.array([np.cos(ey), np.sin(ey)])
        cen, yaw, hh = scene.xy[idx, t], scene.yaw[idx, t], half[idx]
        c, s = np.cos(yaw)[:, None], np.sin(yaw)[:, None]
        lx, ly = _FOOTPRINT[None, :, 0] * hh[:, :1], _FOOTPRINT[None, :, 1] * hh[:, 1:]
        pts = np.stack([cen[:, :1] + lx * c - ly * s, cen[:, 1:] + lx * s + ly * c], axis=-1)  # [A, 9, 2]
        rays_end = pts.reshape(-1, 2)
        rays_start = np.broadcast_to(sensor, rays_end.shape)
        A = len(idx)
        # objects occlude as angular sectors beyond their nearest footprint point (cheap, and objects
        # are small next to their range); buildings below are tested exactly.
        rel = pts - sensor                                                     # [A, 9, 2]
        rng_pts = np.hypot(rel[..., 0], rel[..., 1])
        ang = np.arctan2(rel[..., 1], rel[..., 0])
        centre_ang = ang[:, 0]
        delta = wrap_angle(ang - centre_ang[:, None])
        lo, hi = delta.min(axis=1), delta.max(axis=1)
        near = rng_pts.min(axis=1)
        d_ray = wrap_angle(ang.reshape(-1)[:, None] - centre_ang[None, :])      # [A*9, A]
        hit = (d_ray > lo[None]) & (d_ray < hi[None]) & (rng_pts.reshape(-1)[:, None] > near[None] + 0.3)
        hit = hit.reshape(A, 9, A)
        mask = occl_ok[np.ix_(idx, idx)].copy()
        np.fill_diagonal(mask, False)
        blocked = (hit & mask[:, None, :]).any(axis=2)
        if len(b):
            near_b = np.linalg.norm(b_centre - sensor, axis=1) < annotation_range_m + 150
            if near_b.any():
                hb = _segments_hit_boxes(rays_start, rays_end, b_centre[near_b], b_yaw[near_b], b_half[near_b])
                blocked |= hb.any(axis=1).reshape(A, 9)
        visible[idx, t] = 1.0 - blocked.mean(axis=1)

    # lidar points ~ visible projected area / d^2
    rel = scene.xy - scene.ego_xy[None]
    bearing = np.arctan2(rel[..., 1], rel[..., 0])
    alpha = scene.yaw - bearing
    w, l, h = scene.size[:, 0:1], scene.size[:, 1:2], scene.size[:, 2:3]
    area = (l * np.abs(np.sin(alpha)) + w * np.abs(np.cos(alpha))) * h + 0.3 * l * w
    d2 = np.maximum(dist, 2.0) ** 2
    lam = visible * lidar.points_per_m2_at_10m * 100.0 * area / d2
    num_lidar = rng.poisson(np.minimum(lam, 1e5))
    num_lidar = np.where(visible > 0, np.maximum(num_lidar, (visible > 0.3) & (dist < 30)), 0)
    is_vehicle = np.asarray([c.startswith("vehicle.") for c in scene.category], bool)[:, None]
    lam_r = np.where(is_vehicle, lidar.radar_points_vehicle, 0.2) * visible * np.exp(-dist / lidar.radar_range_m)
    num_radar = np.where(visible > 0, rng.poisson(lam_r), 0)
    visibility = np.digitize(visible, [0.4, 0.6, 0.8], right=True) + 1
    num_lidar = np.where(annotated, num_lidar, 0)
    num_radar = np.where(annotated, num_radar, 0)
    return Sensed(annotated=annotated, visible=visible, num_lidar=num_lidar.astype(np.int64),
                  num_radar=num_radar.astype(np.int64), visibility=visibility.astype(np.int64))
