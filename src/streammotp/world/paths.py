"""Routes through the town as dense polylines: waypoints with rounded corners (fillets), resampled at a
fixed arc-length step so that a position is just an index into the path.

Vehicles follow lanes (turning at intersections onto the curb lane for right turns and the inner lane
for left turns, changing lanes on long straight stretches); pedestrians follow sidewalks, cross at
intersections and occasionally mid-block.
"""

from __future__ import annotations

from dataclasses import dataclass, field

import numpy as np

from streammotp.world.config import PedestrianConfig, RouteConfig
from streammotp.world.town import Town

STEP_M = 0.5
"""Arc-length spacing of the dense path points."""

CYCLIST_LANE = -1
"""Lane index meaning 'ride along the right edge of the curb lane' (cyclists)."""


@dataclass
class Route:
    points: np.ndarray                        # [P, 2] town-frame xy every STEP_M metres
    start_s: float                            # arc length where the agent starts
    stops: list[tuple[float, int, int, bool]] = field(default_factory=list)
    """Stop lines: (arc length, intersection i, j, travelling along an h road)."""


def _other(axis: str) -> str:
    return "v" if axis == "h" else "h"


def _point(town: Town, axis: str, k: int, along: float, lateral: float) -> tuple[float, float]:
    """Town xy of a point ``along`` road (axis, k) at signed ``lateral`` offset (+ = towards +y / +x)."""
    if axis == "h":
        return along, float(town.ys[k]) + lateral
    return float(town.xs[k]) + lateral, along


def _lane_lateral(town: Town, axis: str, k: int, d: int, lane: int) -> float:
    """Signed lateral coordinate of a lane centre (right-hand traffic)."""
    if lane == CYCLIST_LANE:
        off = town.lanes(axis, k) * town.lane_width - 0.6
    else:
        off = town.lane_offset(min(lane, town.lanes(axis, k) - 1))
    # heading +x -> right is -y; heading +y -> right is +x
    return -d * off if axis == "h" else d * off


def densify(waypoints: np.ndarray, radii: np.ndarray) -> np.ndarray:
    """Round each inner waypoint with its fillet radius and resample at STEP_M; returns [P, 2]."""
    pts = [waypoints[0]]
    n = len(waypoints)
    for b in range(1, n - 1):
        A, B, C = waypoints[b - 1], waypoints[b], waypoints[b + 1]
        u1, u2 = B - A, C - B
        l1, l2 = np.linalg.norm(u1), np.linalg.norm(u2)
        if l1 < 1e-9 or l2 < 1e-9:
            continue
        u1, u2 = u1 / l1, u2 / l2
        cross = u1[0] * u2[1] - u1[1] * u2[0]
        theta = np.arctan2(cross, float(u1 @ u2))
        if abs(theta) < 1e-6 or radii[b] <= 0:
            pts.append(B)
            continue
        t = min(radii[b] * np.tan(abs(theta) / 2), 0.45 * min(l1, l2))
        r = t / np.tan(abs(theta) / 2)
        start = B - t * u1
        normal = np.array([-u1[1], u1[0]]) * np.sign(theta)
        centre = start + r * normal
        a0 = np.arctan2(start[1] - centre[1], start[0] - centre[0])
        m = max(2, int(np.ceil(abs(theta) * r / 0.25)))
        ang = a0 + np.linspace(0.0, theta, m)
        pts.extend(np.stack([centre[0] + r * np.cos(ang), centre[1] + r * np.sin(ang)], axis=1))
    pts.append(waypoints[-1])
    pts = np.asarray(pts, dtype=np.float64)
    seg = np.linalg.norm(np.diff(pts, axis=0), axis=1)
    keep = np.concatenate([[True], seg > 1e-9])
    pts = pts[keep]
    s = np.concatenate([[0.0], np.cumsum(np.linalg.norm(np.diff(pts, axis=0), axis=1))])
    grid = np.arange(0.0, s[-1], STEP_M)
    return np.stack([np.interp(grid, s, pts[:, 0]), np.interp(grid, s, pts[:, 1])], axis=1)


def _project_stops(points: np.ndarray, stops_xy: list[tuple[float, float, int, int, bool]]) -> list:
    out, lo = [], 0
    for x, y, i, j, along_h in stops_xy:
        d = np.hypot(points[lo:, 0] - x, points[lo:, 1] - y)
        if len(d) == 0:
            break
        idx = lo + int(np.argmin(d))
        if d[idx - lo] > 3.0:
            continue
        out.append((idx * STEP_M, i, j, along_h))
        lo = idx
    return out


def vehicle_route(town: Town, cfg: RouteConfig, rng: np.random.Generator, axis: str, k: int, d: int,
                  lane: int, along: float, length: float, preroll: float = 30.0,
                  allow_lane_change: bool = True) -> Route:
    """A lane-following route starting ``preroll`` metres behind ``along`` on road (axis, k), direction d."""
    cur = along - d * preroll
    waypoints = [_point(town, axis, k, cur, _lane_lateral(town, axis, k, d, lane))]
    radii = [0.0]
    stops: list[tuple[float, float, int, int, bool]] = []
    travelled = 0.0
    while travelled < length + preroll:
        other = _other(axis)
        coords = town.road_coord(other)
        half = town.half_widths(other)
        idx = int(np.searchsorted(coords, cur + 1.0)) if d > 0 else int(np.searchsorted(coords, cur - 1.0)) - 1
        if idx < 0 or idx >= len(coords):
            break
        stop_along = coords[idx] - d * (half[idx] + 1.0)
        stretch = (stop_along - cur) * d
        lat = _lane_lateral(town, axis, k, d, lane)
        nl = town.lanes(axis, k)
        if (allow_lane_change and lane != CYCLIST_LANE and nl >= 2
                and stretch > cfg.lane_change_len_m + 30.0 and rng.random() < cfg.lane_change_prob):
            a = cur + d * rng.uniform(10.0, stretch - cfg.lane_change_len_m - 10.0)
            waypoints.append(_point(town, axis, k, a, lat))
            radii.append(80.0)
            lane = 1 - min(lane, 1)
            lat = _lane_lateral(town, axis, k, d, lane)
            waypoints.append(_point(town, axis, k, a + d * cfg.lane_change_len_m, lat))
            radii.append(80.0)
        i, j = (idx, k) if axis == "h" else (k, idx)
        stops.append((*_point(town, axis, k, stop_along, lat), i, j, axis == "h"))
        u = rng.random()
        if u < cfg.straight_prob:
            nxt = coords[idx] + d * (half[idx] + 1.0)
            travelled += abs(nxt - cur)
            cur = nxt
            continue
        left = u < cfg.straight_prob + cfg.left_prob
        # new axis / direction: from h (heading (d,0)) right -> v, -d; left -> v, d.
        # from v (heading (0,d)) right -> h, d; left -> h, -d.
        if axis == "h":
            d2 = d if left else -d
        else:
            d2 = -d if left else d
        lane2 = 0 if left else max(town.lanes(other, idx) - 1, 0)
        if lane == CYCLIST_LANE:
            lane2 = CYCLIST_LANE
        lat2 = _lane_lateral(town, other, idx, d2, lane2)
        corner_along_old = coords[idx] + lat2
        corner_along_new = (town.ys[k] if axis == "h" else town.xs[k]) + lat
        r = rng.uniform(*(cfg.left_turn_radius_m if left else cfg.right_turn_radius_m))
        waypoints.append(_point(town, axis, k, corner_along_old, lat))
        radii.append(r)
        travelled += abs(corner_along_old - cur) + r
        axis, k, d, lane = other, idx, d2, lane2
        cur = corner_along_new + d * r
    waypoints.append(_point(town, axis, k, cur + d * 40.0, _lane_lateral(town, axis, k, d, lane)))
    radii.append(0.0)
    points = densify(np.asarray(waypoints), np.asarray(radii))
    return Route(points=points, start_s=preroll, stops=_project_stops(points, stops))


def pedestrian_route(town: Town, cfg: PedestrianConfig, rng: np.random.Generator, axis: str, k: int,
                     side: int, d: int, along: float, length: float) -> Route:
    """A sidewalk route on ``side`` (+1/-1 in absolute coordinates) of road (axis, k), walking direction d."""
    cur = along
    lat = side * town.sidewalk_offset(axis, k)
    waypoints = [_point(town, axis, k, cur, lat)]
    radii = [0.0]
    travelled = 0.0
    jaywalk = rng.random() < cfg.jaywalk_prob
    while travelled < length:
        other = _other(axis)
        coords = town.road_coord(other)
        idx = int(np.searchsorted(coords, cur + 0.5)) if d > 0 else int(np.searchsorted(coords, cur - 0.5)) - 1
        if idx < 0 or idx >= len(coords):
            break
        corner = coords[idx] - d * town.sidewalk_offset(other, idx)
        if jaywalk and (corner - cur) * d > 25.0:
            jaywalk = False
            a = cur + d * rng.uniform(5.0, (corner - cur) * d - 15.0)
            waypoints.append(_point(town, axis, k, a, lat))
            radii.append(1.0)
            lat = -lat
            side = -side
            waypoints.append(_point(town, axis, k, a + d * 3.0, lat))
            radii.append(1.0)
            travelled += abs(a - cur) + 2 * abs(lat)
            cur = a + d * 3.0
            continue
        u = rng.random()
        if u < cfg.cross_prob:
            nxt = coords[idx] + d * town.sidewalk_offset(other, idx)
            travelled += abs(nxt - cur)
            cur = nxt
            continue
        # turn the corner onto the crossroad's near-side sidewalk: away from our road, or across it
        d2 = side if rng.random() < 0.5 else -side
        waypoints.append(_point(town, axis, k, corner, lat))
        radii.append(1.5)
        travelled += abs(corner - cur)
        new_along = (town.ys[k] if axis == "h" else town.xs[k]) + lat
        axis, k, side, d = other, idx, -d, d2
        lat = side * town.sidewalk_offset(axis, k)
        cur = new_along
    waypoints.append(_point(town, axis, k, cur + d * 20.0, lat))
    radii.append(0.0)
    points = densify(np.asarray(waypoints), np.asarray(radii))
    return Route(points=points, start_s=0.0)


def sample_path(points: np.ndarray, s: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """Position [..., 2] and heading [...] at arc lengths ``s`` on a dense path (clamped to its ends)."""
    n = len(points)
    f = np.clip(s / STEP_M, 0.0, n - 1.000001)
    i = np.floor(f).astype(np.int64)
    w = (f - i)[..., None]
    xy = points[i] * (1 - w) + points[np.minimum(i + 1, n - 1)] * w
    j0 = np.clip(i - 1, 0, n - 2)
    j1 = np.clip(i + 2, 1, n - 1)
    dxy = points[j1] - points[j0]
    return xy, np.arctan2(dxy[..., 1], dxy[..., 0])
