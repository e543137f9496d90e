"""campaign/stats.py: the Wilson interval, the exact sign test and the median, by hand."""
import math

import pytest

from chungus_bullet.campaign.stats import median, sign_test, wilson


def test_wilson_and_the_sign_test_by_hand():
    lo, hi = wilson(9, 10)
    assert lo == pytest.approx(0.596, abs=1e-3) and hi == pytest.approx(0.982, abs=1e-3)
    assert wilson(0, 10)[0] == 0.0 and wilson(0, 0) == (0.0, 1.0)
    assert sign_test(10, 0) == pytest.approx(2 / 1024) and sign_test(8, 2) == pytest.approx(0.109375)
    assert sign_test(3, 3) == 1.0 and sign_test(0, 0) == 1.0


def test_the_interval_never_excludes_the_rate_itself():
    for k, n in [(0, 1), (0, 3), (1, 1), (3, 3), (2, 3), (0, 10), (10, 10)]:
        lo, hi = wilson(k, n)
        assert lo <= k / n <= hi


def test_wilson_hand_worked_at_one_of_four():
    # p = 0.25, z^2 = 3.8415: centre (0.25 + 0.4802) / 1.9604 = 0.37247,
    # half-width 1.95996 sqrt(0.046875 + 0.060025) / 1.9604 = 0.32682
    lo, hi = wilson(1, 4)
    assert lo == pytest.approx(0.04564, abs=2e-4) and hi == pytest.approx(0.69929, abs=2e-4)
    assert wilson(10, 10)[1] == 1.0 and wilson(10, 10)[0] == pytest.approx(0.7225, abs=1e-3)


def test_sign_test_hand_worked_tails():
    assert sign_test(1, 4) == pytest.approx(2 * (1 + 5) / 32)      # 0.375
    assert sign_test(4, 1) == sign_test(1, 4)                       # two-sided: symmetric
    assert sign_test(0, 3) == pytest.approx(0.25)
    assert sign_test(2, 3) == 1.0                                   # 2 * 0.5 capped at 1


def test_median_of_even_and_odd_counts():
    assert median([1, 2, 3, 4]) == 2.5                               # the two middles' mean
    assert median([4, 1, 3, 2]) == 2.5                               # sorted first
    assert median([3, 1, 2]) == 2.0
    assert median([5, None, 1]) == 3.0                               # a missing value is left out
    assert median([7]) == 7.0
    assert math.isnan(median([])) and math.isnan(median([None]))


def test_the_interval_stays_in_0_1_where_rounding_would_leave_it():
    # 16 / 16: c + h is 1 + 2.2e-16 in floating point; the interval's top is 1 exactly
    assert wilson(16, 16)[1] == 1.0 and wilson(40, 40)[1] == 1.0
    assert wilson(0, 16)[0] == 0.0 and wilson(0, 0) == (0.0, 1.0)
