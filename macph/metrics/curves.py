"""Learning-curve metrics of the paper (Section 5.1, Eq. 20; Section 5.2, Eq. 21).

Conventions used throughout ``macph.metrics``:

- ``returns`` is ``[R, E]``: the team return of every training episode, per run (R runs, E episodes).
- A *curve* is ``[R, P]``: one evaluation point per block of ``every`` episodes, per run.
  Point ``k`` covers episodes ``[k*every, (k+1)*every)`` and is **reported at the end of its block**,
  i.e. at episode ``(k+1)*every`` (the episode count at which the point was logged).
- "Run-averaged curve" ``r̄_i`` is the mean over runs of point ``i`` (the paper's notation).

All functions are pure, take numpy arrays and return Python scalars or new arrays.
"""

from __future__ import annotations

import math

import numpy as np

__all__ = [
    "as_curve",
    "FINAL_FRACTION",
    "eval_points",
    "final_window",
    "run_average",
    "final_mean",
    "stability_std",
    "converged_point",
    "converged_episode",
    "point_end_episode",
]

# Relative slack for ">= r̄" comparisons: the mean of M equal values can exceed each of them by an ulp,
# which would otherwise make a perfectly flat curve "never converge".
_REL_TOL = 1e-12


WINDOWS: dict[str, int] = {"navigation": 40, "communication": 20}
"""Window size M (evaluation points) of the paper's Tables 2-5 by scenario family (Sections 5.2, 5.3)."""

FINAL_FRACTION = 1 / 3
"""The paper's final window as a fraction of its runs: M = 40 of navigation's 120 points (60,000 episodes of
500), 20 of communication's 60."""


def final_window(points: int, window: int) -> int:
    """The final window of a run of ``points`` evaluation points: the paper's M, or its last third
    (⌈points/3⌉, at least 1) when the run is shorter than 3·M points, so that a short run's "final window" is
    not its whole run, pre-learning points included."""
    if points < 1:
        return 0
    return int(min(window, max(1, math.ceil(points * FINAL_FRACTION))))


def as_curve(curve: np.ndarray, name: str = "curve") -> np.ndarray:
    """Return ``curve`` as a float64 ``[R, P]`` array; a 1-D input is one run (``[1, P]``)."""
    arr = np.asarray(curve, dtype=np.float64)
    if arr.ndim == 1:
        arr = arr[None, :]
    if arr.ndim != 2:
        raise ValueError(f"{name} must be [runs, points] (or 1-D for one run), got shape {arr.shape}")
    if arr.shape[0] == 0:
        raise ValueError(f"{name} has no runs (shape {arr.shape})")
    return arr


def eval_points(returns: np.ndarray, every: int) -> np.ndarray:
    """Evaluation points: the mean of each block of ``every`` training episodes, per run.

    This is the paper's learning curve ("an average reward evaluation every 500 episodes").

    Args:
        returns: ``[R, E]`` team return per run per episode.
        every: block length in episodes (500 for the paper's curves, 100 for the zoomed views).

    Returns:
        ``[R, E // every]`` float64; a trailing partial block (``E % every`` episodes) is dropped
        because it would average fewer episodes than every other point.
    """
    if every < 1:
        raise ValueError(f"every must be >= 1, got {every}")
    arr = np.asarray(returns, dtype=np.float64)
    if arr.ndim != 2:
        raise ValueError(f"returns must be [runs, episodes], got shape {arr.shape}")
    runs, episodes = arr.shape
    points = episodes // every
    return arr[:, : points * every].reshape(runs, points, every).mean(axis=2)


def run_average(curve: np.ndarray) -> np.ndarray:
    """The run-averaged curve ``r̄_i`` (mean over runs of each point), ``[P]``."""
    return as_curve(curve).mean(axis=0)


def _check_window(points: int, window: int) -> None:
    if window < 1:
        raise ValueError(f"window size M must be >= 1, got {window}")
    if window > points:
        raise ValueError(f"window size M={window} is larger than the curve ({points} points)")


def final_mean(curve: np.ndarray, window: int) -> float:
    """Final-window mean reward r̄ (paper Eq. 20).

    ``r̄ = 1/(R·M) · Σ_{i=N−M+1..N} Σ_{j=1..R} r_{i,j}``: the mean over the last ``window`` (M) points
    and over all runs.

    Raises:
        ValueError: if M < 1 or M is larger than the number of points.
    """
    arr = as_curve(curve)
    _check_window(arr.shape[1], window)
    return float(arr[:, -window:].mean())


def stability_std(curve: np.ndarray, window: int, ddof: int = 1) -> float:
    """Learning stability σ̄ (paper Eq. 21): std over the last M points of the run-averaged curve.

    Eq. 21 reads ``σ̄ = sqrt( 1/(M−1) · Σ_{i=N−M+1..N} (r̄_i − r̄)² )``, i.e. the *sample* standard
    deviation (``ddof=1``, the default here). Pass ``ddof=0`` for the population std (1/M).
    Note that the spread is taken over *time* (points of the run-averaged curve), not across runs.

    Raises:
        ValueError: if M is out of range, or ``M <= ddof`` (the estimator would divide by zero).
    """
    avg = run_average(curve)
    _check_window(avg.shape[0], window)
    if window <= ddof:
        raise ValueError(f"window size M={window} must exceed ddof={ddof} for a standard deviation")
    return float(np.std(avg[-window:], ddof=ddof))


def converged_point(curve: np.ndarray, window: int) -> int:
    """Index of the convergence point (paper Section 5.2).

    "When the reward curve (r̄_i) enters the final window and its value first reaches or exceeds the
    final mean reward of the window (r̄), the curve is defined as having reached a stable state."
    So: the first index ``k`` in ``[P−M, P)`` with ``r̄_k >= r̄``. One always exists (the window's
    maximum is at least its mean).

    Returns:
        ``k``, an index into the curve's points (0-based, counted from the curve's start).
    """
    avg = run_average(curve)
    _check_window(avg.shape[0], window)
    win = avg[-window:]
    target = float(win.mean())
    hit = win >= target - _REL_TOL * max(1.0, abs(target))
    return int(avg.shape[0] - window + int(np.argmax(hit)))


def point_end_episode(point: int, every: int, start_episode: int = 0) -> int:
    """Episode at which point ``point`` is reported: the END of its block, ``start + (point+1)*every``."""
    return int(start_episode + (point + 1) * every)


def converged_episode(curve: np.ndarray, window: int, every: int, start_episode: int = 0) -> int:
    """Converged episode: :func:`converged_point` converted to an episode number.

    Point ``k`` covers episodes ``[k*every, (k+1)*every)``; the episode reported is the end of that
    block, ``(k+1)*every`` (plus ``start_episode`` if the curve does not start at episode 0). For the
    paper's 60k-episode navigation runs with ``every=500`` and M=40, the result lies in
    ``(40_000, 60_000]``.
    """
    if every < 1:
        raise ValueError(f"every must be >= 1, got {every}")
    return point_end_episode(converged_point(curve, window), every, start_episode)
