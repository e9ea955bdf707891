"""One simulated scene: spawn the ego and the agents around its route, run traffic and pedestrians,
sample the keyframes (with timestamp jitter) and move everything into a random global frame.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from streammotp.nusc.geometry import wrap_angle
from streammotp.world.config import ClassConfig, WorldConfig
from streammotp.world.paths import CYCLIST_LANE, STEP_M, Route, pedestrian_route, sample_path, vehicle_route
from streammotp.world.town import Town, make_town
from streammotp.world.traffic import Fleet, Towed, simulate_fleet

DRIVEN_CLASSES = ("car", "truck", "bus", "motorcycle", "bicycle")


@dataclass
class SceneData:
    """Keyframe states of one scene in the global frame. T keyframes, N objects (tracked or static)."""

    timestamps_us: np.ndarray     # [T] int64
    ego_xy: np.ndarray            # [T, 2]
    ego_yaw: np.ndarray           # [T]
    ego_speed: np.ndarray         # [T]
    category: list[str]           # [N] nuScenes category names
    size: np.ndarray              # [N, 3] w, l, h
    z: np.ndarray                 # [N] box centre height
    xy: np.ndarray                # [N, T, 2]
    yaw: np.ndarray               # [N, T]
    speed: np.ndarray             # [N, T]
    parked: np.ndarray            # [N] bool: never moves (parked vehicle, cone, ...)
    buildings: np.ndarray         # [B, 4, 2] building footprint corners, global frame
    town_to_global: np.ndarray    # [3] (tx, ty, theta)


def _choose_category(rng: np.random.Generator, cats: dict[str, float]) -> str:
    names = list(cats)
    p = np.asarray([cats[n] for n in names], dtype=np.float64)
    return names[int(rng.choice(len(names), p=p / p.sum()))]


def _size(rng: np.random.Generator, c: ClassConfig) -> np.ndarray:
    mean, std = np.asarray(c.size_mean), np.asarray(c.size_std)
    return np.maximum(mean + std * rng.standard_normal(3), 0.3 * mean)


def _roads_in_box(town: Town, box: tuple[float, float, float, float]) -> list[tuple[str, int, float, float]]:
    """(axis, index, along_min, along_max) of the road stretches inside a town-frame box."""
    xmin, ymin, xmax, ymax = box
    out = []
    for j in np.nonzero((town.ys > ymin) & (town.ys < ymax))[0]:
        out.append(("h", int(j), xmin, xmax))
    for i in np.nonzero((town.xs > xmin) & (town.xs < xmax))[0]:
        out.append(("v", int(i), ymin, ymax))
    return out


def _clear_of_intersections(town: Town, axis: str, along: float, margin: float) -> bool:
    other = "v" if axis == "h" else "h"
    coords, half = town.road_coord(other), town.half_widths(other)
    return bool(np.all(np.abs(along - coords) > half + margin))


def _pad_paths(routes: list[Route]) -> np.ndarray:
    P = max(len(r.points) for r in routes)
    out = np.empty((len(routes), P, 2))
    for a, r in enumerate(routes):
        n = len(r.points)
        out[a, :n] = r.points
        if n < P:
            d = r.points[-1] - r.points[-2]
            d = d / max(np.linalg.norm(d), 1e-9) * STEP_M
            out[a, n:] = r.points[-1] + d * np.arange(1, P - n + 1)[:, None]
    return out


def keyframe_times(cfg: WorldConfig, rng: np.random.Generator) -> np.ndarray:
    """Seconds after the first keyframe: nominal spacing, sometimes one lidar sweep off, plus jitter."""
    kf = cfg.keyframes
    T = cfg.frames_per_scene
    shift = rng.choice([-1, 0, 1], size=T - 1, p=[kf.offgrid_prob / 2, 1 - kf.offgrid_prob, kf.offgrid_prob / 2])
    gaps = kf.interval_s + shift * kf.sweep_s + kf.jitter_std_s * rng.standard_normal(T - 1)
    return np.concatenate([[0.0], np.cumsum(np.maximum(gaps, 0.2))])


@dataclass
class _Area:
    """The part of the town around the ego's route where agents are spawned."""

    box: tuple[float, float, float, float]
    roads: list[tuple[str, int, float, float]]
    lengths: np.ndarray      # [R] metres of each road stretch
    lanes: np.ndarray        # [R] lanes per direction
    lane_km: float
    curb_km: float

    def pick_road(self, rng: np.random.Generator, weights: np.ndarray) -> tuple[str, int, float, float]:
        return self.roads[int(rng.choice(len(self.roads), p=weights / weights.sum()))]


@dataclass
class _Driven:
    """Driven agents (index 0 = ego) and the trailers they tow."""

    fleet: Fleet
    towed: Towed
    categories: list[str]
    sizes: np.ndarray            # [V, 3]
    trailer_sizes: np.ndarray    # [W, 3]


@dataclass
class _Walkers:
    paths: np.ndarray            # [Np, P, 2]
    s: np.ndarray                # [Np, steps + 1] arc length over the simulation steps
    xy: np.ndarray               # [Np, steps + 1, 2]
    on_road: np.ndarray          # [Np, steps + 1]
    standing: np.ndarray         # [Np] bool
    yaw0: np.ndarray             # [Np] heading of standing pedestrians
    categories: list[str]
    sizes: np.ndarray            # [Np, 3]


def _ego_route(cfg: WorldConfig, town: Town, rng: np.random.Generator, t_total: float) -> tuple[Route, float, bool]:
    """The ego's route near the town origin, its desired speed, and whether it stays parked."""
    axis = "h" if rng.random() < 0.5 else "v"
    k = int(np.argmin(np.abs(town.road_coord(axis))))
    d = int(rng.choice([-1, 1]))
    ego_lane = 0  # the inner lane: away from parked cars, buses and cyclists
    ego_v0 = rng.uniform(*cfg.ego.v0)
    along = rng.uniform(-40.0, 40.0)
    for _ in range(20):
        if _clear_of_intersections(town, axis, along, 15.0):
            break
        along += d * 10.0
    stationary = rng.random() < cfg.ego.stationary_prob
    route = vehicle_route(town, cfg.route, rng, axis, k, d, ego_lane, along, ego_v0 * t_total + 60.0)
    if stationary:
        # parked at the curb with the engine running: the world moves around it
        lat_sign = -d if axis == "h" else d
        p = (along, town.ys[k] + lat_sign * town.parking_offset(axis, k)) if axis == "h" else \
            (town.xs[k] + lat_sign * town.parking_offset(axis, k), along)
        pts = np.asarray(p)[None] + np.outer(np.arange(-60, 61) * STEP_M, [d, 0] if axis == "h" else [0, d])
        route = Route(points=pts, start_s=60 * STEP_M)
    return route, ego_v0, stationary


def _area(cfg: WorldConfig, town: Town, ego_route: Route, reach_m: float) -> _Area:
    reach = ego_route.points[: int((ego_route.start_s + reach_m) / STEP_M)]
    m = cfg.town.spawn_margin_m
    box = (reach[:, 0].min() - m, reach[:, 1].min() - m, reach[:, 0].max() + m, reach[:, 1].max() + m)
    roads = _roads_in_box(town, box)
    lengths = np.asarray([r[3] - r[2] for r in roads])
    lanes = np.asarray([town.lanes(r[0], r[1]) for r in roads])
    return _Area(box=box, roads=roads, lengths=lengths, lanes=lanes,
                 lane_km=float((lengths * 2 * lanes).sum() / 1000.0), curb_km=float((lengths * 2).sum() / 1000.0))


def _spawn_driven(cfg: WorldConfig, town: Town, rng: np.random.Generator, area: _Area, ego_route: Route,
                  ego_v0: float, ego_stationary: bool, t_total: float) -> _Driven:
    """Moving vehicles and cyclists on the lanes around the ego route (overlaps at spawn removed)."""
    routes: list[Route] = [ego_route]
    categories: list[str] = ["ego"]
    sizes: list[np.ndarray] = [np.array([1.95, 4.6, 1.75])]
    v0s, amax, cls_of = [0.0 if ego_stationary else ego_v0], [1.6], ["car"]
    for name in DRIVEN_CLASSES:
        c = cfg.classes[name]
        for _ in range(rng.poisson(c.moving_per_km * area.lane_km)):
            ax, kk, lo, hi = area.pick_road(rng, area.lengths * area.lanes)
            dd = int(rng.choice([-1, 1]))
            if name == "bicycle":
                lane = CYCLIST_LANE
            elif name in ("truck", "bus"):
                lane = town.lanes(ax, kk) - 1
            else:
                lane = int(rng.integers(0, town.lanes(ax, kk)))
            al = rng.uniform(lo, hi)
            if not _clear_of_intersections(town, ax, al, 4.0):
                continue
            v0 = rng.uniform(*c.v0)
            routes.append(vehicle_route(town, cfg.route, rng, ax, kk, dd, lane, al, v0 * t_total + 60.0,
                                        allow_lane_change=name not in ("bus",)))
            categories.append(_choose_category(rng, c.categories))
            sizes.append(_size(rng, c))
            v0s.append(v0)
            amax.append(c.a_max * rng.uniform(0.8, 1.2))
            cls_of.append(name)
    sizes_a = np.asarray(sizes)
    start_xy = np.asarray([sample_path(r.points, np.asarray(r.start_s))[0] for r in routes])
    keep = np.ones(len(routes), bool)
    for a in range(1, len(routes)):
        dist = np.linalg.norm(start_xy[:a] - start_xy[a], axis=1)
        near = dist < (sizes_a[:a, 1] + sizes_a[a, 1]) / 2 + 2.0
        if np.any(near & keep[:a]):
            keep[a] = False
    idx = np.nonzero(keep)[0]
    routes = [routes[i] for i in idx]
    categories = [categories[i] for i in idx]
    sizes_a = sizes_a[idx]
    v0s, amax, cls_of = np.asarray(v0s)[idx], np.asarray(amax)[idx], [cls_of[i] for i in idx]
    V = len(routes)
    S = max(1, max(len(r.stops) for r in routes))
    stop_s = np.full((V, S), np.inf)
    stop_i = np.zeros((V, S), np.int64)
    stop_j = np.zeros((V, S), np.int64)
    stop_h = np.zeros((V, S), bool)
    for a, r in enumerate(routes):
        for q, (ss, i, j, h) in enumerate(r.stops):
            stop_s[a, q], stop_i[a, q], stop_j[a, q], stop_h[a, q] = ss, i, j, h
    bus_stop_s = np.full(V, np.inf)
    bus_stop_t = np.zeros(V)
    for a in range(V):
        if cls_of[a] == "bus" and rng.random() < cfg.route.bus_stop_prob:
            bus_stop_s[a] = routes[a].start_s + rng.uniform(5.0, max(v0s[a] * t_total * 0.6, 6.0))
            bus_stop_t[a] = rng.uniform(*cfg.route.bus_stop_s)
    init_v = v0s * rng.uniform(0.3, 1.0, V)
    fleet = Fleet(paths=_pad_paths(routes), s=np.asarray([r.start_s for r in routes]), v=init_v, v0=v0s,
                  a_max=amax, length=sizes_a[:, 1], width=sizes_a[:, 0], stop_s=stop_s, stop_i=stop_i,
                  stop_j=stop_j, stop_h=stop_h, bus_stop_s=bus_stop_s, bus_stop_t=bus_stop_t)
    tcfg = cfg.classes["trailer"]
    leaders = [a for a in range(1, V) if cls_of[a] == "truck" and rng.random() < tcfg.tow_prob]
    t_size = np.asarray([_size(rng, tcfg) for _ in leaders]).reshape(-1, 3)
    towed = Towed(leader=np.asarray(leaders, np.int64),
                  offset=sizes_a[leaders, 1] / 2 + 1.2 + t_size[:, 1] / 2 if leaders else np.zeros(0),
                  length=t_size[:, 1], width=t_size[:, 0])
    return _Driven(fleet=fleet, towed=towed, categories=categories, sizes=sizes_a, trailer_sizes=t_size)


def _spawn_walkers(cfg: WorldConfig, town: Town, rng: np.random.Generator, area: _Area, t_total: float,
                   tgrid: np.ndarray) -> _Walkers:
    """Pedestrians on the sidewalks: walkers (speed noise, pauses, crossings) and standing ones.
    Kinematic and computed up front, so that vehicles can brake for those on the road."""
    pcfg = cfg.pedestrian
    steps = len(tgrid) - 1
    dt = float(tgrid[1] - tgrid[0]) if steps else 1.0
    routes, cats, sizes, ss, standing_l, yaw0 = [], [], [], [], [], []
    for _ in range(rng.poisson(cfg.classes["pedestrian"].moving_per_km * area.curb_km)):
        ax, kk, lo, hi = area.pick_road(rng, area.lengths)
        al = rng.uniform(lo, hi)
        if not _clear_of_intersections(town, ax, al, 1.0):
            continue
        side, dd = int(rng.choice([-1, 1])), int(rng.choice([-1, 1]))
        standing = rng.random() < pcfg.standing_prob
        v0 = float(np.clip(rng.normal(pcfg.speed_mean, pcfg.speed_std), 0.5, 2.2))
        route = pedestrian_route(town, pcfg, rng, ax, kk, side, dd, al, 0.0 if standing else v0 * t_total + 20)
        if standing:
            s = np.zeros(steps + 1)
        else:
            v = v0 + pcfg.speed_noise_std * _ou(rng, steps + 1, dt, tau=3.0)
            moving = np.ones(steps + 1, bool)
            n_p = rng.poisson(pcfg.pause_rate_per_s * t_total)
            for t0, dur in zip(rng.uniform(0, t_total, n_p), rng.uniform(*pcfg.pause_s, n_p)):
                moving &= ~((tgrid >= t0) & (tgrid < t0 + dur))
            v = np.clip(v, 0.0, None) * moving
            s = np.concatenate([[0.0], np.cumsum(v[:-1] * dt)])
        routes.append(route)
        ss.append(s)
        standing_l.append(standing)
        yaw0.append(rng.uniform(-np.pi, np.pi))
        cats.append(_choose_category(rng, cfg.classes["pedestrian"].categories))
        sizes.append(_size(rng, cfg.classes["pedestrian"]))
    if not routes:
        return _Walkers(paths=np.zeros((0, 2, 2)), s=np.zeros((0, steps + 1)), xy=np.zeros((0, steps + 1, 2)),
                        on_road=np.zeros((0, steps + 1), bool), standing=np.zeros(0, bool), yaw0=np.zeros(0),
                        categories=[], sizes=np.zeros((0, 3)))
    paths = _pad_paths([r if len(r.points) >= 2 else Route(np.repeat(r.points, 2, 0), 0.0) for r in routes])
    s_a = np.asarray(ss)
    rows = np.arange(len(routes))[:, None]
    f = np.clip(s_a / STEP_M, 0, paths.shape[1] - 1.001)
    i0 = f.astype(np.int64)
    w = (f - i0)[..., None]
    xy = paths[rows, i0] * (1 - w) + paths[rows, i0 + 1] * w
    return _Walkers(paths=paths, s=s_a, xy=xy, on_road=town.on_carriageway(xy), standing=np.asarray(standing_l),
                    yaw0=np.asarray(yaw0), categories=cats, sizes=np.asarray(sizes))


def simulate_scene(cfg: WorldConfig, rng: np.random.Generator) -> SceneData:
    """Simulate one scene and return its keyframe states in a random global frame."""
    town = make_town(cfg.town, rng)
    t_kf = keyframe_times(cfg, rng)
    dt = cfg.sim.dt
    t_total = cfg.sim.warmup_s + t_kf[-1] + 1.0
    steps = int(np.ceil(t_total / dt))
    tgrid = np.arange(steps + 1) * dt

    ego_route, ego_v0, ego_stationary = _ego_route(cfg, town, rng, t_total)
    area = _area(cfg, town, ego_route, ego_v0 * t_total + 20)
    driven = _spawn_driven(cfg, town, rng, area, ego_route, ego_v0, ego_stationary, t_total)
    walkers = _spawn_walkers(cfg, town, rng, area, t_total, tgrid)
    fleet, towed = driven.fleet, driven.towed
    V, Np = len(fleet.s), len(walkers.s)
    frozen = np.zeros(V, bool)
    frozen[0] = ego_stationary
    s_hist, v_hist = simulate_fleet(town, fleet, towed, walkers.xy, walkers.on_road, cfg.idm, dt, steps, frozen)

    # --- sample keyframes
    t_abs = cfg.sim.warmup_s + t_kf
    T = len(t_kf)

    def at_keyframes(hist: np.ndarray) -> np.ndarray:
        return np.stack([np.interp(t_abs, tgrid, h) for h in hist]) if len(hist) else np.zeros((0, T))

    def on_paths(paths: np.ndarray, s: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        if len(s) == 0:
            return np.zeros((0, T, 2)), np.zeros((0, T))
        xy_yaw = [sample_path(p, si) for p, si in zip(paths, s)]
        return np.stack([q[0] for q in xy_yaw]), np.stack([q[1] for q in xy_yaw])

    s_kf, v_kf = at_keyframes(s_hist), at_keyframes(v_hist)
    veh_xy, veh_yaw = on_paths(fleet.paths, s_kf)
    tr_xy, tr_yaw = on_paths(fleet.paths[towed.leader], s_kf[towed.leader] - towed.offset[:, None])
    tr_v = v_kf[towed.leader]
    pcfg = cfg.pedestrian
    ps_kf = at_keyframes(walkers.s)
    p_xy, p_yaw = on_paths(walkers.paths, ps_kf)
    pv_kf = np.abs(np.gradient(ps_kf, t_kf, axis=1)) if T > 1 and Np else np.zeros_like(ps_kf)
    if Np:
        wander = np.stack([_ou(rng, T, float(np.mean(np.diff(t_kf))) if T > 1 else 0.5, tau=4.0) for _ in range(Np)])
        p_yaw = p_yaw + pcfg.walk_heading_std * wander
        standing = walkers.standing
        if standing.any():
            walk = np.cumsum(pcfg.heading_noise_std * rng.standard_normal((int(standing.sum()), T)), axis=1)
            p_yaw[standing] = walkers.yaw0[standing][:, None] + walk
            pv_kf[standing] = 0.0

    # --- static objects: parked vehicles and cycles, construction zones
    st_cat, st_size, st_xy, st_yaw = _spawn_static(cfg, town, rng, area.roads, area.lengths, area.curb_km,
                                                   ego_route, max(ego_v0 * t_total, 1.0))
    tcfg = cfg.classes["trailer"]
    category = (driven.categories[1:] + [_choose_category(rng, tcfg.categories) for _ in towed.leader]
                + walkers.categories + st_cat)
    size = np.concatenate([driven.sizes[1:], driven.trailer_sizes, walkers.sizes.reshape(-1, 3),
                           np.asarray(st_size).reshape(-1, 3)])
    N = len(category)
    xy = np.concatenate([veh_xy[1:], tr_xy, p_xy, np.repeat(np.asarray(st_xy).reshape(-1, 1, 2), T, axis=1)])
    yaw = np.concatenate([veh_yaw[1:], tr_yaw, p_yaw, np.repeat(np.asarray(st_yaw).reshape(-1, 1), T, axis=1)])
    speed = np.concatenate([v_kf[1:], tr_v, pv_kf, np.zeros((len(st_cat), T))])
    parked = np.concatenate([np.zeros(N - len(st_cat), bool), np.ones(len(st_cat), bool)])

    # --- annotation noise (human labels jitter a little from frame to frame)
    an = cfg.annotation_noise
    still = (speed.max(axis=1) < 0.05)[:, None, None] if N else np.zeros((0, 1, 1), bool)
    xy = xy + np.where(still, 0.0, an.pos_std_m) * rng.standard_normal(xy.shape)
    is_ped = np.asarray([c.startswith("human.") for c in category], bool)
    yaw_std = np.where(is_ped, an.pedestrian_yaw_std_rad, an.yaw_std_rad)[:, None]
    yaw = yaw + np.where(still[..., 0], 0.0, yaw_std) * rng.standard_normal(yaw.shape)
    if an.size_std_frac > 0:
        size = size * (1 + an.size_std_frac * rng.standard_normal(size.shape))

    # --- town -> global
    theta = rng.uniform(-np.pi, np.pi)
    lo, hi = cfg.town.global_offset_m
    tx, ty = rng.uniform(lo, hi, 2)
    rot = np.array([[np.cos(theta), -np.sin(theta)], [np.sin(theta), np.cos(theta)]])

    def to_global(p: np.ndarray) -> np.ndarray:
        return p @ rot.T + np.array([tx, ty])

    bl = town.buildings(*area.box)
    corners = np.stack([bl[:, [0, 1]], bl[:, [2, 1]], bl[:, [2, 3]], bl[:, [0, 3]]], axis=1) if len(bl) \
        else np.zeros((0, 4, 2))
    return SceneData(
        timestamps_us=np.round(t_kf * 1e6).astype(np.int64),
        ego_xy=to_global(veh_xy[0]), ego_yaw=wrap_angle(veh_yaw[0] + theta), ego_speed=v_kf[0],
        category=category, size=size, z=size[:, 2] / 2, xy=to_global(xy) if N else xy,
        yaw=wrap_angle(yaw + theta), speed=speed, parked=parked,
        buildings=to_global(corners), town_to_global=np.array([tx, ty, theta]),
    )


def _ou(rng: np.random.Generator, n: int, dt: float, tau: float) -> np.ndarray:
    """Unit-variance Ornstein-Uhlenbeck noise of correlation time ``tau``; shape [n]."""
    a = np.exp(-dt / tau)
    e = rng.standard_normal(n) * np.sqrt(1 - a * a)
    x = np.empty(n)
    x[0] = rng.standard_normal()
    for i in range(1, n):
        x[i] = a * x[i - 1] + e[i]
    return x


def _spawn_static(cfg: WorldConfig, town: Town, rng: np.random.Generator, roads, lengths, curb_km, ego_route, ego_len):
    cats, sizes, xys, yaws = [], [], [], []

    def curb_point(ax: str, kk: int, side: int, al: float, extra: float = 0.0) -> tuple[np.ndarray, float]:
        off = side * (town.parking_offset(ax, kk) + extra)
        p = np.array([al, town.ys[kk] + off]) if ax == "h" else np.array([town.xs[kk] + off, al])
        # traffic on side -1 of an h road drives +x; on side +1 of a v road drives +y
        d = -side if ax == "h" else side
        yaw = (0.0 if d > 0 else np.pi) if ax == "h" else (np.pi / 2 if d > 0 else -np.pi / 2)
        return p, yaw

    placed_xy = np.zeros((0, 2))
    placed_r = np.zeros(0)

    def free(p: np.ndarray, r: float) -> bool:
        return bool(np.all(np.hypot(*(placed_xy - p).T) > r + placed_r))

    for name in ("car", "truck", "bus", "trailer", "motorcycle", "bicycle"):
        c = cfg.classes[name]
        for _ in range(rng.poisson(c.parked_per_km * curb_km)):
            ax, kk, lo, hi = roads[int(rng.choice(len(roads), p=lengths / lengths.sum()))]
            al = rng.uniform(lo, hi)
            if not _clear_of_intersections(town, ax, al, 8.0):
                continue
            side = int(rng.choice([-1, 1]))
            sz = _size(rng, c)
            if name == "bicycle":
                p, yaw = curb_point(ax, kk, side, al, extra=1.25 + 0.6)
                yaw += np.pi / 2 + rng.normal(0, 0.2)
            elif name == "motorcycle":
                p, yaw = curb_point(ax, kk, side, al)
                yaw += rng.choice([0.0, np.pi / 3, -np.pi / 3]) + rng.normal(0, 0.1)
            else:
                p, yaw = curb_point(ax, kk, side, al)
                yaw += rng.normal(0, 0.03)
            r = sz[1] / 2
            if not free(p, r + 0.5):
                continue
            placed_xy = np.vstack([placed_xy, p])
            placed_r = np.append(placed_r, r)
            cats.append(_choose_category(rng, c.categories))
            sizes.append(sz)
            xys.append(p)
            yaws.append(yaw)
    st = cfg.statics
    reach = ego_route.points[int(ego_route.start_s / STEP_M): int((ego_route.start_s + ego_len) / STEP_M) + 1]
    for _ in range(max(st.min_zones_per_scene, rng.poisson(st.zones_per_scene))):
        # a zone beside the road the ego drives on, somewhere along its route
        for _try in range(20):
            p0 = reach[int(rng.integers(len(reach)))]
            dh, dv = np.abs(town.ys - p0[1]), np.abs(town.xs - p0[0])
            ax, kk = ("h", int(np.argmin(dh))) if dh.min() < dv.min() else ("v", int(np.argmin(dv)))
            al = (p0[0] if ax == "h" else p0[1]) + rng.uniform(-20.0, 40.0)
            if _clear_of_intersections(town, ax, al, 5.0) and _clear_of_intersections(town, ax, al + 30.0, 5.0):
                break
        else:
            continue
        side = int(rng.choice([-1, 1]))
        n_c = int(rng.integers(st.cones_per_zone[0], st.cones_per_zone[1] + 1))
        n_b = int(rng.integers(st.barriers_per_zone[0], st.barriers_per_zone[1] + 1))
        for q in range(n_c):
            p, yaw = curb_point(ax, kk, side, al + q * rng.uniform(2.5, 4.0), extra=-0.9)
            cats.append("movable_object.trafficcone")
            sizes.append(np.asarray(st.cone_size))
            xys.append(p)
            yaws.append(rng.uniform(-np.pi, np.pi))
        for q in range(n_b):
            p, yaw = curb_point(ax, kk, side, al + q * 2.6 + 1.0, extra=0.4)
            cats.append("movable_object.barrier")
            sizes.append(np.asarray(st.barrier_size))
            xys.append(p)
            yaws.append(yaw + np.pi / 2 + rng.normal(0, 0.05))
        if rng.random() < st.construction_vehicle_prob:
            p, yaw = curb_point(ax, kk, side, al - 9.0)
            cats.append("vehicle.construction")
            sizes.append(np.asarray(st.construction_size))
            xys.append(p)
            yaws.append(yaw)
    return cats, sizes, xys, yaws
