"""Vectorised traffic: IDM car following along fixed routes, with traffic lights, bus stops, towed
trailers and pedestrians on the carriageway as obstacles.

Each driven agent has a dense path; its state is the arc length ``s`` and speed ``v``. The leader of
an agent is whatever obstacle lies ahead within its lane corridor (other vehicles, trailers,
pedestrians crossing), a red stop line, or a bus stop.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from streammotp.world.config import IdmConfig
from streammotp.world.paths import STEP_M
from streammotp.world.town import Town

_FAR = 1e6
PATIENCE_S = 3.0
"""Seconds a driver waits behind crossing traffic before edging through it."""


@dataclass
class Fleet:
    """Driven agents (index 0 may be the ego). Paths are padded to a common length."""

    paths: np.ndarray        # [V, P, 2]
    s: np.ndarray            # [V] initial arc length
    v: np.ndarray            # [V] initial speed
    v0: np.ndarray           # [V] desired speed
    a_max: np.ndarray        # [V]
    length: np.ndarray       # [V]
    width: np.ndarray        # [V]
    stop_s: np.ndarray       # [V, S] stop-line arc lengths (padded with +inf)
    stop_i: np.ndarray       # [V, S]
    stop_j: np.ndarray       # [V, S]
    stop_h: np.ndarray       # [V, S] bool: travelling along an h road
    bus_stop_s: np.ndarray   # [V] arc length of a bus stop (+inf: none)
    bus_stop_t: np.ndarray   # [V] dwell time there


@dataclass
class Towed:
    """Trailers hitched behind a driven agent: they move along its path at a fixed offset."""

    leader: np.ndarray       # [W] fleet index
    offset: np.ndarray       # [W] arc length behind the leader's centre
    length: np.ndarray
    width: np.ndarray


def curve_speed_cap(paths: np.ndarray, lat_acc: float, decel: float) -> np.ndarray:
    """Speed cap [V, P] so that lateral acceleration stays below ``lat_acc`` and turns are anticipated
    with deceleration ``decel`` (a backward pass over the path)."""
    d = np.diff(paths, axis=1)
    hd = np.arctan2(d[..., 1], d[..., 0])
    dh = np.abs((np.diff(hd, axis=1) + np.pi) % (2 * np.pi) - np.pi)
    kappa = np.concatenate([dh[:, :1], dh, dh[:, -1:]], axis=1) / STEP_M
    kappa = np.maximum(kappa, np.maximum(np.roll(kappa, 1, axis=1), np.roll(kappa, -1, axis=1)))
    cap = np.sqrt(lat_acc / np.maximum(kappa, 1e-6))
    cap = np.minimum(cap, 40.0)
    for p in range(cap.shape[1] - 2, -1, -1):
        cap[:, p] = np.minimum(cap[:, p], np.sqrt(cap[:, p + 1] ** 2 + 2 * decel * STEP_M))
    return cap


def simulate_fleet(town: Town, fleet: Fleet, towed: Towed, ped_xy: np.ndarray, ped_on_road: np.ndarray,
                   idm: IdmConfig, dt: float, steps: int, frozen: np.ndarray,
                   trace: list | None = None) -> tuple[np.ndarray, np.ndarray]:
    """Run ``steps`` IDM steps. ``ped_xy`` [Np, steps + 1, 2] and ``ped_on_road`` [Np, steps + 1] are the
    pedestrians (obstacles only while on the carriageway). Returns s and v histories [V, steps + 1].
    ``trace``, if given, receives per step what limits each agent (for debugging traffic)."""
    V, P = fleet.paths.shape[:2]
    rows = np.arange(V)
    s, v = fleet.s.astype(np.float64).copy(), fleet.v.astype(np.float64).copy()
    v[frozen] = 0.0
    s_hist = np.empty((V, steps + 1))
    v_hist = np.empty((V, steps + 1))
    cap = curve_speed_cap(fleet.paths, lat_acc=2.0, decel=idm.comfort_decel)
    dwell = fleet.bus_stop_t.copy()
    sqrt_ab = np.sqrt(np.maximum(fleet.a_max, 0.3) * idm.comfort_decel)
    half_l, half_w = fleet.length / 2, fleet.width / 2
    held_t, bold_until = np.zeros(V), np.full(V, -1.0)
    tw_half_l, tw_half_w = towed.length / 2, towed.width / 2
    for n in range(steps + 1):
        s_hist[:, n], v_hist[:, n] = s, v
        if n == steps:
            break
        f = np.clip(s / STEP_M, 0, P - 1.001)
        i0 = f.astype(np.int64)
        w = (f - i0)[:, None]
        pos = fleet.paths[rows, i0] * (1 - w) + fleet.paths[rows, i0 + 1] * w
        dxy = fleet.paths[rows, np.minimum(i0 + 2, P - 1)] - fleet.paths[rows, np.maximum(i0 - 1, 0)]
        hdg = np.arctan2(dxy[:, 1], dxy[:, 0])
        # obstacles: fleet, towed trailers, pedestrians on the road
        if len(towed.leader):
            ts = s[towed.leader] - towed.offset
            lf = np.clip(ts / STEP_M, 0, P - 1.001)
            li = lf.astype(np.int64)
            lw = (lf - li)[:, None]
            tpos = fleet.paths[towed.leader, li] * (1 - lw) + fleet.paths[towed.leader, li + 1] * lw
            tdx = fleet.paths[towed.leader, np.minimum(li + 2, P - 1)] - fleet.paths[towed.leader, np.maximum(li - 1, 0)]
            thdg = np.arctan2(tdx[:, 1], tdx[:, 0])
            tv = v[towed.leader]
        else:
            tpos, thdg, tv = np.zeros((0, 2)), np.zeros(0), np.zeros(0)
        pxy = ped_xy[:, n][ped_on_road[:, n]] if len(ped_xy) else np.zeros((0, 2))
        o_pos = np.concatenate([pos, tpos, pxy])
        o_hdg = np.concatenate([hdg, thdg, np.zeros(len(pxy))])
        o_v = np.concatenate([v, tv, np.zeros(len(pxy))])
        o_hl = np.concatenate([half_l, tw_half_l, np.full(len(pxy), 0.35)])
        o_hw = np.concatenate([half_w, tw_half_w, np.full(len(pxy), 0.35)])
        is_ped = np.concatenate([np.zeros(V + len(tpos), bool), np.ones(len(pxy), bool)])
        c, sn = np.cos(hdg)[:, None], np.sin(hdg)[:, None]
        rel = o_pos[None] - pos[:, None]
        lon = rel[..., 0] * c + rel[..., 1] * sn
        lat = -rel[..., 0] * sn + rel[..., 1] * c
        # cheap prefilter, then the exact tests on the few pairs that can interact
        near = (lon > 0) & (lon < idm.lookahead_m + 15.0) & (np.abs(lat) < 9.0)
        near[rows, rows] = False
        if len(towed.leader):
            near[towed.leader, V + np.arange(len(towed.leader))] = False  # a trailer never blocks its tractor
        ii, jj = np.nonzero(near)
        pl, pt = lon[ii, jj], lat[ii, jj]
        prx, pry = rel[ii, jj, 0], rel[ii, jj, 1]
        dh = o_hdg[jj] - hdg[ii]
        ped_p = is_ped[jj]
        cd = np.where(ped_p, 1.0, np.abs(np.cos(dh)))
        sd = np.where(ped_p, 1.0, np.abs(np.sin(dh)))
        gap_p = pl - half_l[ii] - (cd * o_hl[jj] + sd * o_hw[jj])
        ext_lat = sd * o_hl[jj] + cd * o_hw[jj]
        ok = (np.abs(pt) < half_w[ii] + ext_lat + idm.lateral_margin_m) & (gap_p < idm.lookahead_m)
        # crossing paths: only the agent farther from the conflict point yields (no gridlock)
        sin_dh = np.sin(dh)
        cross_p = (np.abs(sin_dh) > 0.3) & ~ped_p
        safe = np.where(np.abs(sin_dh) > 1e-6, sin_dh, 1e-6)
        dist_self = (prx * np.sin(o_hdg[jj]) - pry * np.cos(o_hdg[jj])) / safe   # along our heading
        dist_other = (prx * sn[ii, 0] - pry * c[ii, 0]) / safe                 # along theirs
        ok &= ~cross_p | (dist_other < dist_self)
        # a driver blocked by crossing traffic for too long edges through (breaks yield cycles)
        ok &= ~(cross_p & (n * dt < bold_until[ii]))
        # two vehicles that block each other (crossing paths, left turners): the lower index goes first
        vv = ok & (jj < V)
        blocks = np.zeros((V, V), bool)
        blocks[ii[vv], jj[vv]] = True
        ok &= ~(vv & blocks[np.minimum(jj, V - 1), ii] & (ii > jj))
        ii, jj, gap_p, cross_p = ii[ok], jj[ok], gap_p[ok], cross_p[ok]
        order = np.lexsort((jj, gap_p, ii))
        first = order[np.concatenate([[True], ii[order][1:] != ii[order][:-1]])] if len(order) else order
        g = np.full(V, _FAR)
        lead = np.zeros(V, np.int64)
        lead_cross = np.zeros(V, bool)
        g[ii[first]], lead[ii[first]], lead_cross[ii[first]] = gap_p[first], jj[first], cross_p[first]
        lv = np.maximum(o_v[lead] * np.cos(o_hdg[lead] - hdg), 0.0)
        lv = np.where(g < _FAR, lv, v)
        held = (g < _FAR) & lead_cross & (v < 0.2)
        held_t = np.where(held, held_t + dt, 0.0)
        bold = held_t > PATIENCE_S
        bold_until = np.where(bold, n * dt + 4.0, bold_until)
        held_t[bold] = 0.0
        # red lights: the next stop line ahead acts as a standing leader if we can still stop for it
        ahead_stop = fleet.stop_s > s[:, None] + half_l[:, None] - 0.5
        k = np.argmax(ahead_stop, axis=1)
        has = ahead_stop[rows, k]
        ss = fleet.stop_s[rows, k]
        red = has & town.red(fleet.stop_i[rows, k], fleet.stop_j[rows, k], fleet.stop_h[rows, k], n * dt)
        dstop = ss - s - half_l
        can_stop = dstop > v * v / (2 * idm.max_decel)
        use_stop = red & can_stop & (dstop < g)
        g = np.where(use_stop, dstop, g)
        lv = np.where(use_stop, 0.0, lv)
        # bus stops: a standing leader until the dwell time is used up
        dbus = fleet.bus_stop_s - s - half_l
        at_bus = (dbus > -1.0) & (dwell > 0)
        stopped_here = at_bus & (dbus < 1.5) & (v < 0.3)
        dwell = np.where(stopped_here, dwell - dt, dwell)
        use_bus = at_bus & (np.maximum(dbus, 0.1) < g)
        g = np.where(use_bus, np.maximum(dbus, 0.1), g)
        lv = np.where(use_bus, 0.0, lv)
        # IDM
        vdes = np.maximum(np.minimum(fleet.v0, cap[rows, np.clip(s / STEP_M, 0, P - 1).astype(np.int64)]), 0.5)
        s_star = idm.min_gap_m + np.maximum(v * idm.time_headway_s + v * (v - lv) / (2 * sqrt_ab), 0.0)
        inter = np.where(g < _FAR, (s_star / np.maximum(g, 0.05)) ** 2, 0.0)
        acc = fleet.a_max * (1.0 - (v / vdes) ** idm.accel_exponent - inter)
        acc = np.clip(acc, -idm.max_decel, fleet.a_max)
        if trace is not None:
            trace.append({"v": v.copy(), "gap": g.copy(), "lead": np.where(g < _FAR, lead, -1),
                          "red": use_stop.copy(), "bus": use_bus.copy(), "vdes": vdes.copy(), "pos": pos.copy(),
                          "hdg": hdg.copy()})
        v_new = np.maximum(v + acc * dt, 0.0)
        v_new[frozen] = 0.0
        s = s + 0.5 * (v + v_new) * dt
        v = v_new
    return s_hist, v_hist
