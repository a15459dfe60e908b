"""Hand-computed checks of the non-stationary stage metrics and recovery times."""

from __future__ import annotations

import numpy as np
import pytest

from macph.metrics import (
    performance_change_rate,
    recovery_target,
    recovery_time,
    stage_bounds,
    stage_metrics,
)


def test_stage_bounds() -> None:
    assert stage_bounds([40, 60], 80) == [(0, 40), (40, 60), (60, 80)]
    assert stage_bounds([], 30) == [(0, 30)]
    for bad in ([60, 40], [0, 40], [40, 80], [40, 40]):
        with pytest.raises(ValueError):
            stage_bounds(bad, 80)


def _staircase() -> np.ndarray:
    """2 runs x 24 episodes, change points at 8 and 16, fine blocks of 2, coarse blocks of 4.

    Run-averaged episode values (both runs get +-1 around them, which cancels in the run average):
      stage 0, episodes 0-7:   -10 -10 -10 -10 | -6 -6 -4 -4
      stage 1, episodes 8-15:  -20 -20 -12 -12 | -9 -9 -7 -7
      stage 2, episodes 16-23: -8 -8 -6 -6     | -3 -3 -5 -5
    """
    avg = np.array(
        [-10, -10, -10, -10, -6, -6, -4, -4, -20, -20, -12, -12, -9, -9, -7, -7, -8, -8, -6, -6, -3, -3, -5, -5],
        dtype=np.float64,
    )
    return np.stack([avg + 1.0, avg - 1.0])


def test_stage_metrics_hand_computed() -> None:
    # window = last 4 episodes of each stage; coarse blocks of 2 (2 points per window, enough for
    # ddof=1), fine blocks of 1 (convergence read per episode, reported at the block's end = ep + 1).
    stages = stage_metrics(_staircase(), [8, 16], window_episodes=4, every=2, fine_every=1)
    assert [(s.start, s.stop, s.window_start) for s in stages] == [(0, 8, 4), (8, 16, 12), (16, 24, 20)]
    # stage 0 window episodes 4-7: coarse points [-6, -4]; mean -5; std sqrt(((1)^2+(1)^2)/1) = sqrt 2
    # fine points [-6, -6, -4, -4], first >= -5 is episode 6 (index 6) -> reported at 7.
    s0, s1, s2 = stages
    assert s0.mean == pytest.approx(-5.0)
    assert s0.std == pytest.approx(np.sqrt(2.0))
    assert s0.converged_episode == 7
    # stage 1 window episodes 12-15: coarse [-9, -7]; mean -8; std sqrt 2; fine first >= -8 is ep 14 -> 15
    assert s1.mean == pytest.approx(-8.0)
    assert s1.std == pytest.approx(np.sqrt(2.0))
    assert s1.converged_episode == 15
    # stage 2 window episodes 20-23: coarse [-3, -5]; mean -4; fine [-3,-3,-5,-5]: ep 20 -> 21
    assert s2.mean == pytest.approx(-4.0)
    assert s2.converged_episode == 21
    # perf change rate: (-4 - -5)/5*100 = +20 %
    assert performance_change_rate(s0.mean, s2.mean) == pytest.approx(20.0)


def test_stage_metrics_paper_cadences() -> None:
    # Paper shape: 1 run, 3 stages of 2000 episodes, window 1000 = 2 coarse points of 500, 10 fine of 100.
    # In stage 0 the reward steps from -10 to -6 at episode 1500 -> coarse window [-10, -6], mean -8;
    # fine window: 5 x -10 then 5 x -6, first >= -8 is fine point 15 (episodes 1500-1599) -> 1600.
    ret = np.full((1, 6000), -5.0)
    ret[0, :1500] = -10.0
    ret[0, 1500:2000] = -6.0
    s0 = stage_metrics(ret, [2000, 4000], window_episodes=1000)[0]
    assert s0.mean == pytest.approx(-8.0)
    assert s0.std == pytest.approx(np.sqrt(8.0))  # deviations +-2 -> (4+4)/(2-1) = 8
    assert s0.converged_episode == 1600


def test_stage_metrics_errors() -> None:
    ret = _staircase()
    with pytest.raises(ValueError, match="shorter than the window"):
        stage_metrics(ret, [8, 16], window_episodes=9, every=1, fine_every=1)
    with pytest.raises(ValueError, match="whole number of blocks"):
        stage_metrics(ret, [8, 16], window_episodes=4, every=3, fine_every=1)
    with pytest.raises(ValueError, match="too few"):
        stage_metrics(ret, [8, 16], window_episodes=4, every=4, fine_every=1)


def test_stage_metrics_change_points_off_the_block_grid() -> None:
    # Change at 7 (not a multiple of every=2): stage 0 = [0, 7), window [3, 7) -> blocks [3,5), [5,7).
    # avg: episodes 0-2 = -9, 3-4 = -6, 5-6 = -4, then stage 1 (7-13) flat -1.
    # stage 0: coarse [-6, -4] -> mean -5; fine (every 1) [-6,-6,-4,-4] -> first >= -5 is episode 5 -> 6.
    avg = np.array([-9, -9, -9, -6, -6, -4, -4] + [-1] * 7, dtype=np.float64)
    s0, s1 = stage_metrics(avg[None, :], [7], window_episodes=4, every=2, fine_every=1)
    assert (s0.window_start, s0.mean, s0.converged_episode) == (3, pytest.approx(-5.0), 6)
    assert (s1.window_start, s1.mean, s1.converged_episode) == (10, pytest.approx(-1.0), 11)


def test_performance_change_rate_matches_paper_rows() -> None:
    # Table 4, MADDPG: (-58.40 - -73.68)/73.68*100 = 15.28/73.68*100 = 20.74 %
    assert performance_change_rate(-73.68, -58.40) == pytest.approx(20.74, abs=0.005)
    # Table 5, MACPH: (-14.44 - -15.55)/15.55*100 = 1.11/15.55*100 = 7.138 %
    assert performance_change_rate(-15.55, -14.44) == pytest.approx(7.14, abs=0.005)
    # positive rewards work the same way: 10 -> 12 is +20 %
    assert performance_change_rate(10.0, 12.0) == pytest.approx(20.0)
    with pytest.raises(ValueError):
        performance_change_rate(0.0, 1.0)


def test_recovery_target_negative_and_positive() -> None:
    assert recovery_target(-50.0) == -50.0
    # -50 - 0.1*50 = -55 (10 % of |ref| below the reference)
    assert recovery_target(-50.0, 0.9) == pytest.approx(-55.0)
    assert recovery_target(50.0, 0.9) == pytest.approx(45.0)
    with pytest.raises(ValueError):
        recovery_target(-50.0, 0.0)


def test_recovery_time_hand_computed() -> None:
    # every=100, change at episode 300 = point 3. Run-averaged curve:
    #   idx: 0    1    2    3    4    5    6    7
    #        -50  -50  -50  -80  -65  -54  -49  -50
    curve = np.array([[-50, -50, -50, -80, -65, -54, -49, -50]], dtype=np.float64)
    # full level -50: first point >= -50 after idx 3 is idx 6 -> (6-3+1)*100 = 400 episodes
    assert recovery_time(curve, 3, -50.0, every=100) == 400
    # 90 %: target -55 -> idx 5 (-54) -> (5-3+1)*100 = 300
    assert recovery_time(curve, 3, -50.0, 0.9, every=100) == 300
    # the curve may be given as two runs whose mean is the same
    two = np.concatenate([curve - 5, curve + 5])
    assert recovery_time(two, 3, -50.0, every=100) == 400
    # bounded search: only points 3..5 -> never regains -50
    assert recovery_time(curve, 3, -50.0, every=100, stop_index=6) is None


def test_recovery_time_never_recovers_is_none() -> None:
    curve = np.array([-10.0, -10.0, -30.0, -25.0, -20.0, -15.0])
    assert recovery_time(curve, 2, -10.0, every=500) is None


def test_recovery_time_immediate_is_one_block() -> None:
    curve = np.array([-10.0, -10.0, -5.0])
    assert recovery_time(curve, 2, -10.0, every=100) == 100


def test_recovery_time_bad_index() -> None:
    with pytest.raises(ValueError):
        recovery_time(np.zeros(4), 5, 0.0, every=1)
