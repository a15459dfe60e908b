"""The adaptation metrics of a non-stationary run record, per change point, with their CIs over runs.

For every change point c of a record (built-in ``-ns`` scenarios): the post-change normalised AUC, the
recovery time with the fraction of runs that recover, the drop depth, and over the whole run the dynamic
regret (:mod:`macph.metrics.adaptation`; definitions and windows in ``docs/readings.md``, "The change
suite"). The reference levels of each phase are found by the phase's content
(:func:`macph.envs.reference.reference_levels`: the scripted reference of that world and the random
policy); a phase without measured references gets no normalised metrics (its cells say so).

Windows: W = min(5,000, L // 2) episodes after the change (L: the new phase's length; 5,000 for every suite
job at scale 1, half the phase in shrunk ones) for the AUC and the drop, and a moving average of
w = max(1, min(500, W // 10)) episodes for the recovery and the drop.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np

from macph.experiments.records import RunRecord
from macph.metrics.adaptation import (
    AUC_WINDOW,
    MA_WINDOW,
    ChangeMetrics,
    adaptation_metrics,
    dynamic_regret,
    summarize_recovery,
    windows,
)
from macph.metrics.adaptation import RecoverySummary as RecoverySummary
from macph.metrics.intervals import Interval, interval
from macph.metrics.stages import stage_bounds

__all__ = [
    "AUC_WINDOW",
    "MA_WINDOW",
    "ChangeRow",
    "RecordAdaptation",
    "phase_references",
    "record_adaptation",
    "windows",
]


@dataclass(frozen=True)
class ChangeRow:
    """One change point of one record: per-run arrays and their summaries."""

    change: int
    """The episode the new phase starts at."""
    into: str
    """What the new phase changes, in words (``paper world`` when it is the paper's)."""
    ref: float | None
    """The new phase's scripted reference level (None: not measured)."""
    rand: float | None
    """The new phase's random-policy level."""
    window: int
    ma_window: int
    metrics: ChangeMetrics | None
    """None when the new phase has no references (then only the recovery time is read)."""
    auc: Interval | None
    drop: Interval | None
    drop_runs: int
    """Runs with a drop depth (a run whose pre-change level was below the new phase's random level has none)."""
    recovery: RecoverySummary
    pre_level: Interval
    home: int | None = None
    """The earlier phase of the same world when the change returns to one (None otherwise)."""
    recovery_home: RecoverySummary | None = None
    """Recovery to that phase's terminal level (L2Metrics' own reference: the previous block of the same task);
    the secondary metric added in docs/readings.md's addendum. None when the world is new."""
    recovery_home_times: np.ndarray | None = None


@dataclass(frozen=True)
class RecordAdaptation:
    """Every change of a record, the dynamic regret, and how the phases' references were found."""

    changes: tuple[ChangeRow, ...]
    regret: Interval | None
    """Dynamic regret (mean per episode, 0 = the reference throughout, 1 = random), None without references
    for every phase."""
    regret_per_run: np.ndarray | None
    references: tuple[dict[str, float] | None, ...]
    """Per phase ``{"scripted": level, "random": level}`` or None."""


def _phase_words(phase: dict) -> str:
    from macph.envs.schedule import Phase

    base = Phase().to_dict()
    diff = {k: v for k, v in Phase.from_dict(dict(phase)).to_dict().items() if base.get(k) != v}
    if not diff:
        return "paper world"
    return ", ".join(f"{k}={v}" for k, v in diff.items() if k != "positions")


def _resolved_phases(rec: RunRecord) -> list[dict]:
    """The record's phases as ``Phase.to_dict`` mappings: its ``phases``, or the paper's (no obstacles, two
    hidden obstacles, alternating), read from the recorded config alone (a record need not load as a whole
    current config)."""
    from macph.envs.schedule import Phase, paper_schedule

    n = len(rec.change_points) + 1
    given = rec.config.get("phases")
    if given:
        return [Phase.from_dict(dict(p)).to_dict() for p in given]
    paper = paper_schedule(str(rec.scenario), seed=0)
    return [(paper.phases[0] if k % 2 == 0 else paper.phases[1]).to_dict() for k in range(n)]


def phase_references(rec: RunRecord) -> tuple[list[dict], list[dict[str, float] | None]]:
    """The record's resolved phases (``Phase.to_dict`` each) and, per phase, its measured scripted and random
    levels (None where the world was not measured)."""
    from macph.envs.reference import reference_levels

    phases = _resolved_phases(rec)
    convention = str(rec.config.get("convention", "mpe"))
    refs: list[dict[str, float] | None] = []
    if str(rec.scenario).startswith("navigation") and int(rec.config.get("n_agents", 3)) != 3:
        return phases, [None] * len(phases)  # the references were measured with the paper's 3 agents
    for ph in phases:
        found = reference_levels(str(rec.scenario), ph, convention)
        if "scripted" in found and "random" in found:
            refs.append({"scripted": float(found["scripted"]["mean"]), "random": float(found["random"]["mean"])})
        else:
            refs.append(None)
    return phases, refs


def _iv(values: np.ndarray) -> Interval | None:
    v = np.asarray(values, dtype=np.float64)
    v = v[np.isfinite(v)]
    return interval(v) if v.size >= 2 else None


def record_adaptation(rec: RunRecord, returns: np.ndarray | None = None) -> RecordAdaptation | None:
    """The adaptation metrics of a non-stationary record (None for a stationary one, a third-party env, or a
    record that has not reached its first change plus one window). ``returns`` ``[R, E]`` may be given
    (e.g. the stacked runs of a report group); default the record's own."""
    cps = list(rec.change_points)
    if not cps or rec.config.get("env") or not str(rec.scenario).endswith("-ns"):
        return None
    ret = np.asarray(rec.returns if returns is None else returns, dtype=np.float64)
    ret = ret[np.all(np.isfinite(ret), axis=1)]  # runs stopped on non-finite values are left out
    E = ret.shape[1]
    cps = [c for c in cps if c < E]
    if not cps or ret.shape[0] == 0:
        return None
    bounds = stage_bounds(cps, E)
    phases, refs = phase_references(rec)
    rows = []
    for k, c in enumerate(cps):
        start, stop = bounds[k + 1]
        W, w = windows(stop - start)
        if stop - start < W:
            break
        ref = refs[k + 1] if k + 1 < len(refs) else None
        sub = ret[:, :stop]
        if ref is not None:
            levels = [r or {"scripted": math.nan, "random": math.nan} for r in refs[: k + 2]]
            # the metrics of this change alone: its previous and new phase
            m = adaptation_metrics(
                sub[:, bounds[k][0] :],
                [c - bounds[k][0]],
                [levels[k]["scripted"], ref["scripted"]],
                [levels[k]["random"], ref["random"]],
                W,
                w,
            )[0]
        else:
            m = None
        from macph.metrics.adaptation import pre_change_level, recovery_time, recovery_to

        pre = pre_change_level(sub, c, bounds[k][0])
        times, recovered = recovery_time(sub, c, stop, bounds[k][0], w)
        home = next((j for j in range(k, -1, -1) if k + 1 < len(phases) and phases[j] == phases[k + 1]), None)
        home_times = home_summary = None
        if home is not None:
            level = pre_change_level(sub, bounds[home][1], bounds[home][0])
            home_times, home_rec = recovery_to(sub, c, stop, level, w)
            home_summary = summarize_recovery(home_times, home_rec)
        drop = None if m is None else m.drop_depth
        rows.append(
            ChangeRow(
                change=c,
                into=_phase_words(phases[k + 1]) if k + 1 < len(phases) else "?",
                ref=None if ref is None else ref["scripted"],
                rand=None if ref is None else ref["random"],
                window=W,
                ma_window=w,
                metrics=m,
                auc=None if m is None else _iv(m.auc),
                drop=None if drop is None else _iv(drop),
                drop_runs=0 if drop is None else int(np.isfinite(drop).sum()),
                recovery=summarize_recovery(times, recovered),
                pre_level=interval(pre) if pre.size >= 2 else Interval(float(pre.mean()), math.nan, math.nan),
                home=home,
                recovery_home=home_summary,
                recovery_home_times=home_times,
            )
        )
    regret = per_run = None
    if all(r is not None for r in refs[: len(cps) + 1]):
        per_run = dynamic_regret(
            ret,
            cps,
            [r["scripted"] for r in refs[: len(cps) + 1]],  # type: ignore[index]
            [r["random"] for r in refs[: len(cps) + 1]],  # type: ignore[index]
        )
        regret = _iv(per_run)
    return RecordAdaptation(tuple(rows), regret, per_run, tuple(refs))
