"""Interval estimates over runs: what a claim with 5 runs per configuration can carry.

A configuration's *score* is one number per run (its final-window mean, or a stage's window mean); a
claim compares the scores of two configurations. Built on ``rliable`` (Agarwal et al. 2021): its
stratified bootstrap gives 95 % CIs of the mean and of the interquartile mean (IQM) over runs, and of
the probability of improvement; the difference of two means gets a CI from rliable's independent
bootstrap of both groups, and Welch's t-test (``scipy``) a p-value.

Verdict rule (docs/readings.md, REPRODUCTION.md): a claim "A above B" *holds* when the 95 % CI of
mean(A) − mean(B) excludes 0 on the positive side, *does not hold* when it excludes 0 on the negative
side, and is *inconclusive at n runs* otherwise.

Every function takes plain arrays; ``rliable`` and ``scipy`` are imported when first needed.
"""

from __future__ import annotations

import warnings
from dataclasses import dataclass, field
from functools import cached_property, lru_cache
from typing import Literal

import numpy as np

__all__ = [
    "Comparison",
    "Interval",
    "compare",
    "interval",
    "iqm",
    "probability_of_improvement",
    "verdict",
    "welch",
]

REPS = 2000
"""Bootstrap resamples (rliable's examples use 2,000 and more; the CI bounds move by ~0.1 point)."""


@dataclass(frozen=True)
class Interval:
    """A point estimate with its 95 % CI."""

    value: float
    low: float
    high: float

    def __str__(self) -> str:
        return f"{self.value:.2f} [{self.low:.2f}, {self.high:.2f}]"


def _scores(x: np.ndarray, name: str = "scores") -> np.ndarray:
    a = np.asarray(x, dtype=np.float64).reshape(-1)
    if a.size == 0:
        raise ValueError(f"{name}: need at least one run's score")
    if not np.all(np.isfinite(a)):
        raise ValueError(f"{name}: every score must be finite, got {a.tolist()}")
    return a


def iqm(x: np.ndarray) -> float:
    """Interquartile mean over runs: the mean of the middle 50 % (rliable's ``aggregate_iqm``,
    ``scipy.stats.trim_mean(x, 0.25)``; for 5 runs the mean of the middle 3)."""
    from rliable import metrics

    return float(metrics.aggregate_iqm(_scores(x)[:, None]))


def _estimate(score_dict: dict, func, reps: int, seed: int) -> tuple[dict, dict]:  # noqa: ANN001
    from rliable import library

    state = np.random.RandomState(seed)
    # rliable draws its bootstrap from numpy's global stream: seed it for reproducible CIs
    saved = np.random.get_state()
    np.random.set_state(state.get_state())
    try:
        return library.get_interval_estimates(score_dict, func, reps=reps)
    finally:
        np.random.set_state(saved)


def interval(x: np.ndarray, statistic: Literal["mean", "iqm"] = "mean", reps: int = REPS, seed: int = 0) -> Interval:
    """``statistic`` over runs with its stratified-bootstrap 95 % percentile CI (rliable).

    The bootstrap is seeded, so the same scores always give the same interval; it is remembered per
    process (a report asks for the same configuration's interval once per claim it enters)."""
    a = _scores(x)
    return _interval_of(a.tobytes(), statistic, reps, seed)


@lru_cache(maxsize=4096)
def _interval_of(raw: bytes, statistic: str, reps: int, seed: int) -> Interval:
    """``interval`` of the float64 scores in ``raw``; an ``Interval`` is frozen, so sharing it is safe."""
    from rliable import metrics

    a = np.frombuffer(raw, dtype=np.float64)
    agg = {"mean": metrics.aggregate_mean, "iqm": metrics.aggregate_iqm}[statistic]
    point, ci = _estimate({"x": a[:, None]}, lambda s: np.array([agg(s)]), reps, seed)
    return Interval(float(point["x"][0]), float(ci["x"][0, 0]), float(ci["x"][1, 0]))


def probability_of_improvement(x: np.ndarray, y: np.ndarray, reps: int = REPS, seed: int = 0) -> Interval:
    """P(X > Y) + ½·P(X = Y) for a random run of each (rliable; the Mann-Whitney U over n_x·n_y), with
    its bootstrap CI."""
    from rliable import metrics

    a, b = _scores(x, "x")[:, None], _scores(y, "y")[:, None]
    point, ci = _estimate({"xy": (a, b)}, metrics.probability_of_improvement, reps, seed)
    return Interval(float(np.squeeze(point["xy"])), float(np.squeeze(ci["xy"][0])), float(np.squeeze(ci["xy"][1])))


def _difference(x: np.ndarray, y: np.ndarray, reps: int, seed: int) -> Interval:
    """mean(x) − mean(y) with the CI of rliable's independent bootstrap of both groups."""
    a, b = _scores(x, "x")[:, None], _scores(y, "y")[:, None]
    point, ci = _estimate({"xy": (a, b)}, lambda s, t: np.mean(s) - np.mean(t), reps, seed)
    return Interval(float(np.squeeze(point["xy"])), float(np.squeeze(ci["xy"][0])), float(np.squeeze(ci["xy"][1])))


def welch(x: np.ndarray, y: np.ndarray) -> tuple[float, float, float]:
    """Welch's unequal-variance t-test: ``(t, degrees of freedom, two-sided p)``; NaN when both
    groups have zero variance."""
    from scipy import stats

    a, b = _scores(x, "x"), _scores(y, "y")
    if a.size < 2 or b.size < 2:
        raise ValueError("welch: need at least 2 runs per group")
    va, vb = a.var(ddof=1) / a.size, b.var(ddof=1) / b.size
    if va + vb == 0:
        return float("nan"), float("nan"), float("nan")
    with warnings.catch_warnings():  # one constant group (e.g. every run censored alike): scipy warns of
        warnings.simplefilter("ignore", RuntimeWarning)  # precision loss in its variance, which is exactly 0
        res = stats.ttest_ind(a, b, equal_var=False)
    df = (va + vb) ** 2 / (va**2 / (a.size - 1) + vb**2 / (b.size - 1))
    return float(res.statistic), float(df), float(res.pvalue)


def verdict(diff: Interval, n_runs: int) -> str:
    """The claim "first above second" from the CI of the difference of means (module docstring)."""
    if diff.low > 0:
        return "holds"
    if diff.high < 0:
        return "does not hold"
    return f"inconclusive at {n_runs} runs"


@dataclass(frozen=True)
class Comparison:
    """Two configurations' scores compared (the claim: ``a`` above ``b``).

    The IQMs and the probability of improvement are bootstrapped when first read (most of a
    comparison's cost, and REPRODUCTION.md prints neither); being seeded, they are the same numbers
    whenever they are read."""

    a: Interval
    """Mean of ``a`` over runs, CI."""
    b: Interval
    """Mean of ``b`` over runs, CI."""
    difference: Interval
    """mean(a) − mean(b), CI."""
    t: float
    df: float
    p_value: float
    """Welch's two-sided p."""
    verdict: str
    """holds / does not hold / inconclusive at n runs, for "a above b"."""
    scores_a: np.ndarray = field(repr=False, compare=False)
    """Per-run scores of ``a`` (float64, shape ``(runs,)``)."""
    scores_b: np.ndarray = field(repr=False, compare=False)
    """Per-run scores of ``b``."""
    reps: int = REPS
    """Bootstrap resamples of every CI."""
    seed: int = 0
    """Seed of every bootstrap."""

    @cached_property
    def a_iqm(self) -> Interval:
        """IQM of ``a`` over runs, CI."""
        return interval(self.scores_a, "iqm", self.reps, self.seed)

    @cached_property
    def b_iqm(self) -> Interval:
        """IQM of ``b`` over runs, CI."""
        return interval(self.scores_b, "iqm", self.reps, self.seed)

    @cached_property
    def prob_improvement(self) -> Interval:
        """P(a run of a beats a run of b), CI."""
        return probability_of_improvement(self.scores_a, self.scores_b, self.reps, self.seed)


def compare(a: np.ndarray, b: np.ndarray, reps: int = REPS, seed: int = 0) -> Comparison:
    """Everything a claim "a above b" needs, from the per-run scores of both."""
    sa, sb = _scores(a, "a").copy(), _scores(b, "b").copy()  # owned: the caller may reuse its arrays
    sa.setflags(write=False)
    sb.setflags(write=False)
    diff = _difference(sa, sb, reps, seed)
    t, df, p = welch(sa, sb)
    return Comparison(
        a=interval(sa, "mean", reps, seed),
        b=interval(sb, "mean", reps, seed),
        difference=diff,
        t=t,
        df=df,
        p_value=p,
        verdict=verdict(diff, min(sa.size, sb.size)),
        scores_a=sa,
        scores_b=sb,
        reps=reps,
        seed=seed,
    )
