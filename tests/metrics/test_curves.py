"""Hand-computed checks of the curve metrics (Eq. 20, Eq. 21, convergence)."""

from __future__ import annotations

import math

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st
from hypothesis.extra.numpy import arrays

from macph.metrics import (
    converged_episode,
    converged_point,
    eval_points,
    final_mean,
    run_average,
    stability_std,
)


def test_eval_points_block_means_and_drops_partial_block() -> None:
    # 2 runs x 7 episodes, blocks of 3: run 0 = [0,1,2 | 3,4,5 | 6] -> means 1, 4 (episode 6 dropped)
    returns = np.array([[0, 1, 2, 3, 4, 5, 6], [10, 10, 10, 20, 20, 20, 99]], dtype=np.float32)
    pts = eval_points(returns, 3)
    assert pts.shape == (2, 2)
    np.testing.assert_allclose(pts, [[1.0, 4.0], [10.0, 20.0]])


def test_eval_points_rejects_bad_input() -> None:
    with pytest.raises(ValueError):
        eval_points(np.zeros(10), 2)  # 1-D: which axis is runs?
    with pytest.raises(ValueError):
        eval_points(np.zeros((2, 10)), 0)


# Curve used below: 2 runs x 6 points.
#   run 0: -10 -8 -6 -4 -3 -2
#   run 1: -12 -8 -6 -2 -5 -2
#   run-average r̄_i: -11 -8 -6 -3 -4 -2
CURVE = np.array([[-10, -8, -6, -4, -3, -2], [-12, -8, -6, -2, -5, -2]], dtype=np.float64)


def test_run_average() -> None:
    np.testing.assert_allclose(run_average(CURVE), [-11, -8, -6, -3, -4, -2])


def test_final_mean_eq20() -> None:
    # M=3: last three points of both runs: (-4-3-2-2-5-2)/6 = -18/6 = -3.0
    assert final_mean(CURVE, 3) == pytest.approx(-3.0)
    # M=1: (-2 + -2)/2 = -2
    assert final_mean(CURVE, 1) == pytest.approx(-2.0)
    # M=6: sum(run0) = -33, sum(run1) = -35 -> -68/12
    assert final_mean(CURVE, 6) == pytest.approx(-68 / 12)


def test_stability_std_eq21_sample_and_population() -> None:
    # M=3 on r̄: [-3, -4, -2], mean -3, squared deviations 0, 1, 1 -> sum 2
    # Eq. 21 (1/(M-1)): sqrt(2/2) = 1.0; population (1/M): sqrt(2/3)
    assert stability_std(CURVE, 3) == pytest.approx(1.0)
    assert stability_std(CURVE, 3, ddof=0) == pytest.approx(math.sqrt(2 / 3))


def test_stability_std_is_over_time_not_runs() -> None:
    # Runs disagree wildly but their average is flat -> sigma-bar is 0.
    curve = np.array([[0.0, 10.0, 0.0], [10.0, 0.0, 10.0]])
    assert stability_std(curve, 3) == pytest.approx(0.0)


def test_converged_point_and_episode() -> None:
    # M=3: window r̄ = [-3, -4, -2] (indices 3, 4, 5), r̄ = -3; first >= -3 is index 3 (-3 >= -3).
    assert converged_point(CURVE, 3) == 3
    # every=500: point 3 covers episodes [1500, 2000); reported at the block's end, 2000.
    assert converged_episode(CURVE, 3, every=500) == 2000
    assert converged_episode(CURVE, 3, every=500, start_episode=10_000) == 12_000
    # M=4: window [-6, -3, -4, -2], mean -15/4 = -3.75; -6 < -3.75, -3 >= -3.75 -> index 3.
    assert converged_point(CURVE, 4) == 3
    # M=2: window [-4, -2], mean -3; -4 < -3, -2 >= -3 -> index 5 -> episode 6*100 = 600.
    assert converged_point(CURVE, 2) == 5
    assert converged_episode(CURVE, 2, every=100) == 600


def test_converged_point_flat_curve_converges_at_window_start() -> None:
    # 0.1 is not exactly representable: the mean of ten 0.1s may exceed 0.1 by an ulp.
    curve = np.full((3, 20), 0.1)
    assert converged_point(curve, 10) == 10


@pytest.mark.parametrize("fn", [final_mean, stability_std, converged_point])
def test_window_larger_than_curve_raises(fn) -> None:  # type: ignore[no-untyped-def]
    with pytest.raises(ValueError, match="larger than the curve"):
        fn(CURVE, 7)
    with pytest.raises(ValueError):
        fn(CURVE, 0)


def test_stability_std_needs_two_points_for_sample_std() -> None:
    with pytest.raises(ValueError, match="ddof"):
        stability_std(CURVE, 1)
    assert stability_std(CURVE, 1, ddof=0) == 0.0


def test_one_dimensional_curve_is_one_run() -> None:
    assert final_mean(np.array([1.0, 2.0, 3.0]), 2) == pytest.approx(2.5)


@settings(max_examples=40, deadline=None)
@given(
    arrays(
        np.float64, st.tuples(st.integers(1, 4), st.integers(1, 30)), elements=st.floats(-100, 100, allow_nan=False)
    ),
    st.data(),
)
def test_converged_point_properties(curve: np.ndarray, data: st.DataObject) -> None:
    m = data.draw(st.integers(1, curve.shape[1]))
    k = converged_point(curve, m)
    avg = curve.mean(axis=0)
    rbar = final_mean(curve, m)
    assert curve.shape[1] - m <= k < curve.shape[1]
    assert avg[k] >= rbar - 1e-9
    # every earlier window point is below r̄
    assert np.all(avg[curve.shape[1] - m : k] < rbar + 1e-9)
