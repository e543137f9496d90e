"""LiDAR baseline: a log-odds occupancy grid from 2D scans, turned into a traversability map.

Each scan ray marks the cells it passes through as free (log-odds += l_free) and the cell at
its end as occupied (+= l_occ) when it hit something (range < max_range). The traversability
map is 0 on occupied cells inflated by the robot's radius, 1 on free cells, and `unknown_prior`
where no ray has been. Same grid convention as `nav.elevation` (row = y, column = x).
"""
from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np

from ..errors import UserError


@dataclass(frozen=True)
class OccupancyConfig:
    bounds: tuple[float, float, float, float]   # [m] xmin, ymin, xmax, ymax of the world
    resolution: float = 0.1          # [m]
    margin: float = 2.0              # [m] extra map around the bounds
    l_occ: float = 0.85              # log-odds added to a hit cell
    l_free: float = -0.4             # log-odds added to a cell a ray passes through
    l_min: float = -4.0              # clamps
    l_max: float = 4.0
    occupied_threshold: float = 0.5  # log-odds above which a cell is an obstacle (p > 0.62)
    inflation_radius: float = 0.3    # [m] robot radius: obstacles grow by it
    unknown_prior: float = 1.0       # traversability of cells no ray has seen
    max_range: float | None = None   # [m] clip rays (None: the scan's own max_range)
    ray_step: float = 0.75           # free-space samples along a ray, in cells

    def __post_init__(self):
        xmin, ymin, xmax, ymax = self.bounds
        if not (xmax > xmin and ymax > ymin):
            raise UserError(f"grid bounds must be [xmin, ymin, xmax, ymax] with max > min, got {self.bounds}")
        if not self.resolution > 0:
            raise UserError(f"grid resolution must be positive, got {self.resolution}")
        if not (self.l_occ > 0 > self.l_free):
            raise UserError("l_occ must be positive and l_free negative")
        if not 0.0 <= self.unknown_prior <= 1.0:
            raise UserError(f"unknown_prior must be in [0, 1], got {self.unknown_prior}")


class OccupancyGrid:
    def __init__(self, config: OccupancyConfig):
        self.config = c = config
        xmin, ymin, xmax, ymax = c.bounds
        self.resolution = float(c.resolution)
        self.origin = np.array([xmin - c.margin, ymin - c.margin], dtype=float)
        self.width = int(math.ceil((xmax - xmin + 2 * c.margin) / c.resolution))
        self.height = int(math.ceil((ymax - ymin + 2 * c.margin) / c.resolution))
        self.log_odds = np.zeros((self.height, self.width), dtype=np.float32)
        self.seen = np.zeros((self.height, self.width), dtype=bool)

    @property
    def shape(self) -> tuple[int, int]:
        return (self.height, self.width)

    def _flat(self, x: np.ndarray, y: np.ndarray) -> np.ndarray:
        """Flat cell index of world points; -1 outside the grid."""
        inv = 1.0 / self.resolution
        col = np.floor((x - self.origin[0]) * inv).astype(np.int32)
        row = np.floor((y - self.origin[1]) * inv).astype(np.int32)
        inside = (row >= 0) & (row < self.height) & (col >= 0) & (col < self.width)
        return np.where(inside, row * self.width + col, -1)

    def update(self, scan, pose) -> None:
        """Integrate one scan taken at `pose` = (x, y, yaw) of the sensor (angles relative to yaw).

        `scan` needs `angles` (N,), `ranges` (N,) and `max_range`; a range >= max_range (or
        non-finite) is a ray that hit nothing.
        """
        c = self.config
        angles = np.asarray(scan.angles, dtype=np.float64)
        ranges = np.asarray(scan.ranges, dtype=np.float64)
        if angles.shape != ranges.shape or angles.ndim != 1:
            raise UserError("scan angles and ranges must be 1-D arrays of one length")
        max_range = float(scan.max_range if c.max_range is None else min(c.max_range, scan.max_range))
        x0, y0, yaw = (float(p) for p in pose[:3])
        hit = np.isfinite(ranges) & (ranges < max_range - 1e-6) & (ranges > 0)
        r = np.where(np.isfinite(ranges), np.minimum(ranges, max_range), max_range)
        a = angles + yaw
        ca, sa = np.cos(a), np.sin(a)
        step = c.ray_step * self.resolution
        s = np.arange(0.0, max_range, step, dtype=np.float32)
        free = s[None, :] < (r[:, None] - step).astype(np.float32)    # stop short of the hit
        fx = (np.float32(x0) + ca[:, None].astype(np.float32) * s[None, :])[free]
        fy = (np.float32(y0) + sa[:, None].astype(np.float32) * s[None, :])[free]
        # each cell counts once per scan; a cell hit by one ray is not freed by another
        n_cells = self.height * self.width
        mark = np.zeros(n_cells + 1, dtype=np.int8)                # last slot: outside the grid
        f = self._flat(fx, fy)
        mark[np.where(f >= 0, f, n_cells)] = 1
        h = self._flat(x0 + ca[hit] * r[hit], y0 + sa[hit] * r[hit])
        mark[np.where(h >= 0, h, n_cells)] = 2
        mark[n_cells] = 0
        free_cells = np.flatnonzero(mark == 1)
        hit_cells = np.flatnonzero(mark == 2)
        lo = self.log_odds.reshape(-1)
        lo[free_cells] += c.l_free
        lo[hit_cells] += c.l_occ
        np.clip(lo, c.l_min, c.l_max, out=lo)
        seen = self.seen.reshape(-1)
        seen[free_cells] = True
        seen[hit_cells] = True

    def occupied(self) -> np.ndarray:
        return self.log_odds > self.config.occupied_threshold

    def traversability_map(self, inflate: bool = True) -> np.ndarray:
        """(H, W) float32: 0 on (inflated) obstacles, 1 on free cells, unknown_prior elsewhere."""
        import cv2

        c = self.config
        m = np.where(self.seen, 1.0, c.unknown_prior).astype(np.float32)
        occ = self.occupied().astype(np.uint8)
        n = int(math.ceil(c.inflation_radius / self.resolution))
        if inflate and n > 0 and occ.any():
            yy, xx = np.mgrid[-n : n + 1, -n : n + 1]
            disc = ((xx * xx + yy * yy) * self.resolution ** 2 <= c.inflation_radius ** 2 + 1e-9).astype(np.uint8)
            occ = cv2.dilate(occ, disc)
        m[occ.astype(bool)] = 0.0
        return m
