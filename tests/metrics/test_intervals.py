"""Interval estimates and the verdict rule, against hand-computed values."""

from __future__ import annotations

import math

import numpy as np
import pytest

from macph.metrics import intervals as I


def test_iqm_of_five_runs_is_the_mean_of_the_middle_three() -> None:
    assert I.iqm([1.0, 2.0, 3.0, 4.0, 100.0]) == pytest.approx(3.0)
    assert I.iqm([5.0, -1.0, 2.0, 9.0, 0.0]) == pytest.approx((0.0 + 2.0 + 5.0) / 3)


def test_bootstrap_ci_of_two_runs_spans_the_resampled_means() -> None:
    """Runs (0, 1): resampled means are 0, 0.5, 1 with probability 1/4, 1/2, 1/4, so the 95 % CI is [0, 1]."""
    iv = I.interval([0.0, 1.0])
    assert (iv.value, iv.low, iv.high) == (0.5, 0.0, 1.0)


def test_identical_runs_give_a_point_interval() -> None:
    iv = I.interval([-3.0] * 5)
    assert iv.value == iv.low == iv.high == -3.0


def test_ci_contains_the_estimate_and_is_reproducible() -> None:
    x = np.array([-62.0, -58.0, -60.5, -57.0, -61.0])
    a, b = I.interval(x), I.interval(x)
    assert a == b and a.low <= x.mean() <= a.high and a.value == pytest.approx(x.mean())


def test_probability_of_improvement_counts_pairs() -> None:
    """x = (1, 2, 3), y = (0, 2, 5): pairs won 1 + 1.5 + 2 = 4.5 of 9."""
    assert I.probability_of_improvement([1.0, 2.0, 3.0], [0.0, 2.0, 5.0]).value == pytest.approx(0.5)
    assert I.probability_of_improvement([3.0, 4.0], [1.0, 2.0]).value == pytest.approx(1.0)


def test_welch_by_hand() -> None:
    """x = (1, 2, 3): mean 2, var 1; y = (4, 5, 6, 7): mean 5.5, var 5/3.
    se² = 1/3 + 5/12 = 0.75, t = −3.5 / sqrt(0.75), df = 0.75² / ((1/3)²/2 + (5/12)²/3)."""
    t, df, p = I.welch([1.0, 2.0, 3.0], [4.0, 5.0, 6.0, 7.0])
    assert t == pytest.approx(-3.5 / math.sqrt(0.75))
    assert df == pytest.approx(0.5625 / ((1 / 3) ** 2 / 2 + (5 / 12) ** 2 / 3))
    assert 0.005 < p < 0.02
    assert all(math.isnan(v) for v in I.welch([1.0, 1.0], [1.0, 1.0]))


def test_verdicts() -> None:
    assert I.verdict(I.Interval(4.0, 2.2, 5.6), 5) == "holds"
    assert I.verdict(I.Interval(-4.0, -5.6, -2.2), 5) == "does not hold"
    assert I.verdict(I.Interval(1.0, -0.5, 2.5), 5) == "inconclusive at 5 runs"


def test_compare_separated_groups() -> None:
    a = np.array([-55.0, -57.0, -56.0, -54.0, -58.0])
    b = a - 4.0
    c = I.compare(a, b)
    assert c.difference.value == pytest.approx(4.0) and c.difference.low > 0
    assert c.verdict == "holds" and c.p_value < 0.01
    assert c.t == pytest.approx(4.0 / math.sqrt(2 * 2.5 / 5))  # equal variances 2.5: se² = 2·2.5/5
    assert I.compare(b, a).verdict == "does not hold"


def test_bad_scores_are_refused() -> None:
    with pytest.raises(ValueError, match="finite"):
        I.interval([1.0, float("nan")])
    with pytest.raises(ValueError, match="at least one"):
        I.interval([])


def test_compare_reads_iqm_and_improvement_on_demand_with_the_same_numbers() -> None:
    a = np.array([-55.0, -57.0, -56.0, -54.0, -58.0, -40.0])
    b = np.array([-59.0, -56.5, -60.0, -58.0, -61.0])
    c = I.compare(a, b, reps=300, seed=3)
    assert "prob_improvement" not in vars(c)  # not bootstrapped until read
    assert c.a_iqm.value == pytest.approx(-55.5)  # middle half of 6 runs: -57, -56, -55, -54
    assert c.b_iqm.value == pytest.approx(-59.0)  # middle three of 5 runs: -60, -59, -58
    # 30 pairs: a's -55, -56, -54, -40 beat all five of b; -57 beats four; -58 beats three and ties one
    assert c.prob_improvement.value == pytest.approx(27.5 / 30)
    assert c.prob_improvement == I.probability_of_improvement(a, b, reps=300, seed=3)
    assert c.b_iqm == I.interval(b, "iqm", reps=300, seed=3)


def test_compare_keeps_its_own_copy_of_the_scores() -> None:
    a = np.array([1.0, 2.0, 3.0, 4.0, 5.0])
    b = np.array([0.0, 1.0, 0.5, 1.5, 1.0])
    c = I.compare(a, b, reps=200)
    a[:] = 100.0  # the caller reuses its array before reading the lazy fields
    assert c.a_iqm.value == pytest.approx(3.0)
    assert c.prob_improvement.value == pytest.approx(23 / 25)  # a's 1.0 beats 0, 0.5, ties two 1.0s, loses to 1.5


def test_remembered_interval_matches_a_fresh_bootstrap_and_follows_new_values() -> None:
    x = np.array([-20.0, -21.5, -19.0, -22.0, -20.5])
    first = I.interval(x, reps=500, seed=1)
    I._interval_of.cache_clear()
    assert I.interval(x, reps=500, seed=1) == first  # the same numbers with or without the memo
    x[0] = -10.0
    assert I.interval(x, reps=500, seed=1).value == pytest.approx(x.mean())
