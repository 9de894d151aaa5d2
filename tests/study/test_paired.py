import math

import pytest
from scipy import stats

from tips_gym.study.paired import paired_difference


def test_matches_scipy_paired_t_interval():
    a = {k: 0.1 * k for k in range(10)}
    b = {k: 0.1 * k + 0.05 + 0.01 * (-1) ** k for k in range(10)}
    d = paired_difference(a, b)
    diffs = [b[k] - a[k] for k in range(10)]
    result = stats.ttest_1samp(diffs, 0.0).confidence_interval(0.95)
    assert d.n == 10 and d.better == 10 and d.worse == 0
    assert d.mean == pytest.approx(sum(diffs) / 10)
    assert (d.low, d.high) == pytest.approx((result.low, result.high))
    assert d.excludes_zero


def test_unpaired_and_failed_seeds_are_left_out():
    d = paired_difference({0: 1.0, 1: None, 2: 3.0, 3: float("nan")}, {0: 2.0, 1: 5.0, 2: 1.0})
    assert d.n == 2 and d.better == 1 and d.worse == 1
    assert d.mean == pytest.approx(-0.5)
    assert not d.excludes_zero


def test_one_pair_has_no_interval_and_none_without_pairs():
    d = paired_difference({0: 1.0}, {0: 2.0})
    assert d.n == 1 and math.isnan(d.low) and math.isnan(d.high)
    assert paired_difference({0: 1.0}, {1: 2.0}) is None


def test_bad_confidence_is_refused():
    with pytest.raises(ValueError, match="confidence"):
        paired_difference({0: 1.0}, {0: 2.0}, confidence=95)
