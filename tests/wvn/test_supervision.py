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


def test_one_stalled_tick_through_the_configured_generator_by_hand():
    """The generator's filter takes Q, R and P0 from the config: one tick of a stall at the
    commanded speed (error 1) from x = 0, P = P0 (docs/ARCHITECTURE.md, "WVN")."""
    gen = SupervisionGenerator()            # Q 0.1, R 10, P0 0.1, slope 20, cutoff 0.25
    label = gen.update(0.8, 0.0)
    # P = 0.1 + 0.1 = 0.2; |nu| / sqrt(R) = 0.316 <= 0.5: weight 1; K = 0.2 / 10.2
    assert gen.kf.x == pytest.approx(0.2 / 10.2, rel=1e-12)
    assert label == pytest.approx(1 / (1 + math.exp(-20 * (0.25 - 0.2 / 10.2))), rel=1e-12)   # 0.99013
    assert gen.kf.p == pytest.approx((1 - 0.2 / 10.2) * 0.2, rel=1e-12)
    # another configuration: Q 0.3, R 5, P0 0.1 -> P = 0.4, K = 0.4 / 5.4
    gen = SupervisionGenerator(WvnConfig(kf_process_noise=0.3, kf_measurement_noise=5.0, kf_initial_cov=0.1))
    gen.update(0.8, 0.0)
    assert gen.kf.x == pytest.approx(0.4 / 5.4, rel=1e-12)


def test_the_huber_weight_shrinks_a_large_innovation():
    # Q 1, R 1, P0 0: P = 1, |nu| = 2 > 0.5 -> w = 0.5 / 2 = 0.25, K = 0.25 * 1 / 2 = 0.125
    kf = KalmanFilter1D(1.0, 1.0, 0.0)
    assert kf.update(2.0) == pytest.approx(0.25, rel=1e-12)
    assert kf.p == pytest.approx(0.875, rel=1e-12)
    kf = KalmanFilter1D(1.0, 4.0, 0.0)                 # |nu| / sqrt(R) = 0.5: at the bound, weight 1
    assert kf.update(1.0) == pytest.approx(0.2, rel=1e-12)


def test_the_label_is_the_clamped_sigmoid_and_the_error_its_normalisations():
    assert label_from_error(0.25, 20.0, 0.25) == 0.5
    assert label_from_error(0.3, 20.0, 0.25) == pytest.approx(1 / (1 + math.e), rel=1e-12)
    assert label_from_error(0.5, 20.0, 0.25) == pytest.approx(1 / (1 + math.exp(5)), rel=1e-12)   # 0.00669
    assert label_from_error(0.6, 20.0, 0.25) == 0.001                                            # clamped
    assert tracking_error(0.8, 0.4) == pytest.approx(0.25)                # (0.4 / 0.8)^2
    assert tracking_error(0.1, 0.0) == pytest.approx(0.25)                # floor 0.2: (0.1 / 0.2)^2
    assert tracking_error(-0.8, 0.0) == pytest.approx(1.0)                # reversing: |v_cmd|
    assert tracking_error(0.8, 0.2, "fixed") == pytest.approx(0.18)       # 0.6^2 / 2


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
