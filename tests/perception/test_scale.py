"""perception/scale.py: the navigation scale, by hand-worked values."""
import numpy as np
import pytest

from chungus_bullet.perception import scale


def test_calibration_takes_the_medians_of_the_better_and_the_worse_sides():
    p = np.array([0.1, 0.2, 0.3, 0.7, 0.8, 0.9], np.float32)
    # pairs (a, b, t): t > 0 says b is the more traversable, t < 0 says a is
    ia, ib, t = [0, 1, 5], [3, 4, 2], [1, 1, -1]
    # better sides: 3, 4 (t > 0) and 5 (t < 0) -> median of 0.7, 0.8, 0.9; worse: 0, 1, 2 -> 0.2
    lo, hi = scale.fit_calibration(p, ia, ib, t)
    assert (lo, hi) == pytest.approx((0.2, 0.8))
    cal = scale.calibrate(np.array([0.2, 0.5, 0.8, 0.95], np.float32), (lo, hi))
    assert cal.dtype == np.float32 and cal == pytest.approx([0.0, 0.5, 1.0, 1.0])


def test_sides_alike_fall_back_to_the_percentiles_and_all_alike_to_none():
    p = np.linspace(0.0, 1.0, 21, dtype=np.float32)
    # one unequal pair whose sides score the same: the 5th and 95th percentiles set the scale
    assert scale.fit_calibration(p, [10], [10], [1]) == pytest.approx((0.05, 0.95))
    assert scale.fit_calibration(np.full(5, 0.4), [0], [1], [1]) is None   # nothing to stretch
    assert scale.fit_calibration(p, [0, 1], [2, 3], [0, 0]) is None        # only "equal" answers


def test_without_a_calibration_the_output_is_kept_or_neutral():
    raw = np.array([0.1, 0.6], np.float32)
    assert np.array_equal(scale.calibrate(raw, None), raw)
    assert np.array_equal(scale.calibrate(raw, None, labels_alike=True), [0.5, 0.5])


def test_familiarity_is_linear_between_the_two_multiples_of_the_reference():
    e = np.arange(1, 101, dtype=np.float32)           # 95th percentile: 95.05
    ref = scale.fit_familiarity(e)
    assert ref == pytest.approx(95.05)
    assert scale.fit_familiarity([1.0]) is None
    nov = np.array([0.0, 2.5, 3.75, 5.0, 9.0], np.float32) * ref
    assert scale.familiarity(nov, ref) == pytest.approx([1.0, 1.0, 0.5, 0.0, 0.0], abs=1e-6)
    assert scale.familiarity(nov, None) is None


def test_an_unfamiliar_pixel_is_pulled_to_the_cap_and_an_obstacle_stays():
    trav = np.array([0.9, 0.9, 0.9, 0.1], np.float32)
    conf = np.array([1.0, 0.0, 0.5, 0.0], np.float32)
    # cap 0.4: familiar 0.9 stays, unfamiliar 0.9 -> 0.4, half familiar 0.4 + 0.5 x 0.5 = 0.65,
    # an unfamiliar obstacle 0.1 stays 0.1 (min with cap + (0.1 - 0.4) x 0 = 0.4)
    assert scale.cap_unfamiliar(trav, conf) == pytest.approx([0.9, 0.4, 0.65, 0.1])
    assert scale.cap_unfamiliar(trav, None) is trav


def test_collapse_needs_unequal_pairs_a_high_loss_and_no_spread():
    flat = np.full(20, 0.5, np.float32)
    spread = np.linspace(0.0, 1.0, 20, dtype=np.float32)
    assert scale.collapsed(flat, [1, -1], loss_last=0.5)
    assert not scale.collapsed(spread, [1, -1], loss_last=0.5)
    assert not scale.collapsed(flat, [1, -1], loss_last=0.05)       # the loss went down
    assert not scale.collapsed(flat, [0, 0], loss_last=0.5)         # only "equal" pairs
