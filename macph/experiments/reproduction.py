"""REPRODUCTION.md: one row per claim of the paper, our numbers with 95 % CIs, a verdict, a command.

``macph claims results/scale1 --out REPRODUCTION.md`` rebuilds the file from the committed scale-1
runs. A claim compares two configurations' per-run scores (:mod:`macph.experiments.compare`):

- "A above B": final-window (or stage-window) means, CI of mean(A) − mean(B) (rliable), Welch's p;
- "A steadier than B": the paper's stability σ̄ (Eq. 21, the std over the window of the run-averaged
  curve), CI of σ̄(B) − σ̄(A) from a bootstrap of runs;
- "A converges sooner than B": the paper's converged episode (first window point of the run-averaged
  curve at r̄), CI of conv(B) − conv(A) from a bootstrap of runs.

Verdict: *holds* when the CI lies on the paper's side of 0, *does not hold* when it lies on the other
side, *inconclusive at n runs* otherwise (:func:`macph.metrics.intervals.verdict`). A claim whose runs
are missing says so, with the command that makes them.
"""

from __future__ import annotations

from collections.abc import Callable
from dataclasses import dataclass
from pathlib import Path

import numpy as np

from macph.experiments import paper
from macph.experiments.compare import record_scores
from macph.experiments.protocols import ALTERNATIVE_READINGS
from macph.experiments.records import RunRecord, load_record
from macph.metrics import converged_episode, eval_points, stability_std
from macph.metrics.intervals import Interval, compare, verdict

__all__ = ["Claim", "CLAIMS", "MARKER", "render_reproduction", "write_reproduction"]

_PROTOCOL = {
    "navigation": ("table2", "Table 2"),
    "communication": ("table3", "Table 3"),
    "navigation-ns": ("table4", "Table 4"),
    "communication-ns": ("table5", "Table 5"),
}


@dataclass(frozen=True)
class Claim:
    """One claim of the paper: ``a`` is better than ``b`` by ``kind`` on ``scenario``."""

    text: str
    scenario: str
    a: str
    """Preset (or readings job) of the configuration the paper says is better."""
    b: str
    kind: str = "mean"
    """mean (higher is better), std (lower is better), converged (sooner is better)."""


def _standard_claims(scenario: str) -> list[Claim]:
    c = [Claim(f"MACPH above MADDPG ({scenario})", scenario, "macph", "maddpg")]
    c += [Claim(f"{x.upper()} above MADDPG ({scenario})", scenario, x, "maddpg") for x in ("mac", "map", "mah")]
    c += [
        Claim(f"Huber the strongest single component: MAH above {x.upper()} ({scenario})", scenario, "mah", x)
        for x in ("mac", "map")
    ]
    c += [
        Claim(f"MACPH above its best ablation, MAH ({scenario})", scenario, "macph", "mah"),
        Claim(f"MACPH the steadiest: lower σ̄ than MADDPG ({scenario})", scenario, "macph", "maddpg", "std"),
    ]
    return c


CLAIMS: tuple[Claim, ...] = (
    *_standard_claims("navigation"),
    Claim(
        "APSN converges in fewer episodes: MAP before MADDPG (navigation)", "navigation", "map", "maddpg", "converged"
    ),
    *_standard_claims("communication"),
    Claim("MACPH above MADDPG in every stage (non-stationary navigation)", "navigation-ns", "macph", "maddpg"),
    Claim("MACPH above MATD3 in every stage (non-stationary navigation)", "navigation-ns", "macph", "matd3"),
    Claim("MACPH above MADDPG in every stage (non-stationary communication)", "communication-ns", "macph", "maddpg"),
    Claim("MACPH above MATD3 in every stage (non-stationary communication)", "communication-ns", "macph", "matd3"),
)
"""The paper's claims checked here (Tables 2-5; Figures 4-5's claims are the sensitivity studies')."""


def _paper_value(scenario: str, preset: str, kind: str) -> list[float | None]:
    if scenario.endswith("-ns"):
        row = paper.nonstationary_table(scenario).row(preset)
        return [s.mean for s in row.stages] if row else [None] * 3
    row = paper.standard_table(scenario).row(preset)
    if row is None:
        return [None]
    return [{"mean": row.mean, "std": row.std, "converged": row.converged_episode}[kind]]


def _run_dir(root: Path, scenario: str, job: str) -> Path:
    return root / _PROTOCOL[scenario][0] / f"{scenario}-{job}"


def _load(path: Path) -> RunRecord | None:
    try:
        rec = load_record(path)
    except ValueError:
        return None
    return rec if rec.episodes_done >= int(rec.config["episodes"]) else None


def _bootstrap_diff(
    a: np.ndarray, b: np.ndarray, stat: Callable[[np.ndarray], float], reps: int = 2000, seed: int = 0
) -> Interval:
    """stat(b) − stat(a) over runs' curves ``[runs, points]``, CI from resampling each group's runs."""
    rng = np.random.default_rng(seed)
    point = stat(b) - stat(a)
    draws = [stat(b[rng.integers(0, len(b), len(b))]) - stat(a[rng.integers(0, len(a), len(a))]) for _ in range(reps)]
    lo, hi = np.percentile(draws, [2.5, 97.5])
    return Interval(float(point), float(lo), float(hi))


def _window(rec: RunRecord) -> int:
    return paper.WINDOWS[paper.base_scenario(rec.scenario)]


def _assess(claim: Claim, ra: RunRecord, rb: RunRecord) -> list[tuple[str, str, str, str, str]]:
    """(score, ours A, ours B, difference [CI], verdict) per score of the claim."""
    n = min(ra.runs, rb.runs)
    if claim.kind == "mean":
        sa, sb = record_scores(ra), record_scores(rb)
        out = []
        for k in sa:
            c = compare(sa[k], sb[k])
            out.append(
                (
                    k,
                    f"{c.a.value:.2f} {_ci(c.a)}",
                    f"{c.b.value:.2f} {_ci(c.b)}",
                    f"{c.difference.value:+.2f} {_ci(c.difference)} (Welch p {c.p_value:.2g})",
                    c.verdict,
                )
            )
        return out
    m = _window(ra)
    ca, cb = eval_points(ra.returns, ra.eval_every), eval_points(rb.returns, rb.eval_every)
    if claim.kind == "std":
        stat = lambda x: stability_std(x, m)  # noqa: E731
        unit = "{:.2f}"
    else:
        stat = lambda x: float(converged_episode(x, m, ra.eval_every))  # noqa: E731
        unit = "{:,.0f}"
    d = _bootstrap_diff(ca, cb, stat)
    fmt = lambda v: unit.format(v)  # noqa: E731
    dfmt = "{:+,.0f} [{:,.0f}, {:,.0f}]" if claim.kind == "converged" else "{:+.2f} [{:.2f}, {:.2f}]"
    return [("final", fmt(stat(ca)), fmt(stat(cb)), dfmt.format(d.value, d.low, d.high), verdict(d, n))]


def _ci(iv: Interval) -> str:
    return f"[{iv.low:.2f}, {iv.high:.2f}]"


def _fmt_paper(v: float | None, kind: str) -> str:
    if v is None:
        return "-"
    return f"{v:,.0f}" if kind == "converged" else f"{v:.2f}"


def _claims_table(root: Path) -> list[str]:
    lines = [
        "| claim | score | paper A / B | ours A [95% CI] | ours B [95% CI] | A − B (paper's direction) [95% CI] | verdict | command |",
        "|---|---|---|---|---|---|---|---|",
    ]
    for claim in CLAIMS:
        da, db = _run_dir(root, claim.scenario, claim.a), _run_dir(root, claim.scenario, claim.b)
        pa, pb = _paper_value(claim.scenario, claim.a, claim.kind), _paper_value(claim.scenario, claim.b, claim.kind)
        ra, rb = _load(da), _load(db)
        cmd = f"`macph compare {da} {db}`" if claim.kind == "mean" else f"`macph claims {root}`"
        if ra is None or rb is None:
            target = _PROTOCOL[claim.scenario][0]
            missing = [j for j, r in ((claim.a, ra), (claim.b, rb)) if r is None]
            lines.append(
                f"| {claim.text} | - | {'; '.join(f'{_fmt_paper(x, claim.kind)} / {_fmt_paper(y, claim.kind)}' for x, y in zip(pa, pb))} "
                f"| - | - | - | not run yet under the design's readings | "
                f"`macph reproduce {target} --only {','.join(missing)} --out {root}` |"
            )
            continue
        for i, (score, oa, ob, diff, v) in enumerate(_assess(claim, ra, rb)):
            p = f"{_fmt_paper(pa[i], claim.kind)} / {_fmt_paper(pb[i], claim.kind)}" if i < len(pa) else "-"
            lines.append(
                f"| {claim.text if i == 0 else ''} | {score} | {p} | {oa} | {ob} | {diff} | {v} | "
                f"{cmd if i == 0 else ''} |"
            )
    return lines


def _readings_table(root: Path, v1_root: Path | None) -> list[str]:
    lines = [
        "| scenario | MACPH reading | MACPH [95% CI] | MADDPG [95% CI] | MACPH − MADDPG [95% CI] | Welch p | MACPH above MADDPG | command |",
        "|---|---|---|---|---|---|---|---|",
    ]
    for scenario in ("navigation", "communication"):
        base = _run_dir(root, scenario, "maddpg")
        rb = _load(base)
        table = _PROTOCOL[scenario][0]
        configs: list[tuple[str, Path, str]] = [
            (
                "the design's (recent_weight=joint, apsn.sample=true)",
                _run_dir(root, scenario, "macph"),
                f"macph reproduce {table} --only macph --out {root}",
            )
        ]
        if v1_root is not None:
            configs.append(
                (
                    "first readings (recent_weight=one, apsn.sample=false)",
                    _run_dir(v1_root, scenario, "macph"),
                    "(trained before docs/readings.md; kept as a record)",
                )
            )
        for name, over in ALTERNATIVE_READINGS.items():
            label = ", ".join(f"{k.removeprefix('learner.')}={v}" for k, v in over.items())
            job = f"{scenario}-macph-{name}"
            configs.append(
                (
                    label,
                    root / f"readings-{scenario}" / job,
                    f"macph reproduce readings-{scenario} --only {job} --out {root}",
                )
            )
        for label, path, make in configs:
            ra = _load(path)
            if ra is None or rb is None:
                lines.append(f"| {scenario} | {label} | - | - | - | - | not run yet | `{make}` |")
                continue
            c = compare(record_scores(ra)["final"], record_scores(rb)["final"])
            lines.append(
                f"| {scenario} | {label} | {c.a.value:.2f} {_ci(c.a)} | {c.b.value:.2f} {_ci(c.b)} | "
                f"{c.difference.value:+.2f} {_ci(c.difference)} | {c.p_value:.3g} | {c.verdict} | "
                f"`macph compare {path} {base}` |"
            )
    return lines


def render_reproduction(root: str | Path, v1_root: str | Path | None = None) -> str:
    """The text of REPRODUCTION.md from the scale-1 runs under ``root`` (and the first readings' under ``v1_root``)."""
    root = Path(root)
    v1 = Path(v1_root) if v1_root is not None else None
    lines = [
        "# Does MACPH reproduce?",
        "",
        f"Generated by `macph claims {root}" + (f" --first-readings {v1}" if v1 else "") + " --out REPRODUCTION.md` "
        "from the committed runs at the paper's scale (5 runs per configuration, the paper's episodes, "
        "windows M = 40 navigation / 20 communication). Rewards are team episode returns (higher is better).",
        "",
        "A claim *holds* when the 95 % CI of the difference (stratified bootstrap over runs, rliable) lies on "
        "the paper's side of 0, *does not hold* when it lies on the other side, and is *inconclusive at 5 "
        "runs* otherwise. For σ̄ and converged episodes the difference is B − A (lower σ̄, earlier convergence "
        "is better) and its CI comes from resampling runs. Readings: `docs/readings.md`.",
        "",
        "## The paper's claims",
        "",
        *_claims_table(root),
        "",
        "## MACPH against MADDPG under each reading",
        "",
        "Final-window means. One reading changed at a time from the design's defaults (`docs/readings.md`); "
        "the first readings are the runs reported before the register (`results/scale1-readings-v1/`).",
        "",
        *_readings_table(root, v1),
        "",
    ]
    return "\n".join(lines)


MARKER = "<!-- everything below is generated by `macph claims`; edit above this line -->"
"""Text above this line in an existing REPRODUCTION.md (the findings, in words) is kept on regeneration."""


def write_reproduction(path: str | Path, root: str | Path, v1_root: str | Path | None = None) -> Path:
    """(Re)write ``path``: the hand-written part above :data:`MARKER` kept, the tables below regenerated."""
    path = Path(path)
    head = ""
    if path.is_file():
        text = path.read_text(encoding="utf-8")
        if MARKER in text:
            head = text.split(MARKER)[0]
    path.write_text(head + MARKER + "\n\n" + render_reproduction(root, v1_root), encoding="utf-8")
    return path
