"""ADAPTATION.md's "Why a warm start loses: the oracle 2×2": each factor's share of the gap to the fresh learner.

Reads the ``oracle-<scenario>`` protocols' jobs (:func:`macph.experiments.protocols.oracle_job`; three arms per
job, split back with :func:`~macph.experiments.records.split_per_run`), the study's warm learner of the same
preset and the cell's fresh learner, all under one results root. The metric and the shares are the ones
pre-registered in docs/readings.md ("Responses to a change, and the oracle 2×2"): per arm the level over the
changed phase's last 10 %; gap = fresh − warm; replay's share = (empty − warm) / gap, the networks' = (reset −
warm) / gap, the interaction both − empty − reset + warm, what is left fresh − both; 95 % percentile CIs from
an independent bootstrap of every arm's runs (:func:`bootstrap`). The return: episodes after the second change
until a run's 10-episode mean regains its own first-phase level (:func:`return_times`).
"""

from __future__ import annotations

from collections.abc import Callable, Sequence
from pathlib import Path

import numpy as np

from macph.experiments.adaptation import record_adaptation
from macph.experiments.protocols import FRESH, ORACLE_PRESETS, PROTOCOLS, STUDY_KINDS, oracle_job
from macph.experiments.records import RunRecord, load_finished, split_per_run
from macph.metrics.adaptation import terminal_window
from macph.metrics.intervals import Interval, interval

__all__ = ["ARMS", "bootstrap", "oracle_section", "return_times", "shares"]

ARMS = {("all", "keep"): "reset", ("none", "empty"): "empty", ("all", "empty"): "both"}
"""An oracle job's arm by its (adapt.reset, adapt.replay)."""
RETURN_WINDOW = 10
"""Episodes per mean in :func:`return_times`."""
PRE_EPISODES = 1_000
"""Episodes before the first change whose mean is a run's first-phase level (:func:`return_times`)."""


def bootstrap(
    groups: Sequence[np.ndarray], stat: Callable[..., float], reps: int = 4000, seed: int = 0
) -> Interval | None:
    """``stat(*means)`` of the groups' means with a 95 % percentile CI, each group's runs resampled on their own
    (the arms are independent runs). None when a group has fewer than two runs or the statistic is undefined."""
    gs = [np.asarray(g, dtype=np.float64) for g in groups]
    if any(g.size < 2 for g in gs):
        return None
    value = stat(*(g.mean() for g in gs))
    if not np.isfinite(value):
        return None
    rng = np.random.default_rng(seed)
    means = [g[rng.integers(0, g.size, (reps, g.size))].mean(axis=1) for g in gs]
    with np.errstate(divide="ignore", invalid="ignore"):
        draws = np.array([stat(*(m[i] for m in means)) for i in range(reps)])
    draws = draws[np.isfinite(draws)]
    lo, hi = np.percentile(draws, [2.5, 97.5])
    return Interval(float(value), float(lo), float(hi))


def shares(warm: np.ndarray, fresh: np.ndarray, arms: dict[str, np.ndarray]) -> dict[str, Interval | None]:
    """The 2×2's decomposition (module docstring) from each arm's per-run levels."""
    out: dict[str, Interval | None] = {
        "gap": bootstrap([fresh, warm], lambda f, w: f - w),
    }
    if "empty" in arms:
        out["replay"] = bootstrap([arms["empty"], warm, fresh], lambda e, w, f: (e - w) / (f - w))
    if "reset" in arms:
        out["networks"] = bootstrap([arms["reset"], warm, fresh], lambda r, w, f: (r - w) / (f - w))
    if {"empty", "reset", "both"} <= set(arms):
        out["interaction"] = bootstrap(
            [arms["both"], arms["empty"], arms["reset"], warm], lambda b, e, r, w: b - e - r + w
        )
    if "both" in arms:
        out["left"] = bootstrap([fresh, arms["both"]], lambda f, b: f - b)
    return out


def return_times(returns: np.ndarray, first: int, second: int) -> np.ndarray:
    """``[R]`` float: per run, the episodes after ``second`` until its mean over :data:`RETURN_WINDOW` episodes
    first regains its own first-phase level (its mean over the :data:`PRE_EPISODES` before ``first``), counted to
    the end of that window; ``inf`` when it never does (censored at the end of the record)."""
    ret = np.asarray(returns, dtype=np.float64)
    pre = ret[:, first - PRE_EPISODES : first].mean(axis=1)
    after = ret[:, second:]
    w = RETURN_WINDOW
    if after.shape[1] < w:
        return np.full(ret.shape[0], np.inf)
    c = np.cumsum(np.pad(after, ((0, 0), (1, 0))), axis=1)
    means = (c[:, w:] - c[:, :-w]) / w  # [R, T - w + 1]
    out = np.full(ret.shape[0], np.inf)
    for r in range(ret.shape[0]):
        hit = np.flatnonzero(means[r] >= pre[r])
        if hit.size:
            out[r] = hit[0] + w
    return out


def _finite(rec: RunRecord) -> np.ndarray:
    ret = np.asarray(rec.returns, dtype=np.float64)
    return ret[np.all(np.isfinite(ret), axis=1)]


def _level(rec: RunRecord, stop: int, length: int) -> np.ndarray:
    return _finite(rec)[:, stop - terminal_window(length) : stop].mean(axis=1)


def _v(iv: Interval | None, digits: int = 1, pct: bool = False) -> str:
    if iv is None:
        return "-"
    k = 100.0 if pct else 1.0
    unit = " %" if pct else ""
    return f"{iv.value * k:.{digits}f}{unit} [{iv.low * k:.{digits}f}, {iv.high * k:.{digits}f}]"


def _iv(x: np.ndarray) -> Interval | None:
    x = np.asarray(x, dtype=np.float64)
    x = x[np.isfinite(x)]
    return interval(x) if x.size >= 2 else None


def _return_text(t: np.ndarray) -> str:
    n, got = t.size, int(np.isfinite(t).sum())
    if got == 0:
        return f"none of {n} regains it"
    med = float(np.median(t)) if got * 2 > n else None  # common censoring: the KM median is the sample median
    return f"{got}/{n}" + (f", median {med:,.0f} episodes" if med is not None else ", median not reached")


def _shown(iv: Interval | None) -> str:
    if iv is None:
        return "-"
    return "shown" if iv.low > 0 or iv.high < 0 else "not shown at 5 runs"


def oracle_section(root: str | Path) -> list[str]:
    """The Markdown lines of ADAPTATION.md's 2×2 section for the runs under ``root``."""
    root = Path(root)
    lines = [
        "## Why a warm start loses: the oracle 2×2",
        "",
        'The change point told (`adapt.trigger=oracle`; docs/readings.md, "Responses to a change, and the oracle '
        '2×2", pre-registered before the first run). Three arms per job, 5 runs each: *reset* (networks, Adam and '
        "σ drawn anew, replay kept, warm-up restarted), *empty* (networks kept, replay emptied), *both*; the fourth "
        "cell is the study's warm learner. Level: the mean of the changed phase's last 10 %. Gap = fresh − warm; "
        "replay's share = (empty − warm) / gap; the networks' = (reset − warm) / gap; interaction = both − empty − "
        "reset + warm; left = fresh − both. 95 % CIs: percentile bootstrap of every arm's runs (4,000 resamples); "
        'a share is *shown* when its CI excludes 0. "Networks" means networks + Adam + σ (a reset renews all '
        "three). Bootstrap CIs at 5 runs undercover (a nominal 95 % covers about 88 % for a difference of two means, "
        "84 % for one mean: `python bench/bootstrap_coverage.py`; the shares' ratios were not simulated): read a "
        "bound near 0 as weak.",
        "",
    ]
    for scenario, kinds in STUDY_KINDS.items():
        suite = PROTOCOLS[f"suite-{scenario}"]
        proto = PROTOCOLS[f"oracle-{scenario}"]
        for kind in kinds:
            for preset in ORACLE_PRESETS[scenario].get(kind, ()):
                job = oracle_job(scenario, kind, preset)
                lines += [f"### {scenario}, `{kind}`, {preset.upper()}", ""]
                rec = load_finished(root / proto.name / job.name)
                warm = load_finished(root / suite.name / f"{scenario}-{kind}-{preset}")
                fresh = load_finished(root / suite.name / f"{scenario}-{kind}-{FRESH}")
                cmd = f"macph reproduce {proto.name} --only {job.name} --out {root} --runs 5 --seed 0"
                if rec is None or warm is None or fresh is None:
                    missing = [
                        n
                        for n, r in (("this job", rec), ("the warm learner", warm), ("the fresh learner", fresh))
                        if r is None
                    ]
                    lines += [f"not run yet ({', '.join(missing)}): `{cmd}`", ""]
                    continue
                first, second = job.change_points
                length = second - first
                arms: dict[str, RunRecord] = {}
                for part in split_per_run(rec):
                    name = ARMS.get((part.get("adapt.reset"), part.get("adapt.replay")))
                    if name is not None:
                        arms[name] = part
                levels = {n: _level(a, second, length) for n, a in arms.items()}
                w_level, f_level = (
                    _level(warm, second, length),
                    _finite(fresh)[:, length - terminal_window(length) : length].mean(axis=1),
                )
                sh = shares(w_level, f_level, levels)
                lines += [
                    f"`{cmd}`",
                    "",
                    "| arm | networks | replay | level after the changed phase [95% CI] | post-change AUC [95% CI] |",
                    "|---|---|---|---|---|",
                ]
                warm_auc = _auc(warm)
                lines.append(
                    f"| warm (the study's {preset}) | kept | kept | {_v(_iv(w_level))} | {_v(_iv(warm_auc), 2)} |"
                )
                for name, words in (
                    ("reset", ("reset", "kept")),
                    ("empty", ("kept", "emptied")),
                    ("both", ("reset", "emptied")),
                ):
                    if name in arms:
                        lines.append(
                            f"| {name} | {words[0]} | {words[1]} | {_v(_iv(levels[name]))} | {_v(_iv(_auc(arms[name])), 2)} |"
                        )
                lines.append(f"| fresh MADDPG in the changed world | new | new | {_v(_iv(f_level))} | - |")
                gap = sh["gap"]
                lines += ["", f"- gap (fresh − warm): {_v(gap)} ({_shown(gap)})"]
                if gap is not None and (gap.low > 0 or gap.high < 0):
                    lines += [
                        f"- the replay's share: {_v(sh.get('replay'), 0, pct=True)} ({_shown(sh.get('replay'))})",
                        f"- the networks' share: {_v(sh.get('networks'), 0, pct=True)} ({_shown(sh.get('networks'))})",
                    ]
                else:  # no gap to split: each arm against the warm learner instead
                    diffs = {n: bootstrap([levels[n], w_level], lambda a, b: a - b) for n in levels}
                    lines.append(
                        "- no gap shown, so no share to split; each arm against the warm learner: "
                        + ", ".join(f"{n} {_v(d)} ({_shown(d)})" for n, d in diffs.items())
                    )
                lines += [
                    f"- interaction (both − empty − reset + warm): {_v(sh.get('interaction'))} "
                    f"({_shown(sh.get('interaction'))})",
                    f"- left with both (fresh − both): {_v(sh.get('left'))} ({_shown(sh.get('left'))})",
                ]
                # the return to the paper's world: each arm restores its first-world snapshot (the library's bound)
                pre = ", ".join(
                    f"{name} {_return_text(return_times(_finite(a), first, second))}" for name, a in arms.items()
                )
                home = ", ".join(f"{name} {_home(a)}" for name, a in arms.items())
                lines += [
                    f"- the return to the paper's world, each arm restoring its first-world snapshot (the library's "
                    f"bound): a 10-episode mean at the run's own first-phase level (pre-registered; noisy: a 10-episode "
                    f"mean crosses a 1,000-episode mean by chance, so read it with the next line) {pre}; the warm "
                    f"learner (no library) {_return_text(return_times(_finite(warm), first, second))}",
                    f"- the same return by the study's rule (the 500-episode moving average regains the stage-1 level, "
                    f'the table\'s "recovered, change 2, to the stage-1 level"): {home}; the warm learner {_home(warm)}',
                    "",
                ]
    return lines


def _home(rec: RunRecord) -> str:
    """The study's change-2 recovery to the stage-1 level (fraction recovered, Kaplan–Meier median)."""
    m = record_adaptation(rec)
    if m is None or len(m.changes) < 2 or m.changes[1].recovery_home is None:
        return "-"
    return m.changes[1].recovery_home.text()


def _auc(rec: RunRecord) -> np.ndarray:
    m = record_adaptation(rec)
    if m is None or not m.changes or m.changes[0].metrics is None:
        return np.array([])
    return np.asarray(m.changes[0].metrics.auc, dtype=np.float64)
