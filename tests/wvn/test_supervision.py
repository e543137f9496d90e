"""WVN's supervision label from twists: free driving high, a stall low, slip in between; and
the simulator's mud, tall grass and contacts change the achieved speed enough to show."""
from __future__ import annotations

import math

import pytest

from chungus_bullet.sim.simulator import SimConfig, Simulator
from chungus_bullet.wvn.config import WvnConfig
from chungus_bullet.wvn.supervision import KalmanFilter1D, SupervisionGenerator, label_from_error, tracking_error

from ..sim.test_simulator import LANE, LANES_OBJECTS, LANES_ZONES, small_spec


def steady(v_cmd, v, config=WvnConfig(), n=100):
    gen = SupervisionGenerator(config)
    for _ in range(n):
        gen.update(v_cmd, v)
    return gen.label


def test_free_driving_is_high_a_stall_is_low_and_slip_in_between():
    assert steady(0.8, 0.8) > 0.99
    assert steady(0.8, 0.0) < 0.01                       # a stall at the cruise speed
    assert steady(0.3, 0.0) < 0.01                       # ... and at a crawl: relative to the command
    assert steady(0.8, 0.4) == pytest.approx(0.5, abs=0.02)   # half the commanded speed
    assert 0.1 < steady(0.8, 0.36) < 0.4                 # mud's traction 0.45
    assert steady(0.8, 0.56) > 0.9                       # tall grass's 0.7: passable
    assert steady(0.0, 0.0) > 0.99                       # standing still is no evidence of anything


def test_wvns_own_normalisation_barely_reacts_at_jackal_speeds():
    fixed = WvnConfig(speed_norm="fixed")
    assert steady(0.5, 0.0, fixed) == pytest.approx(0.924, abs=0.005)   # the fact sheet's 0.92
    assert steady(0.8, 0.0, fixed) < 0.8


def test_the_kalman_filter_smooths_over_about_ten_updates():
    kf = KalmanFilter1D(0.1, 10.0, 0.1)
    xs = [kf.update(1.0) for _ in range(10)]
    assert 0.4 < xs[-1] < 0.8 and xs[0] < 0.1            # one spike does not make a label
    assert label_from_error(10.0, 20, 0.25) == 0.001 and label_from_error(-10, 20, 0.25) == 1.0
    assert tracking_error(0.8, 0.8) == 0.0 and math.isclose(tracking_error(0.8, 0.0), 1.0)


@pytest.fixture(scope="module")
def sim():
    zones = LANES_ZONES + [{"class": "tall_grass", "shape": "rect", "center": [7.0, 12.0], "size": [10.0, 2.0]}]
    s = Simulator(small_spec(LANES_OBJECTS, zones), SimConfig(renderer="tiny"), seed=0)
    yield s
    s.close()


@pytest.mark.parametrize("lane, y, lo, hi", [("free", LANE["free"], 0.95, 1.0), ("mud", LANE["mud"], 0.05, 0.6),
                                             ("deep_mud", LANE["deep_mud"], 0.0, 0.05), ("tree", LANE["tree"], 0.0, 0.05),
                                             ("tall_grass", 12.0, 0.6, 0.99)])
def test_labels_from_the_simulator(sim, lane, y, lo, hi):
    """Drive 0.8 m/s along a lane for 8 s: the label the last 2 s settle on."""
    gen = SupervisionGenerator()
    st = sim.reset((0.0, y, 0.0))
    labels = []
    for _ in range(80):
        st = sim.step(0.8, 0.0, 0.1)
        labels.append(gen.update(float(st.cmd[0]), float(st.vel[0])))
    assert lo <= min(labels[-20:]) and max(labels[-20:]) <= hi, (lane, st.terrain, labels[-20:])
