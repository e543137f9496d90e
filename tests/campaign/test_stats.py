"""campaign/stats.py: the Wilson interval, the exact sign test and the median, by hand."""
import pytest

from chungus_bullet.campaign.stats import sign_test, wilson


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
