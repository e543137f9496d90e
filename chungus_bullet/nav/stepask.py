"""Step trigger: ask about a step on the route that the map would let the robot drive over
(not a paper trigger; opt-in).

The mirror of the re-route trigger (nav/reroute.py). There the head calls flat ground an
obstacle and the way closes; here the head calls an obstacle ground and nothing closes. At night
a lit parking block the head has never been taught about gets a "ground" score, the familiarity
gate caps it at risky, the controller drives a route across it, and no trigger fires: the frame
looks like every other frame of the lot (image-level novelty), and no route got longer.

The depth camera does see the block: its cells stand 0.12 m above the ground in the elevation
map. So, after each controller solve:

1. walk the controller's guide downhill from the robot (the route it is about to drive), up to
   `reach` m;
2. along it (nearest first, from `start` m on: nearer than that the camera cannot see the
   ground), the cells within the robot's radius that the depth measured at least `min_height`
   above the ground and whose map value lets the robot through (at least `passable`);
3. the highest of them at the first path point that has one, unless a cell within `avoid_radius`
   was asked about already.

The episode then asks in the next frame that shows the cell, with the cell's pixel as one end of
the intra pair (hil/selection.select_target), but only when the head cannot vouch for that pixel
(it is unfamiliar to the head's reconstruction and the head calls it ground: hil/loop.py); tall
grass, a step the head was taught is passable, is not asked about again. The geometry only
chooses what to ask about; the map's values still come from the head alone.

Pure numpy on arrays; no pybullet.
"""
from __future__ import annotations

import numpy as np

from .reroute import descend, disc_window, path_along


def step_on_route(path: np.ndarray, elevation: np.ndarray, known: np.ndarray, trav: np.ndarray,
                  origin, res: float, radius: float, ground: float = 0.0, min_height: float = 0.06,
                  passable: float = 0.2, start: float = 0.8, avoid=(), avoid_radius: float = 1.0
                  ) -> np.ndarray | None:
    """World (x, y) of the first step along `path` ((N, 2) world points, from the robot on) that
    the map lets the robot drive over: a measured (`known`) cell within `radius` of a path point
    whose `elevation` is at least `min_height` above `ground` and whose raw map value `trav` is at
    least `passable`; of those at the first path point (at least `start` m along the path) that
    has one, the highest. Cells within `avoid_radius` of a point in `avoid` are skipped. None when
    nothing qualifies."""
    if len(path) == 0:
        return None
    along = path_along(path)
    for k in np.nonzero(along >= start)[0]:
        disc = disc_window(path[k], origin, res, radius, elevation.shape, avoid, avoid_radius)
        if disc is None:
            continue
        rs, cs, cx, cy, ok = disc
        win = elevation[np.ix_(rs, cs)].astype(np.float64) - ground
        ok &= known[np.ix_(rs, cs)] & (win >= min_height) & (trav[np.ix_(rs, cs)] >= passable)
        if ok.any():
            i, j = np.unravel_index(int(np.argmax(np.where(ok, win, -np.inf))), win.shape)
            return np.array([cx[j], cy[i]])
    return None


class StepDetector:
    """`update` returns the world (x, y) of a step on the guide's route ahead that the map calls
    passable (`step_on_route`), at most once per `avoid_radius` of the world."""

    def __init__(self, radius: float = 0.35, reach: float = 3.5, min_height: float = 0.06,
                 passable: float = 0.2, start: float = 0.8, avoid_radius: float = 1.0):
        self.radius, self.reach, self.min_height = radius, reach, min_height
        self.passable, self.start, self.avoid_radius = passable, start, avoid_radius
        self.asked: list = []           # steps already proposed (never twice within avoid_radius)
        self._last_raw = None           # the map last looked at (it changes only with a new frame)

    def update(self, guide, xy, raw: np.ndarray, elevation: np.ndarray, known, map_origin,
               map_res: float, ground: float = 0.0) -> np.ndarray | None:
        """`guide`: the controller's (field, origin, res); `raw`: the uneroded BEV map; `elevation`:
        the height layer, `known`: where it was measured (a bool grid, or a function returning one,
        called only when needed; same grid as `raw`). Looks only when `raw` is a new array (the map
        changed): between frames nothing new can be found."""
        if guide is None or raw is self._last_raw:
            return None
        self._last_raw = raw
        path = descend(guide[0], guide[1], guide[2], xy, self.reach)
        known = known() if callable(known) else known
        c = step_on_route(path, elevation, known, raw, map_origin, map_res, self.radius, ground,
                          self.min_height, self.passable, self.start, self.asked, self.avoid_radius)
        if c is not None:
            self.asked.append((float(c[0]), float(c[1])))
        return c
