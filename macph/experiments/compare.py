"""Compare two configurations' runs: per-run scores, the CI of the difference, Welch's p, a verdict.

A run's *score* is what the paper's tables report per configuration, taken per run: the final-window
mean (the last M evaluation points of ``eval_every`` episodes; M = 40 navigation, 20 communication) for
standard scenarios, each stage's window mean (the last M·eval_every episodes of the stage) for the
non-stationary ones. ``macph compare DIR_A DIR_B`` prints, per score, both means with their 95 % CIs,
the difference with its CI, Welch's p and the verdict of the claim "A above B" (higher return is
better; :mod:`macph.metrics.intervals`). A note says when the two sides come from different code revisions
(:func:`revision_note`), or one of them records none.
"""

from __future__ import annotations

from collections.abc import Sequence
from pathlib import Path

import numpy as np

from macph.buffers.config import PER_RUN_FIELDS
from macph.experiments import paper
from macph.experiments.records import RunRecord, load_record, merge_runs, split_per_run
from macph.metrics import eval_points, stage_bounds
from macph.metrics.intervals import Comparison, Interval, compare, verdict

__all__ = [
    "LOWER_IS_BETTER",
    "adaptation_scores",
    "run_scores",
    "record_scores",
    "all_scores",
    "load_scores",
    "load_pooled_record",
    "load_pooled_scores",
    "compare_scores",
    "format_comparison",
    "revision_note",
]


def run_scores(
    returns: np.ndarray, eval_every: int, window: int, change_points: Sequence[int] = ()
) -> dict[str, np.ndarray]:
    """Per-run scores ``{name: [R]}`` of a ``[R, episodes]`` return array (module docstring)."""
    if isinstance(window, bool) or not isinstance(window, int) or window < 1:
        raise ValueError(f"the window M must be at least 1 evaluation point, got {window!r}")
    arr = np.asarray(returns, dtype=np.float64)
    if not change_points:
        pts = eval_points(arr, eval_every)
        if pts.shape[1] < window:
            raise ValueError(f"the runs hold {pts.shape[1]} evaluation points, fewer than the window M = {window}")
        return {"final": pts[:, -window:].mean(axis=1)}
    out = {}
    span = window * eval_every
    for k, (start, stop) in enumerate(stage_bounds(change_points, arr.shape[1])):
        if stop - start < span:
            raise ValueError(f"stage {k + 1} [{start}, {stop}) is shorter than its window of {span} episodes")
        out[f"stage {k + 1}"] = arr[:, stop - span : stop].mean(axis=1)
    return out


def record_scores(rec: RunRecord, window: int | None = None) -> dict[str, np.ndarray]:
    """:func:`run_scores` of a finished run record (M from the paper's windows unless given)."""
    if rec.episodes_done < int(rec.config["episodes"]):
        raise ValueError(f"{rec.path}: unfinished ({rec.episodes_done} of {rec.config['episodes']} episodes)")
    m = window if window is not None else paper.WINDOWS.get(paper.base_scenario(rec.scenario), 40)
    try:
        return run_scores(rec.returns, rec.eval_every, m, rec.change_points)
    except ValueError as exc:
        hint = "" if window is not None else " (the paper's for this scenario; --window sets another)"
        raise ValueError(f"{rec.path}: {exc}{hint}") from None


LOWER_IS_BETTER = " (lower is better)"
"""The suffix of a score's name whose smaller values are the better ones (the adaptation metrics but the AUC)."""


def adaptation_scores(rec: RunRecord) -> dict[str, np.ndarray]:
    """Per-run adaptation scores of a non-stationary record of a built-in scenario (``{}`` otherwise): per
    change point the post-change AUC, the recovery time (censored runs at the phase length + 1) and the drop
    depth, and the dynamic regret (:mod:`macph.experiments.adaptation`). Only metrics every run has."""
    from macph.experiments.adaptation import record_adaptation

    got = record_adaptation(rec)
    if got is None:
        return {}
    out: dict[str, np.ndarray] = {}
    for k, ch in enumerate(got.changes):
        at = f"change {k + 1} (episode {ch.change:,})"
        if ch.metrics is not None:
            out[f"AUC after {at}"] = np.asarray(ch.metrics.auc, dtype=np.float64)
            if np.all(np.isfinite(ch.metrics.drop_depth)):
                out[f"drop after {at}{LOWER_IS_BETTER}"] = np.asarray(ch.metrics.drop_depth, dtype=np.float64)
            out[f"recovery episodes after {at}{LOWER_IS_BETTER}"] = np.asarray(
                ch.metrics.recovery_time, dtype=np.float64
            )
        if ch.recovery_home_times is not None:
            out[f"recovery episodes after {at} to this world's earlier level{LOWER_IS_BETTER}"] = np.asarray(
                ch.recovery_home_times, dtype=np.float64
            )
    if got.regret_per_run is not None:
        out[f"dynamic regret{LOWER_IS_BETTER}"] = np.asarray(got.regret_per_run, dtype=np.float64)
    return out


def _single(run_dir: str | Path) -> RunRecord:
    rec = load_record(run_dir)
    parts = split_per_run(rec)
    if len(parts) > 1:
        raise ValueError(
            f"{run_dir} trained {len(parts)} configurations as one batched job (per-run values of "
            f"{', '.join(k for k in PER_RUN_FIELDS if isinstance(rec.get(k), list))}); compare its report instead"
        )
    return rec


def all_scores(rec: RunRecord, window: int | None = None) -> dict[str, np.ndarray]:
    """A record's protocol scores (:func:`record_scores`) and its adaptation scores (:func:`adaptation_scores`)."""
    return {**record_scores(rec, window), **adaptation_scores(rec)}


def load_scores(run_dir: str | Path, window: int | None = None) -> tuple[RunRecord, dict[str, np.ndarray]]:
    rec = _single(run_dir)
    return rec, all_scores(rec, window)


def load_pooled_record(run_dirs: Sequence[str | Path]) -> RunRecord:
    """The record of one directory, or of several trained with different base seeds pooled into one
    (:func:`macph.experiments.records.merge_runs`: the same configuration, finished and uninterrupted)."""
    if len(run_dirs) == 1:
        return _single(run_dirs[0])
    return merge_runs([_single(d) for d in run_dirs])


def load_pooled_scores(
    run_dirs: Sequence[str | Path], window: int | None = None
) -> tuple[RunRecord, dict[str, np.ndarray]]:
    """:func:`all_scores` of :func:`load_pooled_record`."""
    rec = load_pooled_record(run_dirs)
    return rec, all_scores(rec, window)


def compare_scores(a: dict[str, np.ndarray], b: dict[str, np.ndarray], reps: int = 2000) -> dict[str, Comparison]:
    """One :class:`~macph.metrics.intervals.Comparison` per score both sides have."""
    if set(a) != set(b):
        common = [k for k in a if k in b]
        only = sorted(set(a) ^ set(b))
        # adaptation scores can be missing on one side (a drop depth needs every run above random before
        # the change); the protocol's scores cannot
        if not common or any(not (LOWER_IS_BETTER in k or k.startswith("AUC")) for k in only):
            raise ValueError(f"the runs have different scores ({sorted(a)} against {sorted(b)}): not the same protocol")
        return {k: compare(a[k], b[k], reps=reps) for k in common}
    return {k: compare(a[k], b[k], reps=reps) for k in a}


def _revisions(recs: Sequence[RunRecord]) -> tuple[str | None, ...] | None:
    """The code revisions of one side's records, in order and once each; None when one records none."""
    out: list[str | None] = []
    for rec in recs:
        revs = rec.code_revisions
        if not revs:
            return None
        out += [r for r in revs if r not in out]
    return tuple(out)


def _short(rev: str | None) -> str:
    if rev is None:
        return "unrecorded"
    return rev[:10] if len(rev) == 40 and all(c in "0123456789abcdef" for c in rev) else rev


def revision_note(name_a: str, recs_a: Sequence[RunRecord], name_b: str, recs_b: Sequence[RunRecord]) -> str | None:
    """One line when the two sides' runs come from different code revisions (or a side records none, being
    written before macph recorded it): a difference may then be the code's, not the configurations'. None when
    both were trained under the same one commit (or the same version outside a checkout)."""
    a, b = _revisions(recs_a), _revisions(recs_b)
    if a is None or b is None:
        which = "neither run records" if a is None and b is None else f"{name_a if a is None else name_b} records"
        return (
            f"note: {which} the code revision it was trained under (written before macph recorded it), so the "
            f"two may come from different code"
        )
    if a == b and len(a) == 1 and a[0] is not None:
        return None
    show = lambda revs: " then ".join(_short(r) for r in revs)  # noqa: E731
    if a == b:
        return f"note: both runs were trained across several code revisions ({show(a)}), resumed under new code"
    return (
        f"note: the runs come from different code revisions (A: {show(a)}; B: {show(b)}): a difference may be "
        f"the code's as well as the configurations'"
    )


def format_comparison(name_a: str, name_b: str, result: dict[str, Comparison]) -> str:
    """A Markdown table of :func:`compare_scores`' result."""
    lines = [
        f"A = {name_a}",
        f"B = {name_b}",
        "",
        "| score | A mean [95% CI] | B mean [95% CI] | A − B [95% CI] | Welch p | P(A > B) | A better than B |",
        "|---|---|---|---|---|---|---|",
    ]
    for k, c in result.items():
        better = c.verdict
        if k.endswith(LOWER_IS_BETTER):  # A is better where A − B lies below 0
            d = c.difference
            better = verdict(Interval(-d.value, -d.high, -d.low), min(len(c.scores_a), len(c.scores_b)))
        lines.append(
            f"| {k} | {c.a} | {c.b} | {c.difference} | {c.p_value:.3g} | {c.prob_improvement.value:.2f} | {better} |"
        )
    lines += ["", "CIs: stratified bootstrap over runs (rliable), 2,000 resamples; p: Welch's two-sided t-test."]
    return "\n".join(lines)
