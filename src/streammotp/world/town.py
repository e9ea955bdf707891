"""The road network: an unbounded Manhattan grid with irregular block sizes, multi-lane two-way roads,
a parking strip on each side, sidewalks, building footprints and signalised intersections.

Town frame: roads along x ("h" roads at y = ys[j]) and along y ("v" roads at x = xs[i]). Traffic
drives on the right; a lane's offset is measured to the right of the travel direction from the centre
line. Lane 0 is the inner lane, lane ``n - 1`` the curb lane.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from streammotp.world.config import TownConfig

PARKING_STRIP_M = 2.5
"""Width of the parking strip between the curb lane and the sidewalk."""


@dataclass(frozen=True)
class Town:
    xs: np.ndarray          # [I] x of the vertical roads (sorted)
    ys: np.ndarray          # [J] y of the horizontal roads (sorted)
    lanes_v: np.ndarray     # [I] lanes per direction of each vertical road
    lanes_h: np.ndarray     # [J]
    lane_width: float
    sidewalk_width: float
    setback: float
    signal: np.ndarray      # [I, J] bool: intersection has traffic lights
    phase: np.ndarray       # [I, J] seconds: offset of the signal cycle
    green_h: np.ndarray     # [I, J] green time of the h road
    green_v: np.ndarray     # [I, J]
    amber: float

    def lanes(self, axis: str, k: int) -> int:
        return int(self.lanes_h[k] if axis == "h" else self.lanes_v[k])

    def carriageway_half(self, axis: str, k: int) -> float:
        """Half width of the paved road (lanes + parking strip) of road ``k``."""
        return self.lanes(axis, k) * self.lane_width + PARKING_STRIP_M

    def lane_offset(self, lane: int) -> float:
        return (lane + 0.5) * self.lane_width

    def parking_offset(self, axis: str, k: int) -> float:
        return self.lanes(axis, k) * self.lane_width + 0.5 * PARKING_STRIP_M

    def sidewalk_offset(self, axis: str, k: int) -> float:
        return self.carriageway_half(axis, k) + 0.5 * self.sidewalk_width

    def road_coord(self, axis: str) -> np.ndarray:
        return self.ys if axis == "h" else self.xs

    def half_widths(self, axis: str) -> np.ndarray:
        lanes = self.lanes_h if axis == "h" else self.lanes_v
        return lanes * self.lane_width + PARKING_STRIP_M

    def red(self, i: np.ndarray, j: np.ndarray, axis_is_h: np.ndarray, t: float) -> np.ndarray:
        """True where the light of intersection (i, j) shows red or amber to traffic along that axis."""
        cycle = self.green_h[i, j] + self.green_v[i, j] + 2.0 * self.amber
        u = (t + self.phase[i, j]) % cycle
        green_h = u < self.green_h[i, j]
        green_v = (u >= self.green_h[i, j] + self.amber) & (u < self.green_h[i, j] + self.amber + self.green_v[i, j])
        go = np.where(axis_is_h, green_h, green_v)
        return self.signal[i, j] & ~go

    def buildings(self, xmin: float, ymin: float, xmax: float, ymax: float) -> np.ndarray:
        """Axis-aligned building footprints [B, 4] (x0, y0, x1, y1) of the blocks overlapping a box."""
        iv = np.nonzero((self.xs[1:] > xmin) & (self.xs[:-1] < xmax))[0]
        jh = np.nonzero((self.ys[1:] > ymin) & (self.ys[:-1] < ymax))[0]
        if len(iv) == 0 or len(jh) == 0:
            return np.zeros((0, 4))
        hv = self.half_widths("v") + self.sidewalk_width + self.setback
        hh = self.half_widths("h") + self.sidewalk_width + self.setback
        ii, jj = np.meshgrid(iv, jh, indexing="ij")
        ii, jj = ii.ravel(), jj.ravel()
        boxes = np.stack([
            self.xs[ii] + hv[ii], self.ys[jj] + hh[jj], self.xs[ii + 1] - hv[ii + 1], self.ys[jj + 1] - hh[jj + 1],
        ], axis=1)
        return boxes[(boxes[:, 2] > boxes[:, 0]) & (boxes[:, 3] > boxes[:, 1])]

    def on_carriageway(self, xy: np.ndarray) -> np.ndarray:
        """True for points on the paved part of any road; xy shape (..., 2)."""
        x, y = xy[..., 0], xy[..., 1]
        out = np.zeros(x.shape, dtype=bool)
        for coord, half, c in ((self.ys, self.half_widths("h"), y), (self.xs, self.half_widths("v"), x)):
            k = np.clip(np.searchsorted(coord, c), 1, len(coord) - 1)
            near = np.minimum(np.abs(c - coord[k - 1]) - half[k - 1], np.abs(c - coord[k]) - half[k])
            out |= near < 0.0
        return out


def make_town(cfg: TownConfig, rng: np.random.Generator, extent_m: float = 2000.0) -> Town:
    """A random grid covering [-extent, extent]^2 around the town origin."""

    def grid() -> np.ndarray:
        n = int(2 * extent_m / cfg.block_min_m) + 2
        gaps = rng.uniform(cfg.block_min_m, cfg.block_max_m, size=n)
        pos = np.concatenate([[0.0], np.cumsum(gaps)])
        pos = pos - pos[n // 2] + rng.uniform(-0.5, 0.5) * cfg.block_min_m
        return pos[(pos > -extent_m) & (pos < extent_m)]

    xs, ys = grid(), grid()
    lanes_v = np.where(rng.random(len(xs)) < cfg.two_lane_prob, 2, 1)
    lanes_h = np.where(rng.random(len(ys)) < cfg.two_lane_prob, 2, 1)
    shape = (len(xs), len(ys))
    lo, hi = cfg.signal_green_s
    return Town(
        xs=xs, ys=ys, lanes_v=lanes_v, lanes_h=lanes_h, lane_width=cfg.lane_width_m,
        sidewalk_width=cfg.sidewalk_width_m, setback=cfg.building_setback_m,
        signal=rng.random(shape) < cfg.signal_prob, phase=rng.uniform(0.0, 200.0, shape),
        green_h=rng.uniform(lo, hi, shape), green_v=rng.uniform(lo, hi, shape), amber=cfg.signal_amber_s,
    )
