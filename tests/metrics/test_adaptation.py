"""Hand-computed checks of the per-change adaptation metrics (AUC, recovery time, drop depth, regret)."""

from __future__ import annotations

import numpy as np
import pytest

from macph.metrics import adaptation as A
from macph.metrics.intervals import Interval


def _cookbook_flat(x: np.ndarray, w: int) -> np.ndarray:
    """The scipy-cookbook flat smoother with L2Metrics' same-length cut, written out independently:
    pad w−1 reflected samples on both sides, convolve 'valid', keep ``[floor(w/2 − 1) : −ceil(w/2)]``."""
    s = np.concatenate([x[1:w][::-1], x, x[-w:-1][::-1]])
    y = np.convolve(np.ones(w) / w, s, mode="valid")
    return y[int(np.floor(w / 2 - 1)) : -int(np.ceil(w / 2))]


# ---------------------------------------------------------------------------------- building blocks


def test_terminal_window_is_the_last_ten_percent_at_least_one() -> None:
    # ceil(n/10): 1 -> 1, 9 -> 1, 10 -> 1, 11 -> 2, 20 -> 2, 25 -> 3, 500 -> 50
    assert [A.terminal_window(n) for n in (1, 9, 10, 11, 20, 25, 500)] == [1, 1, 1, 2, 2, 3, 50]
    # L2Metrics keeps mean_data[int((1 - 0.1) * n):]
    assert all(A.terminal_window(n) == n - int((1 - 0.1) * n) for n in range(1, 2000))
    with pytest.raises(ValueError, match=">= 1"):
        A.terminal_window(0)


def test_pre_change_level_hand_computed() -> None:
    ret = np.array([np.arange(12.0), 100.0 + np.arange(12.0)])
    # previous phase [0, 10): 10 episodes -> window 1 -> episode 9: 9 and 109
    np.testing.assert_allclose(A.pre_change_level(ret, 10, 0), [9.0, 109.0])
    # previous phase [0, 11): 11 episodes -> window 2 -> episodes 9, 10: (9+10)/2 = 9.5, 109.5
    np.testing.assert_allclose(A.pre_change_level(ret, 11, 0), [9.5, 109.5])
    # previous phase [5, 8): 3 episodes -> window 1 -> episode 7
    np.testing.assert_allclose(A.pre_change_level(ret, 8, 5), [7.0, 107.0])
    for change, prev in ((10, 10), (10, 11), (13, 0), (5, -1)):
        with pytest.raises(ValueError, match="prev_start"):
            A.pre_change_level(ret, change, prev)


def test_phase_moving_average_reflects_inside_the_phase() -> None:
    x = np.arange(6.0)  # 0 1 2 3 4 5
    # w=4 averages episodes e-2 .. e+1, reflected: e=0 -> x[2],x[1],x[0],x[1] = (2+1+0+1)/4 = 1
    # e=1 -> x[1],x[0],x[1],x[2] = 4/4 = 1; e=2 -> 0..3 = 6/4 = 1.5; e=3 -> 1..4 = 2.5; e=4 -> 2..5 = 3.5
    # e=5 -> x[3],x[4],x[5],x[4] = 16/4 = 4
    np.testing.assert_allclose(A.phase_moving_average(x, 0, 6, 4), [[1.0, 1.0, 1.5, 2.5, 3.5, 4.0]])
    # w=3 averages e-2 .. e: e=0 -> x[2],x[1],x[0] = 1; e=1 -> x[1],x[0],x[1] = 2/3; e=2 -> 1; e=3 -> 2
    np.testing.assert_allclose(A.phase_moving_average(x, 0, 6, 3)[0, :4], [1.0, 2 / 3, 1.0, 2.0])
    # w=2 averages e-1 .. e: e=0 -> x[1],x[0] = 0.5; e=1 -> 0.5; e=2 -> 1.5
    np.testing.assert_allclose(A.phase_moving_average(x, 0, 6, 2)[0, :3], [0.5, 0.5, 1.5])
    # w=1 is the data itself
    np.testing.assert_allclose(A.phase_moving_average(x, 0, 6, 1), [x])


def test_phase_moving_average_never_reads_outside_the_phase() -> None:
    ret = np.full((2, 14), 1e6)
    ret[:, 4:10] = np.arange(6.0)  # the phase [4, 10) holds 0..5, everything else is huge
    np.testing.assert_allclose(A.phase_moving_average(ret, 4, 10, 4), [[1.0, 1.0, 1.5, 2.5, 3.5, 4.0]] * 2)


@pytest.mark.parametrize("w", range(3, 9))
def test_phase_moving_average_matches_the_l2metrics_smoother(w: int) -> None:
    rng = np.random.default_rng(w)
    for n in (w, w + 1, 17):
        x = rng.normal(size=n)
        np.testing.assert_allclose(A.phase_moving_average(x, 0, n, w)[0], _cookbook_flat(x, w), atol=1e-12)


def test_phase_moving_average_refusals() -> None:
    x = np.arange(6.0)
    with pytest.raises(ValueError, match="longer than the phase"):
        A.phase_moving_average(x, 0, 3, 4)
    with pytest.raises(ValueError, match="ma_window must be >= 1"):
        A.phase_moving_average(x, 0, 6, 0)
    with pytest.raises(ValueError, match="start"):
        A.phase_moving_average(x, 4, 4, 1)


# ---------------------------------------------------------------------------------- AUC


def test_post_change_auc_hand_computed() -> None:
    ret = np.array(
        [
            [9.0, 9.0, 9.0, 9.0, 0.0, 5.0, 10.0, 5.0, 7.0],
            [9.0, 9.0, 9.0, 9.0, 10.0, 10.0, 10.0, 10.0, 7.0],
        ]
    )
    # change 4, W=4, rand 0, ref 10: run 0 mean(0,5,10,5) = 5 -> 0.5; run 1 mean 10 -> 1.0
    np.testing.assert_allclose(A.post_change_auc(ret, 4, 4, r_rand=0.0, r_ref=10.0), [0.5, 1.0])
    # rand 5, ref 10: run 0 (5-5)/5 = 0; run 1 (10-5)/5 = 1
    np.testing.assert_allclose(A.post_change_auc(ret, 4, 4, r_rand=5.0, r_ref=10.0), [0.0, 1.0])
    # negative rewards: rand -20, ref -10, W=1 at change 8: (7+20)/10 = 2.7 (beyond the reference is kept)
    np.testing.assert_allclose(A.post_change_auc(ret, 8, 1, r_rand=-20.0, r_ref=-10.0), [2.7, 2.7])


def test_post_change_auc_refusals() -> None:
    ret = np.zeros((2, 9))
    with pytest.raises(ValueError, match="runs past the end of the data"):
        A.post_change_auc(ret, 6, 4, 0.0, 1.0)  # 6 + 4 > 9
    with pytest.raises(ValueError, match="runs past the phase end 7"):
        A.post_change_auc(ret, 4, 4, 0.0, 1.0, phase_end=7)
    with pytest.raises(ValueError, match="undefined"):
        A.post_change_auc(ret, 0, 4, 1.0, 1.0)
    with pytest.raises(ValueError, match="window must be >= 1"):
        A.post_change_auc(ret, 0, 0, 0.0, 1.0)
    with pytest.raises(ValueError, match="outside the data"):
        A.post_change_auc(ret, 9, 1, 0.0, 1.0)
    with pytest.raises(ValueError, match="outside the data"):
        A.post_change_auc(ret, -1, 1, 0.0, 1.0)
    with pytest.raises(ValueError, match="integer"):
        A.post_change_auc(ret, 2.5, 1, 0.0, 1.0)  # type: ignore[arg-type]
    with pytest.raises(ValueError, match="shape"):
        A.post_change_auc(np.zeros((2, 3, 4)), 0, 1, 0.0, 1.0)
    bad = ret.copy()
    bad[1, 3] = np.nan
    with pytest.raises(ValueError, match="run 1, episode 3"):
        A.post_change_auc(bad, 0, 1, 0.0, 1.0)
    with pytest.raises(ValueError, match="r_ref must be finite"):
        A.post_change_auc(ret, 0, 1, 0.0, float("nan"))


def test_single_run_inputs_give_one_value() -> None:
    row = np.array([9.0, 9.0, 9.0, 9.0, 0.0, 5.0, 10.0, 5.0, 7.0])
    one = A.post_change_auc(row, 4, 4, 0.0, 10.0)
    assert one.shape == (1,)
    np.testing.assert_allclose(one, A.post_change_auc(row[None, :], 4, 4, 0.0, 10.0))  # [E] == [1, E]
    t, rec = A.recovery_time(row, 4, 9, 0, 1)
    # R_pre = episode 3 = 9 (window 1 of 4); phase 0 5 10 5 7: first >= 9 at e = 2
    assert t.tolist() == [2] and rec.tolist() == [True]
    assert A.drop_depth(row, 4, 2, 1, 9.0, 0.0).shape == (1,)
    assert A.dynamic_regret(row, [4], [9.0, 10.0], [0.0, 0.0]).shape == (1,)


# ---------------------------------------------------------------------------------- recovery time


def _recovery_runs() -> np.ndarray:
    """3 runs x 20 episodes, change at 10; previous phase [0, 10) ends at 4 (its terminal window is
    episode 9 alone), so R_pre = 4 for every run."""
    ret = np.zeros((3, 20))
    ret[:, 9] = 4.0
    ret[0, 10:] = [0, 0, 0, 2, 4, 4, 4, 4, 4, 4]  # recovers late
    ret[1, 10:] = 3.0  # never reaches 4
    ret[2, 10:] = 5.0  # above the old level from the first episode
    return ret


def test_recovery_time_hand_computed() -> None:
    ret = _recovery_runs()
    np.testing.assert_allclose(A.pre_change_level(ret, 10, 0), [4.0, 4.0, 4.0])
    # w=1: run 0 first >= 4 at e=4; run 1 censored at L+1 = 10+1 = 11; run 2 at e=0
    t, rec = A.recovery_time(ret, 10, 20, 0, 1)
    assert t.dtype == np.int64 and rec.dtype == np.bool_
    assert t.tolist() == [4, 11, 0] and rec.tolist() == [True, False, True]
    # w=2 (episodes e-1, e; e=0 reflects to e=1): run 0 MA = 0, 0, 0, (0+2)/2=1, (2+4)/2=3, (4+4)/2=4 -> e=5
    t, rec = A.recovery_time(ret, 10, 20, 0, 2)
    assert t.tolist() == [5, 11, 0] and rec.tolist() == [True, False, True]


def test_recovery_time_never_mixes_in_pre_change_episodes() -> None:
    ret = np.full((1, 16), 10.0)  # previous phase [0, 8) at 10: R_pre = 10
    ret[0, 8:] = [0, 0, 10, 10, 10, 10, 10, 10]
    # w=4 averages e-2 .. e+1 reflected into the new phase: e=0 -> x2,x1,x0,x1 = 10/4 = 2.5;
    # e=1 -> x1,x0,x1,x2 = 2.5; e=2 -> x0..x3 = 20/4 = 5; e=3 -> x1..x4 = 7.5; e=4 -> x2..x5 = 10 -> T=4.
    # (Reading the 10s before the change would give 5 at e=0 and recover earlier.)
    t, rec = A.recovery_time(ret, 8, 16, 0, 4)
    assert t.tolist() == [4] and rec.tolist() == [True]


def test_recovery_time_ignores_the_next_phase_and_censors_at_phase_length_plus_one() -> None:
    ret = np.full((2, 30), 100.0)  # the next phase [20, 30) is far above the old level
    ret[:, :10] = 5.0
    ret[:, 10:20] = 1.0
    # new phase [10, 20) never reaches 5, even with w=4 reflecting at the phase end: 10 + 1 = 11
    t, rec = A.recovery_time(ret, 10, 20, 0, 4)
    assert t.tolist() == [11, 11] and rec.tolist() == [False, False]
    # a 3-episode phase [10, 13): censored at 3 + 1 = 4
    t, _ = A.recovery_time(ret, 10, 13, 0, 3)
    assert t.tolist() == [4, 4]


def test_recovery_time_counts_a_level_met_exactly() -> None:
    ret = np.full((1, 40), 0.1)
    # previous phase [0, 30): window 3, mean(0.1, 0.1, 0.1) = 0.10000000000000002 > 0.1 in floating point;
    # the 1e-12 relative slack still counts the flat 0.1 as recovered at e = 0
    assert A.pre_change_level(ret, 30, 0)[0] > 0.1
    t, rec = A.recovery_time(ret, 30, 40, 0, 1)
    assert t.tolist() == [0] and rec.tolist() == [True]


def test_recovery_time_refusals() -> None:
    ret = _recovery_runs()
    with pytest.raises(ValueError, match="outside the data"):
        A.recovery_time(ret, 0, 20, 0, 1)  # no previous phase
    with pytest.raises(ValueError, match="phase_end"):
        A.recovery_time(ret, 10, 21, 0, 1)
    with pytest.raises(ValueError, match="phase_end"):
        A.recovery_time(ret, 10, 10, 0, 1)
    with pytest.raises(ValueError, match="prev_start"):
        A.recovery_time(ret, 10, 20, 10, 1)
    with pytest.raises(ValueError, match="longer than the phase"):
        A.recovery_time(ret, 10, 20, 0, 11)
    with pytest.raises(ValueError, match="ma_window must be >= 1"):
        A.recovery_time(ret, 10, 20, 0, 0)


# ---------------------------------------------------------------------------------- drop depth


def test_drop_depth_hand_computed() -> None:
    ret = np.zeros((2, 10))
    ret[:, :4] = 10.0
    ret[0, 4:] = [4, 2, 6, 8, 10, 10]
    ret[1, 4:] = [10, 12, 11, 10, 10, 10]
    pre = A.pre_change_level(ret, 4, 0)  # window 1: episode 3 = 10
    np.testing.assert_allclose(pre, [10.0, 10.0])
    # w=1, W=3: run 0 min(4, 2, 6) = 2 -> (10-2)/(10-0) = 0.8; run 1 min(10, 12, 11) = 10 -> 0
    np.testing.assert_allclose(A.drop_depth(ret, 4, 3, 1, pre, 0.0), [0.8, 0.0])
    # w=2: run 0 MA = (2+4)/2=3, (4+2)/2=3, (2+6)/2=4 -> min 3 -> 0.7; run 1 MA = 11, 11, 11.5 -> (10-11)/10 = -0.1
    np.testing.assert_allclose(A.drop_depth(ret, 4, 3, 2, pre, 0.0), [0.7, -0.1])
    # scalar r_pre and a random level of 5: run 0 (10-2)/(10-5) = 1.6 (below random), run 1 0
    np.testing.assert_allclose(A.drop_depth(ret, 4, 3, 1, 10.0, 5.0), [1.6, 0.0])


def test_drop_depth_refusals() -> None:
    ret = np.zeros((2, 10))
    ret[:, :4] = 10.0
    with pytest.raises(ValueError, match="runs past the end of the data"):
        A.drop_depth(ret, 4, 7, 1, 10.0, 0.0)  # the phase [4, 10) has 6 episodes
    with pytest.raises(ValueError, match="runs past the phase end 8"):
        A.drop_depth(ret, 4, 5, 1, 10.0, 0.0, phase_end=8)
    with pytest.raises(ValueError, match="longer than the phase"):
        A.drop_depth(ret, 4, 2, 5, 10.0, 0.0, phase_end=8)
    with pytest.raises(ValueError, match="one value per run"):
        A.drop_depth(ret, 4, 2, 1, np.array([10.0, 10.0, 10.0]), 0.0)
    # run 1's pre-change level is at the random level: nothing to lose, NaN (run 0: (10 - 0) / 10 = 1)
    np.testing.assert_array_equal(A.drop_depth(ret, 4, 2, 1, np.array([10.0, 0.0]), 0.0), [1.0, np.nan])
    with pytest.raises(ValueError, match="r_pre must be finite"):
        A.drop_depth(ret, 4, 2, 1, np.array([10.0, np.nan]), 0.0)
    with pytest.raises(ValueError, match="window must be >= 1"):
        A.drop_depth(ret, 4, 0, 1, 10.0, 0.0)


# ---------------------------------------------------------------------------------- dynamic regret


def test_dynamic_regret_hand_computed() -> None:
    ret = np.array(
        [
            [10.0, 5.0, 20.0, 0.0],  # (0 + 0.5 + 0 + 1)/4 = 0.375
            [10.0, 10.0, 20.0, 20.0],  # at the reference throughout: 0
            [0.0, 0.0, 0.0, 0.0],  # at random throughout: 1
            [12.0, 12.0, 30.0, 30.0],  # (-0.2 - 0.2 - 0.5 - 0.5)/4 = -0.35
        ]
    )
    # phases [0, 2) ref 10 rand 0 and [2, 4) ref 20 rand 0
    np.testing.assert_allclose(A.dynamic_regret(ret, [2], [10.0, 20.0], [0.0, 0.0]), [0.375, 0.0, 1.0, -0.35])
    # no change points: one phase ref 10 rand 0; run 0 (0 + 0.5 - 1 + 1)/4 = 0.125
    assert A.dynamic_regret(ret[:1], [], [10.0], [0.0]).tolist() == pytest.approx([0.125])


def test_dynamic_regret_refusals() -> None:
    ret = np.zeros((1, 4))
    with pytest.raises(ValueError, match="one r_ref and one r_rand per phase"):
        A.dynamic_regret(ret, [2], [1.0], [0.0, 0.0])
    with pytest.raises(ValueError, match=r"phases \[1\]"):
        A.dynamic_regret(ret, [2], [1.0, 0.0], [0.0, 0.0])
    with pytest.raises(ValueError, match="strictly increasing"):
        A.dynamic_regret(ret, [4], [1.0, 2.0], [0.0, 0.0])


# ---------------------------------------------------------------------------------- invariance


@pytest.mark.parametrize(("shift", "scale"), [(-37.5, 1.0), (1000.0, 1.0), (-5.0, 3.0)])
def test_scores_are_invariant_to_shifting_and_scaling_returns_and_levels(shift: float, scale: float) -> None:
    rng = np.random.default_rng(0)
    ret = rng.uniform(0.0, 1.0, size=(4, 60))
    ret[:, 20:25] -= 0.5  # a drop after the change at 20
    cps, ref, rnd = [20, 40], [1.0, 0.9, 1.1], [-1.0, -0.8, -1.2]

    def scores(r: np.ndarray, k: float, a: float) -> list[np.ndarray]:
        x = a * r + k
        up = [a * v + k for v in ref]
        down = [a * v + k for v in rnd]
        pre = A.pre_change_level(x, 20, 0)
        t, _ = A.recovery_time(x, 20, 40, 0, 5)
        return [
            A.post_change_auc(x, 20, 10, down[1], up[1], phase_end=40),
            A.drop_depth(x, 20, 10, 5, pre, down[1], phase_end=40),
            A.dynamic_regret(x, cps, up, down),
            t.astype(float),
        ]

    for before, after in zip(scores(ret, 0.0, 1.0), scores(ret, shift, scale)):
        np.testing.assert_allclose(after, before, rtol=1e-9, atol=1e-9)


# ---------------------------------------------------------------------------------- bundle and summaries


def test_adaptation_metrics_bundles_every_change() -> None:
    ret = np.zeros((2, 30))
    ret[:, :10] = 10.0  # phase 0 at 10
    ret[0, 10:20] = [2, 4, 6, 8, 10, 10, 10, 10, 10, 10]
    ret[1, 10:20] = 1.0
    ret[:, 20:] = 4.0
    ref, rnd = [10.0, 10.0, 5.0], [0.0, 0.0, 0.0]
    first, second = A.adaptation_metrics(ret, [10, 20], ref, rnd, window=4, ma_window=1)
    assert (first.index, first.change, first.prev_start, first.phase_end, first.phase_length) == (0, 10, 0, 20, 10)
    assert (second.change, second.prev_start, second.phase_end, second.r_ref, second.r_rand) == (20, 10, 30, 5.0, 0.0)
    # change 10: R_pre = 10; AUC over 10..13: run 0 mean(2,4,6,8)/10 = 0.5, run 1 0.1
    np.testing.assert_allclose(first.pre_level, [10.0, 10.0])
    np.testing.assert_allclose(first.auc, [0.5, 0.1])
    # recovery (w=1): run 0 reaches 10 at e=4; run 1 never -> 10 + 1 = 11
    assert first.recovery_time.tolist() == [4, 11] and first.recovered.tolist() == [True, False]
    assert first.recovered_fraction == 0.5
    # drop over W=4 (w=1): run 0 (10-2)/10 = 0.8, run 1 (10-1)/10 = 0.9
    np.testing.assert_allclose(first.drop_depth, [0.8, 0.9])
    # change 20: previous phase [10, 20) window 1 = episode 19: R_pre 10 and 1; phase 2 constant 4
    np.testing.assert_allclose(second.pre_level, [10.0, 1.0])
    np.testing.assert_allclose(second.auc, [0.8, 0.8])  # 4/5
    assert second.recovery_time.tolist() == [11, 0]
    np.testing.assert_allclose(second.drop_depth, [0.6, -3.0])  # (10-4)/10, (1-4)/1
    with pytest.raises(ValueError, match="read-only"):
        first.auc[0] = 1.0
    # the same numbers as the single functions
    np.testing.assert_array_equal(first.auc, A.post_change_auc(ret, 10, 4, 0.0, 10.0, phase_end=20))
    assert A.adaptation_metrics(ret, [], [10.0], [0.0], window=4, ma_window=1) == []
    with pytest.raises(ValueError, match="runs past the phase end 20"):
        A.adaptation_metrics(ret, [10, 20], ref, rnd, window=11, ma_window=1)
    with pytest.raises(ValueError, match="one r_ref and one r_rand per phase"):
        A.adaptation_metrics(ret, [10, 20], ref[:2], rnd[:2], window=4, ma_window=1)


def test_summaries_use_the_project_intervals(monkeypatch: pytest.MonkeyPatch) -> None:
    # The bootstrap itself is macph.metrics.intervals.interval (tested in test_intervals.py); importing
    # rliable costs ~2.5 s, so it is replaced here by a recorder that returns (mean, min, max).
    calls: list[tuple[list[float], str, int, int]] = []

    def fake(x: np.ndarray, statistic: str = "mean", reps: int = 0, seed: int = 0) -> Interval:
        a = np.asarray(x, dtype=np.float64)
        calls.append((a.tolist(), statistic, reps, seed))
        return Interval(float(a.mean()), float(a.min()), float(a.max()))

    monkeypatch.setattr(A, "interval", fake)
    assert A.summarize(np.array([2.0])) == Interval(2.0, 2.0, 2.0)
    assert calls == [([2.0], "mean", A.REPS, 0)]  # the project's defaults are passed through
    A.summarize(np.array([0.0, 1.0]), "iqm", reps=200, seed=3)
    assert calls[-1] == ([0.0, 1.0], "iqm", 200, 3)
    with pytest.raises(ValueError, match=r"\[R\]"):
        A.summarize(np.zeros((2, 2)))
    rs = A.summarize_recovery(np.array([4, 11]), np.array([True, False]))
    # (4 + 11)/2 = 7.5 over both runs, the censored one counted at L + 1 = 11; 1 of 2 recovered
    assert rs.time == Interval(7.5, 4.0, 11.0) and (rs.recovered, rs.runs, rs.recovered_fraction) == (1, 2, 0.5)
    assert str(rs) == "7.50 [4.00, 11.00] (1/2 recovered)"
    with pytest.raises(ValueError, match="bool"):
        A.summarize_recovery(np.array([4, 11]), np.array([1, 0]))
    ret = np.zeros((2, 20))
    ret[:, :10] = 10.0
    ret[1, 10:] = 10.0
    (cm,) = A.adaptation_metrics(ret, [10], [10.0, 10.0], [0.0, 0.0], window=4, ma_window=2)
    s = A.summarize_change(cm, reps=200)
    # run 0 falls to 0 and stays (AUC 0, drop 1, censored at 11); run 1 stays at 10 (AUC 1, drop 0, T 0)
    assert s.change == 10 and s.pre_level == Interval(10.0, 10.0, 10.0)
    assert s.auc == Interval(0.5, 0.0, 1.0) and s.drop_depth == Interval(0.5, 0.0, 1.0)
    assert s.recovery.time == Interval(5.5, 0.0, 11.0) and s.recovery.recovered == 1
    assert all(c[2] == 200 for c in calls[-4:])


def test_recovery_to_a_given_level_hand_computed() -> None:
    # the phase [4, 10) of run 0 climbs 0, 1, ..., 5: with w = 1 it first reaches level 3 at e = 3;
    # run 1 stays at 0 and never reaches 3: censored at L + 1 = 7
    ret = np.zeros((2, 10))
    ret[0, 4:] = np.arange(6)
    times, recovered = A.recovery_to(ret, 4, 10, 3.0, 1)
    np.testing.assert_array_equal(times, [3, 7])
    np.testing.assert_array_equal(recovered, [True, False])
    # one level per run: run 1's level 0 is met at once
    times, recovered = A.recovery_to(ret, 4, 10, np.array([3.0, 0.0]), 1)
    np.testing.assert_array_equal(times, [3, 0])
    with pytest.raises(ValueError, match="level"):
        A.recovery_to(ret, 4, 10, np.array([1.0, 2.0, 3.0]), 1)
    # recovery_time is recovery_to the previous phase's terminal level
    ret[:, :4] = 2.0
    np.testing.assert_array_equal(A.recovery_time(ret, 4, 10, 0, 1)[0], A.recovery_to(ret, 4, 10, 2.0, 1)[0])
