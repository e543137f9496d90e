"""Slip trigger: ask about the ground the robot is losing traction on (not a paper trigger; opt-in).

Why: at night the head maps the pond and its ring of mud like the lawn, and no image-level or
pixel-level trigger tells them apart (docs/RESULTS_NAV.md, "why nothing asks about the night
water"): the robot drives into the mud and on into the water, where it is stuck for good. The
wheels do tell: on mud (traction 0.45) the robot achieves under half the forward speed it is
commanded, against 0.85-1.0 on pavement, gravel and short grass and 0.7 in tall grass. This is
the signal WVN learns from (velocity tracking error, DESIGN.md section 7); here it only chooses
what the person is asked about, and the map's values still come from the head alone.

So, per control tick (nav/episode.py):

1. `SlipDetector.update` fires once the achieved forward speed has stayed under `ratio` of a
   commanded speed of at least `min_cmd` for `hold` s, unless it fired within `avoid_radius`
   of here before;
2. the episode asks (HilPredictor) about the most recent camera frame that saw the ground
   under the robot's centre from at least `SEEN_FROM` m away (the camera cannot see the ground
   under the robot now), with that pixel as one end of the intra pair; the other end is where
   the robot drove with good traction (at least `GOOD` of the command), `REF_BACK` m before
   the last place it gripped (the edge of the slippery ground), when that frame shows it (else
   a pixel the head calls free, hil/selection.select_target). So the person ranks the ground the wheels slip on against the
   ground they just gripped: a pair that the wheels already say differ (a pair of two pixels
   the head calls free was answered "equal" - mud against mud - in a first version).

Pure Python on numbers; no pybullet.
"""
from __future__ import annotations

import math
from collections import deque

SEEN_FROM = 0.8     # [m] a past frame must have seen the slipping ground at least this far ahead
RECENT = 20         # camera frames kept to look for it (6 s at the episode's 3.3 Hz)
GOOD = 0.8          # achieved / commanded at or above this: the wheels grip
REF_BACK = 0.6      # [m] the reference (gripping) ground at least this far before the last gripping
                    #     position (the edge of the slippery ground)


class SlipDetector:
    """`update` returns True when the robot has been slipping (achieved < `ratio` x commanded
    forward speed, commanded >= `min_cmd` m/s) for `hold` s, at most once per `avoid_radius` m
    of the world."""

    def __init__(self, ratio: float = 0.6, min_cmd: float = 0.3, hold: float = 0.3, avoid_radius: float = 1.0):
        if not (0.0 < ratio < 1.0):
            raise ValueError(f"slip ratio must be in (0, 1), got {ratio!r}")
        self.ratio, self.min_cmd, self.hold, self.avoid_radius = ratio, min_cmd, hold, avoid_radius
        self.asked: list[tuple[float, float]] = []    # where it fired (never again within avoid_radius)
        self.reference: tuple[float, float] | None = None   # at a firing: gripping ground before the slip
        self._since: float | None = None              # sim time the current slip began
        self._good: deque = deque(maxlen=100)         # recent positions where the wheels gripped

    def update(self, t: float, xy, v_cmd: float, v: float, can_ask: bool = True) -> bool:
        """`t`: sim time [s]; `xy`: the robot's position; `v_cmd`: the forward speed commanded in
        the last step; `v`: the forward speed it achieved; `can_ask`: False while another ask is
        pending (it keeps track, and fires once it may). When it returns True, `reference` is
        the newest gripping position at least REF_BACK m before the last one (None if there is
        none)."""
        x, y = float(xy[0]), float(xy[1])
        if v_cmd >= self.min_cmd and v >= GOOD * v_cmd:
            self._good.append((x, y))
        if not (v_cmd >= self.min_cmd and v < self.ratio * v_cmd):
            self._since = None
            return False
        if self._since is None:
            self._since = t
        if t - self._since < self.hold - 1e-9 or not can_ask:
            return False
        if any(math.hypot(x - ax, y - ay) < self.avoid_radius for ax, ay in self.asked):
            return False
        self.asked.append((x, y))
        self._since = None
        # the last gripping position is the edge of the slippery ground: the reference lies
        # REF_BACK before it, clear of the edge
        edge = self._good[-1] if self._good else None
        self.reference = None if edge is None else next(
            (g for g in reversed(self._good) if math.hypot(edge[0] - g[0], edge[1] - g[1]) >= REF_BACK), None)
        return True
