"""Stage metrics for non-stationary runs (paper Section 5.3, Tables 4 and 5).

A run with change points ``c_1 < c_2 < ...`` (episode indices at which the world changes) is cut into
stages ``[0, c_1), [c_1, c_2), ..., [c_last, E)``. Per stage the paper reports, over a final window of
that stage (``window_episodes`` = M·500 episodes, DESIGN "Evaluation protocol"):

- the final-window mean r̄ (Eq. 20) and the stability σ̄ (Eq. 21), read on the ``every``-episode curve
  (500 in the paper, so the window holds M points);
- the converged episode, read on the finer ``fine_every``-episode curve (100 in the paper);

and, per algorithm, the performance change rate ``(r̄_stage3 − r̄_stage1)/|r̄_stage1|·100``. The
recovery time after a change point is this project's addition (the paper discusses adaptation speed
but publishes no number for it).
"""

from __future__ import annotations

from collections.abc import Sequence
from dataclasses import dataclass

import numpy as np

from macph.metrics.curves import _REL_TOL, as_curve, eval_points, point_end_episode

__all__ = [
    "StageMetrics",
    "stage_bounds",
    "stage_metrics",
    "performance_change_rate",
    "recovery_target",
    "recovery_time",
]


@dataclass(frozen=True)
class StageMetrics:
    """Metrics of one stage of a non-stationary run (one row of Table 4/5)."""

    stage: int
    """0-based stage number (stage 1 of the paper is ``0``)."""
    start: int
    """First episode of the stage (the change point that opened it; 0 for the first stage)."""
    stop: int
    """One past the last episode of the stage."""
    window_start: int
    """First episode of the stage's final window (``stop − window_episodes``)."""
    mean: float
    """Final-window mean r̄ over runs and points (Eq. 20)."""
    std: float
    """Final-window std of the run-averaged ``every``-curve (Eq. 21)."""
    converged_episode: int
    """Episode (end of block, absolute) at which the run-averaged ``fine_every``-curve first reaches
    the stage's r̄ inside the final window."""


def stage_bounds(change_points: Sequence[int], episodes: int) -> list[tuple[int, int]]:
    """Stages ``[(0, c_1), (c_1, c_2), ..., (c_last, episodes)]`` as (start, stop) episode pairs.

    Raises:
        ValueError: if the change points are not strictly increasing inside ``(0, episodes)``.
    """
    cps = [int(c) for c in change_points]
    edges = [0, *cps, int(episodes)]
    if any(b <= a for a, b in zip(edges, edges[1:])):
        raise ValueError(f"change points {cps} must be strictly increasing and inside (0, {episodes})")
    return list(zip(edges[:-1], edges[1:]))


def _blocks_of(n: int, every: int, what: str) -> int:
    if n % every:
        raise ValueError(f"{what} of {n} episodes is not a whole number of blocks of {every}")
    return n // every


def stage_metrics(
    returns: np.ndarray,
    change_points: Sequence[int],
    window_episodes: int,
    every: int = 500,
    fine_every: int = 100,
    ddof: int = 1,
) -> list[StageMetrics]:
    """Per-stage final-window metrics of a non-stationary run (Tables 4 and 5).

    Each stage's window ``[stop − window_episodes, stop)`` is cut into blocks counted from the
    window's start, so the change points need not be multiples of ``every`` (with the paper's
    numbers they are, and the blocks coincide with the global curve's).

    Args:
        returns: ``[R, E]`` team return per run per episode; E is the total number of episodes.
        change_points: episodes at which the world changes (strictly increasing, inside ``(0, E)``).
        window_episodes: length of each stage's final window in episodes (M·500 in the paper); a
            multiple of ``every`` and of ``fine_every``.
        every: cadence of the curve that the mean and std are read on (500).
        fine_every: cadence of the curve that convergence is read on (100).
        ddof: degrees of freedom of the std (1 = Eq. 21's ``1/(M−1)``).

    Returns:
        One :class:`StageMetrics` per stage, in order.

    Raises:
        ValueError: if a window is longer than its stage or not a whole number of blocks, or holds
            too few points for the std.
    """
    arr = np.asarray(returns, dtype=np.float64)
    if arr.ndim != 2:
        raise ValueError(f"returns must be [runs, episodes], got shape {arr.shape}")
    if window_episodes < 1:
        raise ValueError(f"window_episodes must be >= 1, got {window_episodes}")
    points = _blocks_of(window_episodes, every, "the stage window")
    _blocks_of(window_episodes, fine_every, "the stage window")
    if points <= ddof:
        raise ValueError(f"the stage window holds {points} points of {every}, too few for ddof={ddof}")
    out: list[StageMetrics] = []
    for i, (start, stop) in enumerate(stage_bounds(change_points, arr.shape[1])):
        if window_episodes > stop - start:
            raise ValueError(f"stage {i} [{start}, {stop}) is shorter than the window of {window_episodes} episodes")
        w0 = stop - window_episodes
        win = eval_points(arr[:, w0:stop], every).mean(axis=0)
        fine_win = eval_points(arr[:, w0:stop], fine_every).mean(axis=0)
        # Same episodes, equal-sized blocks: the fine window's mean equals the coarse one up to rounding.
        target = float(fine_win.mean())
        hit = fine_win >= target - _REL_TOL * max(1.0, abs(target))
        out.append(
            StageMetrics(
                stage=i,
                start=start,
                stop=stop,
                window_start=w0,
                mean=float(win.mean()),
                std=float(np.std(win, ddof=ddof)),
                converged_episode=point_end_episode(int(np.argmax(hit)), fine_every, w0),
            )
        )
    return out


def performance_change_rate(stage1_mean: float, stage3_mean: float) -> float:
    """Performance change (variation) rate in percent: ``(r̄_3 − r̄_1) / |r̄_1| · 100``.

    Stage 1 and stage 3 are the same world, so a rate near 0 means the method returned to its old
    level. Positive means stage 3 is better than stage 1 (rewards are higher-is-better).

    Raises:
        ValueError: if ``stage1_mean`` is 0 (the rate is undefined).
    """
    if stage1_mean == 0:
        raise ValueError("performance change rate is undefined when the stage-1 mean is 0")
    return float((stage3_mean - stage1_mean) / abs(stage1_mean) * 100.0)


def recovery_target(reference_level: float, fraction: float = 1.0) -> float:
    """Level that counts as "recovered": ``ref − (1 − fraction)·|ref|``.

    ``fraction=1`` is the reference itself; ``fraction=0.9`` allows a shortfall of 10 % of ``|ref|``,
    which works the same for negative rewards (ref −50 → target −55) and positive ones (50 → 45).
    """
    if not fraction > 0:
        raise ValueError(f"fraction must be > 0, got {fraction}")
    return float(reference_level - (1.0 - fraction) * abs(reference_level))


def recovery_time(
    curve: np.ndarray,
    change_point_index: int,
    reference_level: float,
    fraction: float = 1.0,
    *,
    every: int,
    stop_index: int | None = None,
) -> int | None:
    """Episodes after a change point until the run-averaged curve regains a reference level.

    Args:
        curve: ``[R, P]`` curve (or ``[P]``, already averaged) at cadence ``every``.
        change_point_index: index of the first point after the change (``change_episode // every``;
            the change must fall on a block edge).
        reference_level: the level to regain, normally the pre-change stage's final-window mean r̄.
        fraction: see :func:`recovery_target` (1.0 = the full level).
        every: episodes per point, to convert points into episodes.
        stop_index: search only points ``< stop_index`` (e.g. the next change point's index);
            default: to the end of the curve.

    Returns:
        ``(k − change_point_index + 1)·every`` for the first point ``k >= change_point_index`` whose
        run-averaged value is ``>=`` the target: the number of episodes from the change to the end of
        the block in which the level is regained (so at least ``every``). ``None`` if the level is
        never regained before ``stop_index``.
    """
    if every < 1:
        raise ValueError(f"every must be >= 1, got {every}")
    avg = as_curve(curve).mean(axis=0)
    stop = avg.shape[0] if stop_index is None else int(stop_index)
    if not 0 <= change_point_index <= stop <= avg.shape[0]:
        raise ValueError(
            f"need 0 <= change_point_index ({change_point_index}) <= stop_index ({stop}) <= points ({avg.shape[0]})"
        )
    target = recovery_target(reference_level, fraction)
    seg = avg[change_point_index:stop]
    hit = np.flatnonzero(seg >= target - _REL_TOL * max(1.0, abs(target)))
    if hit.size == 0:
        return None
    return int((int(hit[0]) + 1) * every)
