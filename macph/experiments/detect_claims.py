"""ADAPTATION.md's "Adapting without being told": the detect-and-respond learner against the fresh learner, MACPH
and the same responses told the change point (docs/readings.md, "The detect-and-respond study").

Reads the ``detect-<scenario>`` protocols' jobs (two arms per job, split back with
:func:`~macph.experiments.records.split_per_run`), the study's MACPH and fresh learner, and the oracle 2×2's arms.
Per arm: false alarms (responses before the first change; any in the stationary control) and each change's
detection delay from ``meta.json``'s ``adapt_events`` (an alarm after episode e responds at e + 1; the delay is
e + 1 − the change point), the level over the changed phase's last 10 % against the fresh learner's, the
post-change AUC against MACPH's, and the return to the paper's world by the study's rule.
"""

from __future__ import annotations

from pathlib import Path

import numpy as np

from macph.experiments.oracle_claims import _auc, _finite, _home, _level, _shown, _v, bootstrap
from macph.experiments.protocols import DETECT_PRESETS, FRESH, PROTOCOLS, STUDY_KINDS, detect_job
from macph.experiments.records import RunRecord, load_finished, split_per_run
from macph.metrics.adaptation import terminal_window

__all__ = ["detect_section", "responses_per_run"]

ARMS = {"none": "empty", "all": "both"}
"""A detect job's arm by its adapt.reset."""


def responses_per_run(rec: RunRecord) -> list[list[int]]:
    """Per run of ``rec`` (its rows, ``run_indices`` where split), the episodes at which it responded."""
    rows = rec.get("run_indices") or list(range(rec.runs))
    events = rec.meta.get("adapt_events") or []
    return [[int(e["episode"]) for e in events if r in e.get("runs", [])] for r in rows]


def _delays(resp: list[list[int]], cps: list[int]) -> tuple[int, list[list[int | None]]]:
    false = sum(1 for rs in resp for e in rs if not cps or e < cps[0])
    out = []
    for k, c in enumerate(cps):
        end = cps[k + 1] if k + 1 < len(cps) else 10**12
        out.append([next((e - c for e in rs if c <= e < end), None) for rs in resp])
    return false, out


def _delay_text(d: list[int | None]) -> str:
    hit = [x for x in d if x is not None]
    if not hit:
        return f"0/{len(d)} detected"
    return f"{len(hit)}/{len(d)} detected, median {np.median(hit):.0f} episodes (max {max(hit)})"


def detect_section(root: str | Path) -> list[str]:
    """The Markdown lines of the detect-and-respond section for the runs under ``root``."""
    root = Path(root)
    lines = [
        "## Adapting without being told: the detector and two responses",
        "",
        "MACPH with `adapt.trigger=detector` (a one-sided Page–Hinkley test on each run's own team return, threshold "
        '9σ calibrated on the 50 stationary runs of Tables 2-3; docs/readings.md, "The change detector" and "The '
        "detect-and-respond study\", pre-registered before the first run). Two responses to a run's own alarm, 5 runs "
        "each in one job: *empty* (replay emptied, networks kept) and *both* (replay emptied, networks, Adam and σ "
        "anew, warm-up restarted). Nobody tells the learner a change point. Delay: episodes from the change to the "
        "response. Level: the mean of the changed phase's last 10 %, against the fresh learner (MADDPG from scratch "
        "in the changed world); AUC after the first change against MACPH's. The fork that would pick between the two "
        "responses is not built, and the detector cannot tell a returning world, so the return to the paper's world is "
        "relearnt.",
        "",
    ]
    for scenario, kinds in STUDY_KINDS.items():
        proto = PROTOCOLS[f"detect-{scenario}"]
        suite = PROTOCOLS[f"suite-{scenario}"]
        for preset, kind in ((p, k) for p in DETECT_PRESETS for k in (*kinds, None)):
            job = detect_job(scenario, kind, preset)
            cmd = f"macph reproduce {proto.name} --only {job.name} --out {root} --runs 5 --seed 0"
            where = "the stationary control" if kind is None else f"`{kind}`"
            lines += [f"### {scenario}, {where}, {preset.upper()} + detector", ""]
            rec = load_finished(root / proto.name / job.name)
            if rec is None:
                lines += [f"not run yet: `{cmd}`", ""]
                continue
            arms = {ARMS.get(str(p.get("adapt.reset")), "?"): p for p in split_per_run(rec)}
            cps = list(rec.change_points)
            lines += [f"`{cmd}`", ""]
            if kind is None:
                for name, a in arms.items():
                    false, _ = _delays(responses_per_run(a), [])
                    lines.append(f"- {name}: {false} alarm(s) in {a.runs} runs × {a.returns.shape[1]:,} episodes")
                lines.append("")
                continue
            macph = load_finished(root / suite.name / f"{scenario}-{kind}-macph")
            fresh = load_finished(root / suite.name / f"{scenario}-{kind}-{FRESH}")
            first, second = cps
            length = second - first
            f_level = (
                None if fresh is None else _finite(fresh)[:, length - terminal_window(length) : length].mean(axis=1)
            )
            m_auc = None if macph is None else _auc(macph)
            lines += [
                "| arm | false alarms | change 1 | change 2 | level after the changed phase | − fresh's [95% CI] "
                "| AUC, change 1 | − MACPH's [95% CI] | back to the stage-1 level (study's rule) |",
                "|---|---|---|---|---|---|---|---|---|",
            ]
            for name, a in arms.items():
                false, d = _delays(responses_per_run(a), cps)
                lvl, auc = _level(a, second, length), _auc(a)
                vs_f = None if f_level is None else bootstrap([lvl, f_level], lambda x, y: x - y)
                vs_m = None if m_auc is None else bootstrap([auc, m_auc], lambda x, y: x - y)
                lines.append(
                    f"| {name} | {false} | {_delay_text(d[0])} | {_delay_text(d[1])} | "
                    f"{_v(bootstrap([lvl], lambda x: x))} | {_v(vs_f)} ({_shown(vs_f)}) | "
                    f"{_v(bootstrap([auc], lambda x: x), 2)} | {_v(vs_m, 2)} ({_shown(vs_m)}) | {_home(a)} |"
                )
            lines.append("")
    return lines
