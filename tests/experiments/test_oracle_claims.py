"""The oracle 2×2's arithmetic (macph.experiments.oracle_claims), with hand-computed values."""

import numpy as np
import pytest

from macph.experiments.oracle_claims import bootstrap, return_times, shares


def test_shares_of_the_gap_by_hand():
    warm = np.array([-100.0, -90.0])  # mean -95
    fresh = np.array([-20.0, -30.0])  # mean -25: gap 70
    arms = {"empty": np.array([-40.0, -40.0]), "reset": np.array([-88.0, -88.0]), "both": np.array([-26.0, -30.0])}
    got = shares(warm, fresh, arms)
    assert got["gap"].value == pytest.approx(70.0)
    assert got["replay"].value == pytest.approx(55.0 / 70.0)  # (-40 - -95) / 70
    assert got["networks"].value == pytest.approx(7.0 / 70.0)  # (-88 - -95) / 70
    assert got["interaction"].value == pytest.approx(-28.0 - (-40.0) - (-88.0) + (-95.0))  # 5
    assert got["left"].value == pytest.approx(-25.0 - (-28.0))  # 3
    for iv in got.values():
        assert iv.low <= iv.value <= iv.high


def test_bootstrap_of_constant_groups_has_no_width_and_needs_two_runs():
    iv = bootstrap([np.array([2.0, 2.0, 2.0]), np.array([1.0, 1.0])], lambda a, b: a - b)
    assert (iv.value, iv.low, iv.high) == (1.0, 1.0, 1.0)
    assert bootstrap([np.array([1.0])], lambda a: a) is None
    wide = bootstrap([np.array([0.0, 10.0, 0.0, 10.0])], lambda a: a, reps=2000)
    assert wide.low < 5.0 < wide.high


def test_return_times_count_to_the_end_of_the_first_window_at_the_level():
    first, second = 1000, 1010
    ret = np.zeros((3, 1040))
    ret[:, :first] = -10.0  # every run's first-phase level: -10
    ret[:, first:second] = -50.0
    ret[0, second:] = -10.0  # at once: the first 10-episode window already regains it
    ret[1, second:] = -20.0
    ret[1, second + 15 :] = 0.0  # the window [10, 20) (five -20, five 0) first has mean -10: 20 episodes
    ret[2, second:] = -11.0  # never
    t = return_times(ret, first, second)
    assert t[0] == 10 and t[1] == 20 and np.isinf(t[2])


def test_detection_delays_and_false_alarms_by_hand():
    from macph.experiments.detect_claims import _delays

    resp = [[5, 1010, 2030], [1000, 2000], []]  # run 0 alarmed once before the change (a false alarm)
    false, d = _delays(resp, [1000, 2000])
    assert false == 1
    assert d == [[10, 0, None], [30, 0, None]]
    assert _delays([[3], []], [])[0] == 1  # the stationary control: every response is a false alarm
