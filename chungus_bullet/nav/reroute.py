"""Re-route trigger: ask about what just closed the way (not a paper trigger; opt-in).

The controller's guide is a Dijkstra cost-to-go over the BEV map (nav/mppi.py). When new views
make the route the robot was following much longer - the guide's cost at the robot rose by more
than `jump` m-equivalent and by more than `ratio` against the guides of the last `window` s (a
way closes a few cells per view) - something the camera saw closed the way. If that something is
a misprediction, the novelty trigger never asks about it: in lot seed 4 the young head calls the
edge of a dirt footpath beyond the curb's gap an obstacle, the map closes the gap, and the robot
searches the curb for 100 s without a novel frame (every frame looks like the lot). This module
finds the culprit instead:

1. walk the *earlier* guide downhill from the robot (its route before the views that closed it);
2. along it, within `reach` m, the points that the new footprint-eroded map calls lethal and the
   map it was planned on did not (else the same for risky: below `risky`);
3. at the first of them that has one, the lowest cell of the raw (uneroded) map within the
   robot's radius that lies on flat ground (`flat_ground`: level with the ground, no step - a
   curb, a block or a rock is geometry, not a question) and was not asked about within 1 m.

The episode then asks, in the first frame of the next 5 s that shows that cell, with the cell's
pixel as one end of the intra pair (hil/selection.select_target): if the head was wrong, the label
opens the way again; if it was right (mud, water), one image is spent confirming it. The geometry
only chooses what to ask about; the map's values still come from the head alone.

Pure numpy on arrays; no pybullet.
"""
from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np

from ..hil.asks import AskRequest, Reason
from .mppi import bilinear, lookup

_STEPS = ((0, 1), (1, 0), (0, -1), (-1, 0), (1, 1), (1, -1), (-1, 1), (-1, -1))


def descend(field: np.ndarray, origin, res: float, xy, max_length: float) -> np.ndarray:
    """(N, 2) world points of the steepest-descent walk (8-neighbour, cell by cell) on a
    cost-to-go `field` from `xy`, until a local minimum (the goal) or once it has walked
    `max_length` metres."""
    h, w = field.shape
    r = int(np.clip(math.floor((xy[1] - origin[1]) / res), 0, h - 1))
    c = int(np.clip(math.floor((xy[0] - origin[0]) / res), 0, w - 1))
    pts = [(origin[0] + (c + 0.5) * res, origin[1] + (r + 0.5) * res)]
    length = 0.0
    while length < max_length:
        best, step = field[r, c], None
        for dr, dc in _STEPS:
            rr, cc = r + dr, c + dc
            if 0 <= rr < h and 0 <= cc < w and field[rr, cc] < best:
                best, step = field[rr, cc], (dr, dc)
        if step is None:
            break
        r, c = r + step[0], c + step[1]
        length += res * math.hypot(*step)
        pts.append((origin[0] + (c + 0.5) * res, origin[1] + (r + 0.5) * res))
    return np.asarray(pts, dtype=np.float64)


def path_along(path: np.ndarray) -> np.ndarray:
    """(N,) metres along an (N, 2) polyline from its first point."""
    return np.concatenate([[0.0], np.cumsum(np.hypot(*np.diff(path, axis=0).T))])


def disc_window(point, origin, res: float, radius: float, shape, avoid=(), avoid_radius: float = 1.0):
    """The grid cells within `radius` (+ half a cell) of world `point`, less those within
    `avoid_radius` of a point in `avoid`: (rows, cols, centre xs, centre ys, (rows, cols) bool
    mask), or None when the window is off the grid."""
    h, w = shape
    n = int(math.ceil(radius / res))
    px, py = point
    r0 = int(math.floor((py - origin[1]) / res))
    c0 = int(math.floor((px - origin[0]) / res))
    rs = np.arange(max(r0 - n, 0), min(r0 + n + 1, h))
    cs = np.arange(max(c0 - n, 0), min(c0 + n + 1, w))
    if rs.size == 0 or cs.size == 0:
        return None
    cy = origin[1] + (rs + 0.5) * res
    cx = origin[0] + (cs + 0.5) * res
    ok = (cx[None, :] - px) ** 2 + (cy[:, None] - py) ** 2 <= (radius + 0.5 * res) ** 2
    for ax, ay in avoid:
        ok &= (cx[None, :] - ax) ** 2 + (cy[:, None] - ay) ** 2 > avoid_radius ** 2
    return rs, cs, cx, cy, ok


def culprit_cell(path: np.ndarray, trav: np.ndarray, raw: np.ndarray, origin, res: float,
                 radius: float, lethal: float, risky: float, before: np.ndarray | None = None,
                 flat: np.ndarray | None = None, avoid=(), avoid_radius: float = 1.0
                 ) -> np.ndarray | None:
    """World (x, y) of the raw-map cell that closes `path`: along the path, the points whose
    eroded value (`trav`) is below `lethal` (else below `risky`) and, with `before` (the eroded
    map the path was planned on), was not so then; at the first of them that has one, the lowest
    `raw` cell within `radius`. With `flat` (bool grid: the depth says level ground there), only
    flat cells count - where the head's obstacle has no height, it may be a misprediction; a curb
    or a block is not asked about. Cells within `avoid_radius` of a point in `avoid` (asked
    already) are skipped. None when nothing qualifies."""
    if len(path) == 0:
        return None
    vals = lookup(trav, origin, res, path[:, 0], path[:, 1], 1.0)
    was = (lookup(before, origin, res, path[:, 0], path[:, 1], 1.0) if before is not None
           else np.ones_like(vals))
    for thr in (lethal, risky):
        for k in np.nonzero((vals < thr) & (was >= thr))[0]:
            disc = disc_window(path[k], origin, res, radius, raw.shape, avoid, avoid_radius)
            if disc is None:
                continue
            rs, cs, cx, cy, ok = disc
            win = raw[np.ix_(rs, cs)].astype(np.float64)
            if flat is not None:
                ok &= flat[np.ix_(rs, cs)]
            win = np.where(ok & (win < thr), win, np.inf)
            if np.isfinite(win).any():
                i, j = np.unravel_index(int(np.argmin(win)), win.shape)
                return np.array([cx[j], cy[i]])
    return None


def flat_ground(elevation: np.ndarray, known: np.ndarray, ground: float = 0.0, tol: float = 0.05
                ) -> np.ndarray:
    """(H, W) bool: measured cells within `tol` of the ground height whose 3x3 neighbourhood
    differs by less than `tol` (no step: not a curb, a block, a rock's flank)."""
    import cv2

    e = np.where(known, elevation, np.float32(ground)).astype(np.float32)
    k = np.ones((3, 3), np.uint8)
    return known & (np.abs(e - ground) < tol) & (cv2.dilate(e, k) - cv2.erode(e, k) < tol)


@dataclass
class RerouteDetector:
    """Watches the guide; `update` returns the culprit's world (x, y) when the route from where the
    robot stands got much longer than it was under the guide of up to `window` s ago (the map
    closes a way gradually, a few cells per view, so one recomputation to the next barely moves)."""
    jump: float = 10.0          # [m-equivalent] rise of the guide's cost at the robot ...
    ratio: float = 1.2          # ... and the factor it rose by
    window: float = 15.0        # [s] compared with the guides of this long ago and since
    reach: float = 6.0          # [m] look this far along the earlier route (about the map's
                                #     fusion range: beyond it the camera has not looked)
    radius: float = 0.35        # [m] robot radius (the eroded map's disc)
    lethal: float = 0.2
    risky: float = 0.45

    def __post_init__(self):
        self._fields: list = []     # [(t, field, origin, res, eroded map)] of the recent guides, oldest first
        self._goal = None
        self.asked: list = []       # culprits asked about (never twice within 1 m)

    def update(self, t: float, guide, goal, xy, trav: np.ndarray, raw: np.ndarray, map_origin,
               map_res: float, flat_fn=None, can_ask: bool = True) -> np.ndarray | None:
        """Call after each controller solve at sim time `t`. `guide`: the controller's (field,
        origin, res) toward `goal`; `trav`/`raw`: the eroded / raw BEV maps (`map_origin`, `map_res`;
        a new array whenever the map changes - kept by reference, not copied). `can_ask` False
        (another ask is pending, or the last re-route ask is too recent): the guide is recorded but
        nothing fires, so a closing seen then is still asked about once the caller can ask."""
        if guide is None:
            return None
        if goal != self._goal:
            self._fields, self._goal = [], goal
        if self._fields and self._fields[-1][1] is guide[0]:
            return None                                     # not recomputed since the last call
        self._fields = [f for f in self._fields if t - f[0] <= self.window]
        x, y = np.array([xy[0]], float), np.array([xy[1]], float)
        new = float(bilinear(guide[0], guide[1], guide[2], x, y)[0])
        worst, ref = 0.0, None
        for f in self._fields:
            old = float(bilinear(f[1], f[2], f[3], x, y)[0])
            if new - old > worst and new > self.ratio * max(old, 1e-6):
                worst, ref = new - old, f
        self._fields.append((t, guide[0], guide[1], guide[2], trav))
        if ref is None or worst <= self.jump or not can_ask:
            return None
        path = descend(ref[1], ref[2], ref[3], xy, self.reach)
        flat = flat_fn() if flat_fn is not None else None
        c = culprit_cell(path, trav, raw, map_origin, map_res, self.radius, self.lethal, self.risky, ref[4],
                         flat, self.asked)
        if c is not None:
            self._fields = self._fields[-1:]                # fire once per closing
            self.asked.append((float(c[0]), float(c[1])))
        return c


class RerouteTrigger:
    """The episode's re-route trigger: after each controller solve, an AskRequest (hil/asks.py)
    for the cell that closed the way, to be asked in the first frame of the next `look_ticks`
    ticks that shows it; at most one per `interval_s` s of driving."""

    def __init__(self, detector: RerouteDetector, interval_s: float, look_ticks: int):
        self.detector = detector
        self.interval_s = float(interval_s)
        self.look_ticks = int(look_ticks)
        self.last = -math.inf          # drive time of the last request

    def update(self, drive_t: float, tick: int, ctrl, xy, method):
        """`ctrl`: the controller after its solve (its guide); `method`: a vision method (its map).
        The AskRequest, or None."""
        mp = method.map
        trav, origin, res = method.bev()
        can_ask = method.can_request and drive_t - self.last >= self.interval_s
        culprit = self.detector.update(drive_t, ctrl.guide, ctrl.guide_goal, xy, trav, method.traction(), origin, res,
                                       lambda: flat_ground(mp.elevation, mp.known_mask(), mp.config.ground_height),
                                       can_ask=can_ask)
        if culprit is None:
            return None
        self.last = drive_t
        target = (float(culprit[0]), float(culprit[1]), mp.height_at(culprit))
        return AskRequest(Reason.REROUTE, target, tick + self.look_ticks)
