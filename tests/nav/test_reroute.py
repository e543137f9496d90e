"""Re-route trigger (nav/reroute.py): the guide's downhill walk, the culprit cell, the detector."""
import numpy as np

from chungus_bullet.nav.mppi import MPPIConfig, cost_to_go
from chungus_bullet.nav.reroute import RerouteDetector, culprit_cell, descend

RES = 0.1
T = 0.0
ORIGIN = (0.0, 0.0)
GOAL = (9.0, 2.0)
CFG = MPPIConfig()


def _open_map():
    return np.ones((100, 100), np.float32)         # 10 m x 10 m, all free


def _walled_map(gap=False):
    m = _open_map()
    m[:, 50:53] = 0.05                              # a wall across x = 5.0-5.3 m ...
    if gap:
        m[85:, 50:53] = 1.0                         # ... with a way round at y >= 8.5 m
    return m


def test_descend_walks_the_guide_to_the_goal():
    field, o, r = cost_to_go(_open_map(), ORIGIN, RES, GOAL, CFG)
    path = descend(field, o, r, (1.0, 2.0), 100.0)
    assert np.hypot(*(path[-1] - GOAL)) < 0.3
    assert np.all(np.diff(path[:, 0]) >= 0)        # straight at the goal: x only grows
    assert np.abs(path[:, 1] - 2.0).max() < 0.3
    short = descend(field, o, r, (1.0, 2.0), 2.0)
    assert 2.0 <= np.hypot(*(short[-1] - short[0])) <= 2.0 + 0.3     # stops once it walked 2 m


def test_culprit_is_the_lowest_raw_cell_where_the_route_closes():
    field, o, r = cost_to_go(_open_map(), ORIGIN, RES, GOAL, CFG)
    path = descend(field, o, r, (1.0, 2.0), 8.0)
    raw = _walled_map()
    raw[20, 51] = 0.0                               # the worst cell of the wall, on the route
    trav = np.minimum(raw, np.roll(raw, 3, axis=1))  # eroded: the wall grows toward the robot
    c = culprit_cell(path, trav, raw, ORIGIN, RES, radius=0.35, lethal=0.2, risky=0.45)
    assert c is not None and abs(c[0] - 5.15) < 0.06 and abs(c[1] - 2.05) < 0.06
    assert culprit_cell(path, _open_map(), _open_map(), ORIGIN, RES, 0.35, 0.2, 0.45) is None


def test_detector_fires_when_a_view_closes_the_way():
    det = RerouteDetector(jump=5.0, ratio=1.3)
    xy = (1.0, 2.0)
    before = cost_to_go(_open_map(), ORIGIN, RES, GOAL, CFG)
    assert det.update(T, before, GOAL, xy, _open_map(), _open_map(), ORIGIN, RES) is None   # first guide
    assert det.update(T, before, GOAL, xy, _open_map(), _open_map(), ORIGIN, RES) is None   # not recomputed
    walled = _walled_map(gap=True)
    after = cost_to_go(walled, ORIGIN, RES, GOAL, CFG)
    c = det.update(T, after, GOAL, xy, walled, walled, ORIGIN, RES)
    assert c is not None and 5.0 <= c[0] <= 5.3 and abs(c[1] - 2.0) < 0.5
    # the same map again: no new jump; a new goal: compared with nothing
    assert det.update(T, cost_to_go(walled, ORIGIN, RES, GOAL, CFG), GOAL, xy, walled, walled, ORIGIN, RES) is None
    other = (9.0, 3.5)
    assert det.update(T, cost_to_go(_open_map(), ORIGIN, RES, other, CFG), other, xy, walled, walled, ORIGIN, RES) is None


def test_detector_ignores_a_small_detour():
    det = RerouteDetector()
    xy = (1.0, 2.0)
    det.update(T, cost_to_go(_open_map(), ORIGIN, RES, GOAL, CFG), GOAL, xy, _open_map(), _open_map(), ORIGIN, RES)
    m = _open_map()
    m[15:25, 50:53] = 0.05                           # a post 1 m wide: a short way round
    assert det.update(T, cost_to_go(m, ORIGIN, RES, GOAL, CFG), GOAL, xy, m, m, ORIGIN, RES) is None


def test_culprit_on_flat_ground_only_and_never_twice():
    from chungus_bullet.nav.reroute import flat_ground
    field, o, r = cost_to_go(_open_map(), ORIGIN, RES, GOAL, CFG)
    path = descend(field, o, r, (1.0, 2.0), 8.0)
    raw = _open_map()
    raw[:, 30:33] = 0.05                            # a curb across x = 3.0-3.3 m (it has height) ...
    raw[15:25, 60:63] = 0.05                        # ... and a flat false obstacle at x = 6.0-6.3 m
    elev = np.zeros_like(raw)
    elev[:, 30:33] = 0.15
    flat = flat_ground(elev, np.ones_like(raw, bool))
    assert not flat[20, 31] and not flat[20, 29] and flat[20, 61] and flat[20, 10]
    c = culprit_cell(path, raw, raw, ORIGIN, RES, 0.35, 0.2, 0.45, flat=flat)
    assert c is not None and 6.0 <= c[0] <= 6.3                 # the curb is skipped
    assert culprit_cell(path, raw, raw, ORIGIN, RES, 0.35, 0.2, 0.45, flat=flat, avoid=[tuple(c)]) is None
    assert 3.0 <= culprit_cell(path, raw, raw, ORIGIN, RES, 0.35, 0.2, 0.45)[0] <= 3.3   # without: the curb


def test_a_closing_seen_while_it_cannot_ask_fires_once_it_can():
    """While another ask is pending (or the last one is too recent) the detector records the guide
    but neither fires nor marks the culprit as asked: the closing is asked about later."""
    det = RerouteDetector(jump=5.0, ratio=1.3)
    xy = (1.0, 2.0)
    det.update(T, cost_to_go(_open_map(), ORIGIN, RES, GOAL, CFG), GOAL, xy, _open_map(), _open_map(), ORIGIN, RES)
    walled = _walled_map(gap=True)
    after = cost_to_go(walled, ORIGIN, RES, GOAL, CFG)
    assert det.update(T, after, GOAL, xy, walled, walled, ORIGIN, RES, can_ask=False) is None
    assert det.asked == []
    again = cost_to_go(walled, ORIGIN, RES, GOAL, CFG)          # the next recomputation, same map
    c = det.update(T + 1.0, again, GOAL, xy, walled, walled, ORIGIN, RES, can_ask=True)
    assert c is not None and 5.0 <= c[0] <= 5.3
    assert len(det.asked) == 1
