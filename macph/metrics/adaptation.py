"""Adaptation metrics per change point: post-change AUC, recovery time, drop depth, dynamic regret.

These are the adaptation metrics of ``docs/readings.md`` ("The change suite"; sources in
``docs/suite.md``), computed per run so that a report can put a 95 % CI over runs on each (:func:`summarize`, built on
:mod:`macph.metrics.intervals`).

Layouts and conventions (shared by every function here):

- ``returns`` is ``[R, E]`` float: the team return of every training episode, per run (R runs, E
  episodes), as in :mod:`macph.metrics.curves`; a 1-D ``[E]`` input is one run and gives ``[1]``
  outputs. Every value must be finite (a NaN or inf anywhere is refused).
- A *change point* ``c`` is an episode index: the new phase starts **at** episode ``c``, so the
  previous phase ends at episode ``c − 1``. Phases are ``[0, c_1), [c_1, c_2), ..., [c_last, E)``
  (:func:`macph.metrics.stages.stage_bounds`); a phase ``[c, phase_end)`` has length
  ``L = phase_end − c``.
- Per-change outputs are per-run arrays ``[R]``; ``e`` counts episodes from the change (``e = 0`` is
  episode ``c``).
- Rewards are higher-is-better. ``r_ref`` is a phase's reference level (e.g. a scripted policy or a
  converged learner) and ``r_rand`` its random-policy level; the normalised scores are invariant to
  adding one constant to the returns and to both levels, and to scaling all of them by a positive
  factor.

Smoothing (recovery time and drop depth) follows L2Metrics (lifelong-learning-systems/l2metrics,
``l2metrics/_localutil.py`` ``smooth`` with ``window="flat"``, applied block by block in
``l2metrics/report.py`` ``Report.smooth_data``; read at commit 5df0731, June 2022); see
:func:`phase_moving_average` for the exact window and edge rule and the points where this module
departs from it.
"""

from __future__ import annotations

from collections.abc import Sequence
from dataclasses import dataclass, field
from typing import Literal

import numpy as np
from numpy.lib.stride_tricks import sliding_window_view

from macph.metrics.curves import _REL_TOL
from macph.metrics.intervals import REPS, Interval, interval
from macph.metrics.stages import stage_bounds

__all__ = [
    "AUC_WINDOW",
    "MA_WINDOW",
    "windows",
    "ChangeMetrics",
    "ChangeSummary",
    "RecoverySummary",
    "adaptation_metrics",
    "drop_depth",
    "dynamic_regret",
    "phase_moving_average",
    "post_change_auc",
    "pre_change_level",
    "recovery_time",
    "recovery_to",
    "summarize",
    "summarize_change",
    "summarize_recovery",
    "terminal_window",
]


# --------------------------------------------------------------------------------------------------
# validation helpers


def _returns(returns: np.ndarray) -> np.ndarray:
    """``returns`` as float64 ``[R, E]`` (a 1-D input is one run), finite, with R, E >= 1."""
    arr = np.asarray(returns, dtype=np.float64)
    if arr.ndim == 1:
        arr = arr[None, :]
    if arr.ndim != 2:
        raise ValueError(f"returns must be [runs, episodes] (or [episodes] for one run), got shape {arr.shape}")
    if arr.shape[0] == 0 or arr.shape[1] == 0:
        raise ValueError(f"returns must hold at least one run and one episode, got shape {arr.shape}")
    if not np.all(np.isfinite(arr)):
        bad = np.argwhere(~np.isfinite(arr))[0]
        raise ValueError(f"returns must be finite; run {bad[0]}, episode {bad[1]} is {arr[bad[0], bad[1]]}")
    return arr


def _int(value: object, name: str) -> int:
    if isinstance(value, bool) or not isinstance(value, (int, np.integer)):
        raise ValueError(f"{name} must be an integer, got {value!r}")
    return int(value)


def _positive(value: object, name: str) -> int:
    v = _int(value, name)
    if v < 1:
        raise ValueError(f"{name} must be >= 1, got {v}")
    return v


def _level(value: object, name: str) -> float:
    arr = np.asarray(value, dtype=np.float64)
    if arr.ndim != 0:
        raise ValueError(f"{name} must be a scalar, got shape {arr.shape}")
    v = float(arr)
    if not np.isfinite(v):
        raise ValueError(f"{name} must be finite, got {v}")
    return v


def _phase(change: object, phase_end: object, episodes: int, *, first: int = 0) -> tuple[int, int]:
    """``(c, stop)`` with ``first <= c < stop <= episodes``; ``phase_end=None`` means ``episodes``."""
    c = _int(change, "change")
    stop = episodes if phase_end is None else _int(phase_end, "phase_end")
    if not first <= c < episodes:
        raise ValueError(f"change {c} is outside the data: need {first} <= change < {episodes} (episodes)")
    if not c < stop <= episodes:
        raise ValueError(f"phase_end {stop} must satisfy change ({c}) < phase_end <= {episodes} (episodes)")
    return c, stop


def _fits(window: int, what: str, c: int, stop: int, episodes: int) -> None:
    if c + window > stop:
        where = "the end of the data" if stop == episodes else f"the phase end {stop}"
        raise ValueError(
            f"{what} of {window} episodes from change {c} runs past {where} (the phase [{c}, {stop}) has {stop - c})"
        )


# --------------------------------------------------------------------------------------------------
# building blocks


AUC_WINDOW = 5_000
"""W at scale 1 (docs/readings.md, "The change suite"): episodes after a change over which the AUC and the drop
are read."""
MA_WINDOW = 500
"""w at scale 1: the moving average of the recovery time and the drop (the evaluation cadence)."""


def windows(phase_length: int) -> tuple[int, int]:
    """``(W, w)`` for a new phase of ``phase_length`` episodes: ``W = min(5000, L // 2)`` (5,000 for every suite
    job at scale 1, half the phase in shrunk ones) and ``w = max(1, min(500, W // 10))``."""
    L = _positive(phase_length, "phase_length")
    W = max(1, min(AUC_WINDOW, L // 2))
    return W, max(1, min(MA_WINDOW, W // 10))


def terminal_window(length: int) -> int:
    """Episodes in a phase's terminal window: the last 10 %, at least 1, i.e. ``ceil(length / 10)``.

    This is exactly L2Metrics' ``mean_data[int((1 − 0.1)·n):]`` (``l2metrics/_localutil.py``
    ``get_terminal_perf``, ``term_window_ratio=0.1``), which keeps ``n − floor(0.9·n) = ceil(n/10)``
    points; it is computed here in integer arithmetic (checked equal for every n up to 10⁶).
    """
    n = _positive(length, "length")
    return -(-n // 10)


def pre_change_level(returns: np.ndarray, change: int, prev_start: int) -> np.ndarray:
    """Pre-change level ``R_pre``: each run's mean return over the terminal window of the previous phase.

    ``R_pre = mean(returns[:, c − k : c])`` with ``k = terminal_window(c − prev_start) = ceil((c −
    prev_start)/10)``: the last 10 % (at least one episode) of the phase ``[prev_start, c)``.

    L2Metrics takes this "terminal performance" on the block's *smoothed* curve; here it is the mean
    of the raw returns (the two agree on an unsmoothed curve; with smoothing, L2Metrics' value also
    draws on episodes just before the terminal window and counts the reflected last episodes twice).

    Args:
        returns: ``[R, E]`` (or ``[E]``) per-run, per-episode team returns.
        change: first episode of the new phase, ``prev_start < change <= E``.
        prev_start: first episode of the previous phase (0 or the previous change point).

    Returns:
        ``[R]`` float64.
    """
    arr = _returns(returns)
    c = _int(change, "change")
    p = _int(prev_start, "prev_start")
    if not 0 <= p < c <= arr.shape[1]:
        raise ValueError(f"need 0 <= prev_start ({p}) < change ({c}) <= episodes ({arr.shape[1]})")
    k = terminal_window(c - p)
    return arr[:, c - k : c].mean(axis=1)


def phase_moving_average(returns: np.ndarray, start: int, stop: int, ma_window: int) -> np.ndarray:
    """Flat moving average of width ``w = ma_window`` inside one phase ``[start, stop)``, per run.

    Entry ``e`` is ``MA_w(R)_{start+e}``, the mean of ``w`` returns at the episodes
    ``start + e − ⌈w/2⌉, ..., start + e + ⌊w/2⌋ − 1`` for ``w >= 2`` (so ``e − 2 .. e + 1`` for ``w = 4``,
    ``e − 3 .. e + 1`` for ``w = 5``, ``e − 2 .. e`` for ``w = 3``, ``e − 1 .. e`` for ``w = 2``,
    ``e`` alone for ``w = 1``): centred on ``e − ½`` for even ``w`` and on ``e − 1`` for odd ``w >= 3``.
    Near the phase edges the indices are **reflected into the phase** without repeating the edge
    episode (numpy ``pad(mode="reflect")``: ``start − j → start + j`` and ``stop − 1 + j → stop − 1 − j``),
    so no episode outside ``[start, stop)`` ever enters: at a change point the average never mixes in
    pre-change (or next-phase) episodes.

    Following L2Metrics: this is its ``smooth(x, window_len=w, window="flat")``, run per block as
    ``Report.smooth_data`` does, reproduced index for index for ``w >= 3`` (same reflection, same
    ``y[floor(w/2 − 1) : −ceil(w/2)]`` cut of the convolution, hence the same asymmetric alignment).
    Departing from it: ``w = 2`` is averaged (L2Metrics returns the data unsmoothed for ``w < 3``);
    a window longer than the phase is refused (L2Metrics silently switches to
    ``min(int(0.2·n), 100)``); NaNs are refused (L2Metrics drops them after padding, which shifts the
    alignment).

    Args:
        returns: ``[R, E]`` (or ``[E]``).
        start, stop: the phase, ``0 <= start < stop <= E``.
        ma_window: ``w``, ``1 <= w <= stop − start``.

    Returns:
        ``[R, stop − start]`` float64.
    """
    arr = _returns(returns)
    a, b = _int(start, "start"), _int(stop, "stop")
    if not 0 <= a < b <= arr.shape[1]:
        raise ValueError(f"need 0 <= start ({a}) < stop ({b}) <= episodes ({arr.shape[1]})")
    w = _positive(ma_window, "ma_window")
    if w > b - a:
        raise ValueError(f"ma_window {w} is longer than the phase [{a}, {b}) of {b - a} episodes")
    ahead = max(0, w // 2 - 1)
    back = w - 1 - ahead  # ceil(w/2) for w >= 2, 0 for w = 1
    seg = np.pad(arr[:, a:b], ((0, 0), (back, ahead)), mode="reflect")
    out: np.ndarray = sliding_window_view(seg, w, axis=1).mean(axis=2)
    return out


# --------------------------------------------------------------------------------------------------
# the four metrics


def post_change_auc(
    returns: np.ndarray,
    change: int,
    window: int,
    r_rand: float,
    r_ref: float,
    *,
    phase_end: int | None = None,
) -> np.ndarray:
    """Post-change normalised AUC: ``AUC_c = (1/W) Σ_{e=c}^{c+W−1} (R_e − r_rand) / (r_ref − r_rand)``.

    The mean over the first ``W`` episodes of the new phase of the raw return, scaled so that the new
    phase's random level is 0 and its reference level 1 (Continual World's AUC idea, without its
    single-task baseline). Values above 1 (better than the reference) and below 0 are kept.

    Args:
        returns: ``[R, E]`` (or ``[E]``).
        change: ``c``, first episode of the new phase, ``0 <= c < E``.
        window: ``W >= 1``; ``[c, c + W)`` must lie inside the data (and inside the phase when
            ``phase_end`` is given).
        r_rand: random-policy level of the new phase (scalar).
        r_ref: reference level of the new phase (scalar), ``!= r_rand``.
        phase_end: one past the new phase's last episode; default ``E``.

    Returns:
        ``[R]`` float64.

    Raises:
        ValueError: bad shapes, NaNs, ``c`` outside the data, ``W <= 0``, the window running past the
            end of the data (or of the phase), ``r_ref == r_rand``.
    """
    arr = _returns(returns)
    c, stop = _phase(change, phase_end, arr.shape[1])
    w = _positive(window, "window")
    _fits(w, "the AUC window", c, stop, arr.shape[1])
    lo, hi = _level(r_rand, "r_rand"), _level(r_ref, "r_ref")
    if hi == lo:
        raise ValueError(f"r_ref and r_rand are both {hi}: the normalised AUC is undefined")
    out: np.ndarray = (arr[:, c : c + w].mean(axis=1) - lo) / (hi - lo)
    return out


def recovery_time(
    returns: np.ndarray,
    change: int,
    phase_end: int,
    prev_start: int,
    ma_window: int,
) -> tuple[np.ndarray, np.ndarray]:
    """Recovery time (L2Metrics): episodes after the change until the smoothed return regains ``R_pre``.

    ``T_c = min{e >= 0 : MA_w(R)_{c+e} >= R_pre}`` per run, with ``R_pre`` from
    :func:`pre_change_level` on ``[prev_start, c)`` and ``MA_w`` from :func:`phase_moving_average` on
    the new phase ``[c, phase_end)`` (never mixing in pre-change episodes). ``T = 0`` means the
    smoothed curve is already at the old level at the change. The window reaches ``⌊w/2⌋ − 1``
    episodes past ``c + e`` (see :func:`phase_moving_average`), so ``T`` is not causal for ``w >= 4``;
    this is L2Metrics' convention. A run that never gets there within the
    phase is **censored** at ``L + 1`` (``L = phase_end − c``) and flagged ``recovered = False``.
    ``>=`` allows a relative slack of 1e-12 (as in :mod:`macph.metrics.curves`), so a curve that sits
    exactly at ``R_pre`` counts as recovered despite rounding in the means.

    Following L2Metrics (``RecoveryTime`` in ``l2metrics/recovery_time.py`` and ``get_terminal_perf``
    in ``l2metrics/_localutil.py``): first 0-based index of the smoothed block with value ``>=`` the
    reference; ``block length + 1`` when never reached; reference = terminal performance over the
    last 10 %. Departing from it: the reference is the phase **immediately before** the change
    (L2Metrics compares a block with the previous training block *of the same task*); ``R_pre`` is
    taken on raw returns (see :func:`pre_change_level`); the smoothing differences listed in
    :func:`phase_moving_average`; the slack on ``>=``.

    Args:
        returns: ``[R, E]`` (or ``[E]``).
        change: ``c``, first episode of the new phase.
        phase_end: one past its last episode (the next change point, or ``E``).
        prev_start: first episode of the previous phase; ``0 <= prev_start < c < phase_end <= E``.
        ma_window: ``w``, ``1 <= w <= L``.

    Returns:
        ``(times, recovered)``: ``[R]`` int64 in ``[0, L − 1]`` or ``L + 1``, and ``[R]`` bool.
    """
    arr = _returns(returns)
    c, stop = _phase(change, phase_end, arr.shape[1], first=1)
    return recovery_to(arr, c, stop, pre_change_level(arr, c, prev_start), ma_window)


def recovery_to(
    returns: np.ndarray, change: int, phase_end: int, level: float | np.ndarray, ma_window: int
) -> tuple[np.ndarray, np.ndarray]:
    """:func:`recovery_time` against a given ``level`` (a scalar, or ``[R]`` one per run) instead of the
    previous phase's: e.g. L2Metrics' own reference when the world returns to one trained in before, the
    terminal level (:func:`pre_change_level`) of the last earlier phase of that world."""
    arr = _returns(returns)
    c, stop = _phase(change, phase_end, arr.shape[1], first=1)
    lv = np.asarray(level, dtype=np.float64)
    if lv.ndim == 0:
        lv = np.full(arr.shape[0], float(lv))
    if lv.shape != (arr.shape[0],) or not np.all(np.isfinite(lv)):
        raise ValueError(f"level must be a finite scalar or one value per run ({arr.shape[0]}), got {lv.tolist()}")
    ma = phase_moving_average(arr, c, stop, ma_window)
    target = lv - _REL_TOL * np.maximum(1.0, np.abs(lv))
    hit: np.ndarray = ma >= target[:, None]
    recovered: np.ndarray = np.asarray(hit.any(axis=1), dtype=bool)
    times: np.ndarray = np.where(recovered, np.argmax(hit, axis=1), stop - c + 1).astype(np.int64)
    return times, recovered


def drop_depth(
    returns: np.ndarray,
    change: int,
    window: int,
    ma_window: int,
    r_pre: float | np.ndarray,
    r_rand: float,
    *,
    phase_end: int | None = None,
) -> np.ndarray:
    """Drop depth (stability-gap analogue): ``D_c = (R_pre − min_{0<=e<W} MA_w(R)_{c+e}) / (R_pre − r_rand)``.

    How far the smoothed return falls after the change, as a fraction of the gap between the
    pre-change level and the new phase's random level: 0 = no drop below ``R_pre``, 1 = down to the
    random level, > 1 = below it, < 0 = the smoothed curve stays above ``R_pre`` throughout the window.
    ``MA_w`` is :func:`phase_moving_average` over the whole new phase ``[c, phase_end)`` (reflected at
    both phase edges, never reading outside it); the minimum is over its first ``W`` entries.

    Args:
        returns: ``[R, E]`` (or ``[E]``).
        change: ``c``, first episode of the new phase, ``0 <= c < E``.
        window: ``W``, ``1 <= W <= L``.
        ma_window: ``w``, ``1 <= w <= L``.
        r_pre: pre-change level, ``[R]`` (from :func:`pre_change_level`) or a scalar for every run.
        r_rand: random-policy level of the new phase (scalar).
        phase_end: one past the new phase's last episode; default ``E``.

    Returns:
        ``[R]`` float64.

    Raises:
        ValueError: bad shapes, NaNs, ``c`` outside the data, ``W`` or ``w`` <= 0 or longer than the
            phase, ``r_pre`` of the wrong length.

    A run with ``r_pre <= r_rand`` (the previous phase never rose above the new phase's random level, so
    the normalisation is undefined or flips sign) gets NaN: it had nothing to lose. Summaries count it apart.
    """
    arr = _returns(returns)
    c, stop = _phase(change, phase_end, arr.shape[1])
    w = _positive(window, "window")
    _fits(w, "the drop window", c, stop, arr.shape[1])
    pre = np.asarray(r_pre, dtype=np.float64)
    if pre.ndim == 0:
        pre = np.full(arr.shape[0], float(pre))
    if pre.shape != (arr.shape[0],):
        raise ValueError(f"r_pre must be a scalar or one value per run ({arr.shape[0]}), got shape {pre.shape}")
    if not np.all(np.isfinite(pre)):
        raise ValueError(f"r_pre must be finite, got {pre.tolist()}")
    lo = _level(r_rand, "r_rand")
    ma = phase_moving_average(arr, c, stop, ma_window)
    gap = pre - lo
    with np.errstate(divide="ignore", invalid="ignore"):
        out: np.ndarray = np.where(gap > 0, (pre - ma[:, :w].min(axis=1)) / gap, np.nan)
    return out


def dynamic_regret(
    returns: np.ndarray,
    change_points: Sequence[int],
    r_ref: Sequence[float],
    r_rand: Sequence[float],
) -> np.ndarray:
    """Normalised dynamic regret per episode over the whole run.

    ``regret = (1/E) Σ_{e=0}^{E−1} (r_ref[k(e)] − R_e) / (r_ref[k(e)] − r_rand[k(e)])``, with ``k(e)``
    the phase of episode ``e``: each phase's shortfall from its own reference level, in units of that
    phase's reference-to-random gap, averaged over all episodes (each episode weighs the same, so a
    longer phase weighs more). 0 = at the reference level throughout, 1 = at the random level
    throughout; negative when the run beats the reference.

    Args:
        returns: ``[R, E]`` (or ``[E]``).
        change_points: strictly increasing episode indices inside ``(0, E)`` (may be empty).
        r_ref: one reference level per phase (``len(change_points) + 1`` values).
        r_rand: one random level per phase, each ``!= r_ref`` of its phase.

    Returns:
        ``[R]`` float64.
    """
    arr = _returns(returns)
    phases = stage_bounds([_int(c, "change point") for c in change_points], arr.shape[1])
    ref, rnd = _levels(r_ref, r_rand, len(phases))
    total = np.zeros(arr.shape[0])
    for (a, b), hi, lo in zip(phases, ref, rnd):
        total += ((hi - arr[:, a:b]) / (hi - lo)).sum(axis=1)
    out: np.ndarray = total / arr.shape[1]
    return out


def _levels(r_ref: Sequence[float], r_rand: Sequence[float], phases: int) -> tuple[list[float], list[float]]:
    ref = [_level(v, f"r_ref[{i}]") for i, v in enumerate(np.atleast_1d(np.asarray(r_ref, dtype=np.float64)))]
    rnd = [_level(v, f"r_rand[{i}]") for i, v in enumerate(np.atleast_1d(np.asarray(r_rand, dtype=np.float64)))]
    if len(ref) != phases or len(rnd) != phases:
        raise ValueError(f"need one r_ref and one r_rand per phase ({phases}), got {len(ref)} and {len(rnd)}")
    same = [i for i, (hi, lo) in enumerate(zip(ref, rnd)) if hi == lo]
    if same:
        raise ValueError(f"r_ref equals r_rand in phases {same}: the normalisation is undefined")
    return ref, rnd


# --------------------------------------------------------------------------------------------------
# per-change bundle and summaries over runs


def _frozen(a: np.ndarray) -> np.ndarray:
    a = np.array(a, copy=True)
    a.setflags(write=False)
    return a


@dataclass(frozen=True)
class ChangeMetrics:
    """The adaptation metrics of one change point, one value per run (read-only ``[R]`` arrays)."""

    index: int
    """0-based number of the change (change ``index`` opens phase ``index + 1``)."""
    change: int
    """``c``: first episode of the new phase."""
    prev_start: int
    """First episode of the previous phase (its terminal window gives ``pre_level``)."""
    phase_end: int
    """One past the last episode of the new phase; ``phase_end − change`` is its length ``L``."""
    window: int
    """``W``: episodes of the AUC and drop windows."""
    ma_window: int
    """``w``: width of the moving average of recovery time and drop depth."""
    r_ref: float
    """Reference level of the new phase."""
    r_rand: float
    """Random level of the new phase."""
    pre_level: np.ndarray = field(repr=False, compare=False)
    """``R_pre`` per run (:func:`pre_change_level`)."""
    auc: np.ndarray = field(repr=False, compare=False)
    """Post-change normalised AUC per run (:func:`post_change_auc`)."""
    recovery_time: np.ndarray = field(repr=False, compare=False)
    """Recovery time per run (int; ``L + 1`` where censored, :func:`recovery_time`)."""
    recovered: np.ndarray = field(repr=False, compare=False)
    """Whether each run regained ``R_pre`` within the phase (bool)."""
    drop_depth: np.ndarray = field(repr=False, compare=False)
    """Drop depth per run (:func:`drop_depth`)."""

    @property
    def phase_length(self) -> int:
        """``L``, so censored recovery times equal ``phase_length + 1``."""
        return self.phase_end - self.change

    @property
    def recovered_fraction(self) -> float:
        """Fraction of runs that recovered."""
        return float(np.mean(self.recovered))


def adaptation_metrics(
    returns: np.ndarray,
    change_points: Sequence[int],
    r_ref: Sequence[float],
    r_rand: Sequence[float],
    window: int,
    ma_window: int,
) -> list[ChangeMetrics]:
    """All per-change adaptation metrics of one run directory's returns, one entry per change point.

    For change ``k`` at ``c = change_points[k]`` the previous phase is ``[prev_start, c)`` and the new
    one ``[c, phase_end)`` (:func:`macph.metrics.stages.stage_bounds`); the AUC and drop depth use the
    new phase's levels ``r_ref[k + 1]``, ``r_rand[k + 1]``, and every window stays inside the new phase.
    The whole-run summary is :func:`dynamic_regret` with the same ``returns``, ``change_points``,
    ``r_ref`` and ``r_rand``.

    Args:
        returns: ``[R, E]`` (or ``[E]``).
        change_points: strictly increasing, inside ``(0, E)``; none gives ``[]``.
        r_ref, r_rand: one level per phase (``len(change_points) + 1`` each).
        window: ``W`` of the AUC and drop depth, at most the shortest post-change phase.
        ma_window: ``w`` of the moving average, at most the shortest post-change phase.

    Raises:
        ValueError: as the underlying functions (including a run with ``R_pre <= r_rand`` for the
            drop depth).
    """
    arr = _returns(returns)
    phases = stage_bounds([_int(c, "change point") for c in change_points], arr.shape[1])
    ref, rnd = _levels(r_ref, r_rand, len(phases))
    window, ma_window = _positive(window, "window"), _positive(ma_window, "ma_window")
    out: list[ChangeMetrics] = []
    for k in range(len(phases) - 1):
        prev_start = phases[k][0]
        c, stop = phases[k + 1]
        pre = pre_change_level(arr, c, prev_start)
        times, recovered = recovery_time(arr, c, stop, prev_start, ma_window)
        out.append(
            ChangeMetrics(
                index=k,
                change=c,
                prev_start=prev_start,
                phase_end=stop,
                window=window,
                ma_window=ma_window,
                r_ref=ref[k + 1],
                r_rand=rnd[k + 1],
                pre_level=_frozen(pre),
                auc=_frozen(post_change_auc(arr, c, window, rnd[k + 1], ref[k + 1], phase_end=stop)),
                recovery_time=_frozen(times),
                recovered=_frozen(recovered),
                drop_depth=_frozen(drop_depth(arr, c, window, ma_window, pre, rnd[k + 1], phase_end=stop)),
            )
        )
    return out


def summarize(
    values: np.ndarray, statistic: Literal["mean", "iqm"] = "mean", reps: int = REPS, seed: int = 0
) -> Interval:
    """``statistic`` over runs of a per-run ``[R]`` array with its 95 % CI.

    A thin wrapper of :func:`macph.metrics.intervals.interval` (rliable's seeded stratified bootstrap,
    percentile CI) that insists on one value per run.
    """
    arr = np.asarray(values, dtype=np.float64)
    if arr.ndim != 1:
        raise ValueError(f"values must be one score per run, [R], got shape {arr.shape}")
    return interval(arr, statistic, reps, seed)


@dataclass(frozen=True)
class RecoverySummary:
    """Recovery time over runs, with how many runs recovered beside it."""

    time: Interval
    """Mean (or IQM) recovery time and its CI, censored runs counted at ``L + 1`` (so with any
    censored run it understates the true time)."""
    recovered: int
    """Runs that recovered."""
    runs: int
    """Runs in all."""
    median: float | None = None
    """The Kaplan–Meier median recovery time: with every censored run censored at the same ``L + 1``, the sample
    median of the times when more than half of the runs recovered; None otherwise (not reached)."""

    @property
    def recovered_fraction(self) -> float:
        return self.recovered / self.runs

    def text(self) -> str:
        """What a table shows, the censored times never averaged: ``none recovered (0/5)``, ``2/5 (median not
        reached)``, ``4/5, median 3,410``."""
        if self.recovered == 0:
            return f"none recovered (0/{self.runs})"
        if self.median is None:
            return f"{self.recovered}/{self.runs} (median not reached)"
        return f"{self.recovered}/{self.runs}, median {self.median:,.0f}"

    def __str__(self) -> str:
        return f"{self.time} ({self.recovered}/{self.runs} recovered)"


def summarize_recovery(
    times: np.ndarray,
    recovered: np.ndarray,
    statistic: Literal["mean", "iqm"] = "mean",
    reps: int = REPS,
    seed: int = 0,
) -> RecoverySummary:
    """:func:`summarize` of the recovery times plus the count of runs that recovered."""
    rec = np.asarray(recovered)
    t = np.asarray(times)
    if rec.dtype != np.bool_ or rec.ndim != 1 or rec.shape != t.shape:
        raise ValueError(f"recovered must be a bool [R] array matching times {t.shape}, got {rec.dtype} {rec.shape}")
    got = int(rec.sum())
    median = float(np.median(t)) if 2 * got > rec.size else None  # censored runs all at L + 1, above every time
    return RecoverySummary(time=summarize(t, statistic, reps, seed), recovered=got, runs=int(rec.size), median=median)


@dataclass(frozen=True)
class ChangeSummary:
    """One change point's metrics as estimates over runs with 95 % CIs (one row of a report table)."""

    change: int
    pre_level: Interval
    auc: Interval
    drop_depth: Interval
    recovery: RecoverySummary


def summarize_change(
    metrics: ChangeMetrics, statistic: Literal["mean", "iqm"] = "mean", reps: int = REPS, seed: int = 0
) -> ChangeSummary:
    """Every per-run array of ``metrics`` summarised with :func:`summarize` (same bootstrap settings)."""
    return ChangeSummary(
        change=metrics.change,
        pre_level=summarize(metrics.pre_level, statistic, reps, seed),
        auc=summarize(metrics.auc, statistic, reps, seed),
        drop_depth=summarize(metrics.drop_depth, statistic, reps, seed),
        recovery=summarize_recovery(metrics.recovery_time, metrics.recovered, statistic, reps, seed),
    )
