"""How often a 95 % percentile-bootstrap CI of a mean (the study's CIs) covers the true mean at few runs.

``python bench/bootstrap_coverage.py --runs 5 --trials 4000``: normal samples of ``runs`` values, 2,000 bootstrap
resamples each (as :func:`macph.metrics.intervals.interval`), the share of trials whose CI holds the true mean;
also for the difference of two such means (as ``macph compare``)."""

from __future__ import annotations

import argparse

import numpy as np


def coverage(runs: int, trials: int, reps: int, two: bool, seed: int = 0) -> float:
    rng = np.random.default_rng(seed)
    hit = 0
    for _ in range(trials):
        a = rng.standard_normal(runs)
        ma = a[rng.integers(0, runs, (reps, runs))].mean(axis=1)
        if two:
            b = rng.standard_normal(runs)
            ma = ma - b[rng.integers(0, runs, (reps, runs))].mean(axis=1)
        lo, hi = np.percentile(ma, [2.5, 97.5])
        hit += lo <= 0.0 <= hi
    return hit / trials


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--runs", type=int, default=5)
    ap.add_argument("--trials", type=int, default=4000)
    ap.add_argument("--reps", type=int, default=2000)
    a = ap.parse_args()
    for two in (False, True):
        what = "difference of two means" if two else "one mean"
        print(f"{what}, {a.runs} runs: coverage {coverage(a.runs, a.trials, a.reps, two):.3f} (nominal 0.95)")


if __name__ == "__main__":
    main()
