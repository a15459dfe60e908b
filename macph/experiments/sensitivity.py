"""Figures 4-5 as claims: the paper's chosen grid point against the rest, and the grid's spread against noise.

The sensitivity studies train MACPH over a grid (Figure 4: the transition-buffer size |T|; Figure 5:
APSN's σ_0 × σ_des) as batched jobs (:mod:`macph.experiments.protocols`); a job's record splits back
into one record per grid point (:func:`macph.experiments.records.split_per_run`). Each point's per-run
score is its final-window mean over the last M = 10 evaluation points (Section 5.1's window).

The claims read from that:

- "the paper's point is best": the CI of mean(paper's point) − mean(best other point). Against the best
  *other* point is the strictest pairwise test; it is not corrected for the grid's many comparisons, and
  the best other point is picked after seeing the data, which biases the difference towards "does not
  hold" (a fair bias for a claim of superiority).
- "the grid's differences exceed run-to-run noise": the CI of best − second best.
- "navigation is far more sensitive than communication" (Figure 5): the range (max − min) of the cell
  means per scenario, and the CI of the difference of the two ranges, from resampling every cell's runs.
  A range of noisy means is biased upwards (with 5 runs per cell and 9 cells it is about 3 standard
  errors of one cell mean even without any effect), so the per-scenario ranges are shown with the
  run-to-run standard error beside them.
"""

from __future__ import annotations

from dataclasses import dataclass
from pathlib import Path

import numpy as np

from macph.experiments import paper
from macph.experiments.compare import record_scores
from macph.experiments.protocols import PROTOCOLS
from macph.experiments.records import load_finished, split_per_run
from macph.metrics.intervals import Comparison, Interval, compare, verdict

__all__ = [
    "FIGURE_KEYS",
    "PAPER_POINTS",
    "GridPoint",
    "Grid",
    "load_grid",
    "PointClaim",
    "assess_point",
    "RangeClaim",
    "assess_range",
]

FIGURE_KEYS: dict[str, tuple[str, ...]] = {
    "fig4": ("learner.replay.recent",),
    "fig5": ("learner.apsn.sigma0", "learner.apsn.sigma_des"),
}
"""The grid's dotted config keys per figure; a point is one value per key, in this order."""
PAPER_POINTS: dict[str, tuple[float, ...]] = {
    "fig4": (float(paper.DEFAULT_RECENT),),
    "fig5": (paper.DEFAULT_SIGMA0, paper.DEFAULT_SIGMA_DES),
}
"""The point the paper picks from each figure (Section 5.1, Table 1)."""


@dataclass(frozen=True)
class GridPoint:
    """One grid point's runs."""

    value: tuple[float, ...]
    """One value per :data:`FIGURE_KEYS` key."""
    scores: np.ndarray
    """``[runs]`` final-window means (M = 10)."""

    @property
    def mean(self) -> float:
        return float(np.mean(self.scores))


@dataclass(frozen=True)
class Grid:
    """A figure's grid for one scenario, from the finished jobs."""

    target: str
    scenario: str
    points: tuple[GridPoint, ...]
    """Every point of the finished jobs, in the protocol's order."""
    missing: tuple[str, ...]
    """Names of the protocol's jobs for this scenario that are not finished (or not run)."""

    def point(self, value: tuple[float, ...]) -> GridPoint | None:
        return next((p for p in self.points if np.allclose(p.value, value)), None)

    def ranked(self) -> list[GridPoint]:
        """Points by mean, best first."""
        return sorted(self.points, key=lambda p: -p.mean)


def load_grid(root: str | Path, target: str, scenario: str) -> Grid:
    """The points of ``target``'s grid (``fig4`` / ``fig5``) for ``scenario`` under ``root/target``."""
    if target not in FIGURE_KEYS:
        raise ValueError(f"unknown figure {target!r}; choose from {', '.join(FIGURE_KEYS)}")
    keys = FIGURE_KEYS[target]
    points: list[GridPoint] = []
    missing: list[str] = []
    for job in PROTOCOLS[target].jobs:
        if job.scenario != scenario:
            continue
        rec = load_finished(Path(root) / target / job.name)
        if rec is None:
            missing.append(job.name)
            continue
        for part in split_per_run(rec):
            value = tuple(float(part.get(k)) for k in keys)
            scores = record_scores(part, window=paper.SENSITIVITY_WINDOW)["final"]
            points.append(GridPoint(value, np.asarray(scores, dtype=np.float64)))
    return Grid(target, scenario, tuple(points), tuple(missing))


@dataclass(frozen=True)
class PointClaim:
    """The paper's point against the best other point, and the best against the second best."""

    grid: Grid
    paper_point: GridPoint
    best_other: GridPoint
    against_other: Comparison
    """paper's point − best other point (the claim "the paper's point is best")."""
    best: GridPoint
    second: GridPoint
    best_vs_second: Comparison
    """best − second best (does the grid's best stand out of run-to-run noise)."""


def assess_point(grid: Grid) -> PointClaim | None:
    """The claim "the paper's point gives the highest reward" on a complete grid; None if any job is missing
    or the paper's point is not in the grid."""
    if grid.missing or len(grid.points) < 2:
        return None
    mine = grid.point(PAPER_POINTS[grid.target])
    if mine is None:
        return None
    others = [p for p in grid.ranked() if p is not mine]
    best, second = grid.ranked()[:2]
    return PointClaim(
        grid,
        mine,
        others[0],
        compare(mine.scores, others[0].scores),
        best,
        second,
        compare(best.scores, second.scores),
    )


@dataclass(frozen=True)
class RangeClaim:
    """Figure 5: the spread of the cell means in one scenario against another's."""

    a: Grid
    b: Grid
    range_a: Interval
    range_b: Interval
    difference: Interval
    """range(a) − range(b), CI from resampling every cell's runs."""
    stderr_a: float
    """Median standard error of one cell mean in ``a`` (the noise a range is made of)."""
    stderr_b: float
    verdict: str


def _range(points: list[np.ndarray]) -> float:
    means = [float(np.mean(s)) for s in points]
    return max(means) - min(means)


def assess_range(a: Grid, b: Grid, reps: int = 2000, seed: int = 0) -> RangeClaim | None:
    """The claim "``a`` is more sensitive than ``b``" (range of cell means); None unless both grids are complete."""
    if a.missing or b.missing or len(a.points) < 2 or len(b.points) < 2:
        return None
    rng = np.random.default_rng(seed)
    sa = [p.scores for p in a.points]
    sb = [p.scores for p in b.points]

    def draw(cells: list[np.ndarray]) -> list[np.ndarray]:
        return [s[rng.integers(0, len(s), len(s))] for s in cells]

    ra, rb = _range(sa), _range(sb)
    boot = np.array([(_range(draw(sa)), _range(draw(sb))) for _ in range(reps)])
    lo_a, hi_a = np.percentile(boot[:, 0], [2.5, 97.5])
    lo_b, hi_b = np.percentile(boot[:, 1], [2.5, 97.5])
    lo_d, hi_d = np.percentile(boot[:, 0] - boot[:, 1], [2.5, 97.5])
    diff = Interval(ra - rb, float(lo_d), float(hi_d))
    n = min(len(s) for s in sa + sb)

    def stderr(cells: list[np.ndarray]) -> float:
        return float(np.median([np.std(s, ddof=1) / np.sqrt(len(s)) for s in cells]))

    return RangeClaim(
        a,
        b,
        Interval(ra, float(lo_a), float(hi_a)),
        Interval(rb, float(lo_b), float(hi_b)),
        diff,
        stderr(sa),
        stderr(sb),
        verdict(diff, n),
    )
