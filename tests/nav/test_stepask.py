"""Step trigger (nav/stepask.py): a step on the route ahead that the map calls passable."""
import numpy as np

from chungus_bullet.nav.mppi import MPPIConfig, cost_to_go
from chungus_bullet.nav.reroute import descend
from chungus_bullet.nav.stepask import StepDetector, step_on_route

RES = 0.1
ORIGIN = (0.0, 0.0)
GOAL = (9.0, 2.0)
CFG = MPPIConfig()


def _world():
    """10 m x 10 m, all measured flat ground, all called free; a 0.12 m block at x 4.0-4.2 m,
    y 1.7-2.3 m right on the route, and a 0.3 m rock off it at (4.5, 6.0)."""
    elev = np.zeros((100, 100), np.float32)
    elev[17:23, 40:42] = 0.12
    elev[58:62, 43:47] = 0.3
    return elev, np.ones((100, 100), bool), np.ones((100, 100), np.float32)


def _path(reach=8.0):
    field, o, r = cost_to_go(np.ones((100, 100), np.float32), ORIGIN, RES, GOAL, CFG)
    return descend(field, o, r, (1.0, 2.0), reach)


def test_the_block_on_the_route_is_found_and_only_while_the_map_drives_over_it():
    elev, known, trav = _world()
    c = step_on_route(_path(), elev, known, trav, ORIGIN, RES, radius=0.35)
    assert c is not None and 4.0 <= c[0] <= 4.2 and 1.7 <= c[1] <= 2.3
    # the map already calls the block an obstacle: nothing to ask
    trav[17:23, 40:42] = 0.1
    assert step_on_route(_path(), elev, known, trav, ORIGIN, RES, radius=0.35) is None
    # never measured by the depth: not a step
    trav[17:23, 40:42] = 1.0
    known[17:23, 40:42] = False
    assert step_on_route(_path(), elev, known, trav, ORIGIN, RES, radius=0.35) is None


def test_steps_beyond_reach_below_min_height_or_asked_already_are_skipped():
    elev, known, trav = _world()
    assert step_on_route(_path(reach=2.0), elev, known, trav, ORIGIN, RES, radius=0.35) is None   # 3 m away
    low = np.where(elev > 0.2, elev, 0.04 * (elev > 0)).astype(np.float32)    # a 4 cm seam: ground
    assert step_on_route(_path(), low, known, trav, ORIGIN, RES, radius=0.35) is None
    assert step_on_route(_path(), elev, known, trav, ORIGIN, RES, radius=0.35, avoid=[(4.1, 2.0)]) is None
    # the rock is off the route: with the block asked already nothing else is found
    flat = np.zeros_like(elev)
    flat[58:62, 43:47] = 0.3
    assert step_on_route(_path(), flat, known, trav, ORIGIN, RES, radius=0.35) is None


def test_detector_proposes_a_step_once_and_only_when_the_map_changed():
    elev, known, trav = _world()
    det = StepDetector(radius=0.35, reach=8.0)
    guide = cost_to_go(np.ones((100, 100), np.float32), ORIGIN, RES, GOAL, CFG)
    c = det.update(guide, (1.0, 2.0), trav, elev, known, ORIGIN, RES)
    assert c is not None and 4.0 <= c[0] <= 4.2
    assert det.update(guide, (1.0, 2.0), trav, elev, known, ORIGIN, RES) is None      # same map array
    assert det.update(guide, (1.0, 2.0), trav.copy(), elev, known, ORIGIN, RES) is None   # asked already
    assert det.update(None, (1.0, 2.0), trav.copy(), elev, known, ORIGIN, RES) is None


def test_detector_takes_the_measured_mask_as_a_function_called_only_when_it_looks():
    elev, known, trav = _world()
    det = StepDetector(radius=0.35, reach=8.0)
    guide = cost_to_go(np.ones((100, 100), np.float32), ORIGIN, RES, GOAL, CFG)
    calls = []
    fn = lambda: calls.append(1) or known
    assert det.update(guide, (1.0, 2.0), trav, elev, fn, ORIGIN, RES) is not None and calls == [1]
    assert det.update(guide, (1.0, 2.0), trav, elev, fn, ORIGIN, RES) is None and calls == [1]   # same map
