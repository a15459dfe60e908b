"""REPRODUCTION.md: one row per claim of the paper, our numbers with 95 % CIs, a verdict, a command.

``macph claims results/scale1 --out REPRODUCTION.md`` rebuilds the file from the committed scale-1
runs. A claim compares two configurations' per-run scores (:mod:`macph.experiments.compare`):

- "A above B": final-window (or stage-window) means, CI of mean(A) − mean(B) (rliable), Welch's p;
- "A steadier than B": the paper's stability σ̄ (Eq. 21, the std over the window of the run-averaged
  curve), CI of σ̄(B) − σ̄(A) from a bootstrap of runs;
- "A converges sooner than B": the paper's converged episode (first window point of the run-averaged
  curve at r̄), CI of conv(B) − conv(A) from a bootstrap of runs.

Non-stationary runs (Tables 4-5) add, each with a bootstrap of runs:

- "A steadier than B": σ̄ of each stage's final window, CI of σ̄(B) − σ̄(A) (the paper claims it for
  stage 3, "after the second change"; every stage is shown);
- "A's performance change rate closer to 0 than B's": the paper's rate ``(r̄_3 − r̄_1)/|r̄_1|·100`` of
  the run-averaged stage means, CI of |rate(B)| − |rate(A)| in percentage points. The paper calls a
  *lower* rate better "recovery towards its original performance levels"; all its rates are positive, so
  lower and closer to 0 agree there; ours need not be positive (docs/readings.md, "Performance change rate");
- "A stabilises sooner after each change": the paper's converged episode of stages 2 and 3 (the first
  ``fine_every`` point of the stage's final window at which the run-averaged curve reaches the window's
  mean, :func:`macph.metrics.stage_metrics`), CI of conv(B) − conv(A).

Figures 4-5 (the sensitivity studies) are read by :mod:`macph.experiments.sensitivity`.

Verdict: *holds* when the CI lies on the paper's side of 0, *does not hold* when it lies on the other
side, *inconclusive at n runs* otherwise (:func:`macph.metrics.intervals.verdict`). A claim whose runs
are missing says so, with the command that makes them.
"""

from __future__ import annotations

from collections.abc import Callable, Sequence
from dataclasses import dataclass
from pathlib import Path

import numpy as np

from macph.experiments import paper
from macph.experiments.compare import record_scores
from macph.experiments.protocols import ALTERNATIVE_READINGS, PRECISION_PRESETS
from macph.experiments.records import RunRecord, load_finished, merge_runs
from macph.experiments.sensitivity import PAPER_POINTS, Grid, assess_point, assess_range, load_grid
from macph.metrics import (
    converged_episode,
    eval_points,
    performance_change_rate,
    stability_std,
    stage_bounds,
)
from macph.metrics.intervals import Interval, compare, interval, verdict
from macph.outdir import claim_output_file
from macph.rundir import atomic_write_bytes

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
    """mean (higher is better), std (lower is better), converged (sooner is better); non-stationary only:
    rate (a performance change rate closer to 0 is better); ``converged`` reads stages 2 onwards."""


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


def _nonstationary_claims(family: str) -> list[Claim]:
    ns = f"{family}-ns"
    where = f"(non-stationary {family})"
    c = [Claim(f"MACPH above {x.upper()} in every stage {where}", ns, "macph", x) for x in ("maddpg", "matd3", "ddpg")]
    c += [
        Claim(f"MACPH steadier than {x.upper()}: lower σ̄ per stage (paper: stage 3) {where}", ns, "macph", x, "std")
        for x in ("maddpg", "matd3")
    ]
    c += [
        Claim(f"MACPH's performance change rate closer to 0 than {x.upper()}'s {where}", ns, "macph", x, "rate")
        for x in ("maddpg", "matd3")
    ]
    c += [
        Claim(f"MACPH stabilises sooner than {x.upper()} after each change point {where}", ns, "macph", x, "converged")
        for x in ("maddpg", "matd3")
    ]
    return c


CLAIMS: tuple[Claim, ...] = (
    *_standard_claims("navigation"),
    Claim(
        "APSN converges in fewer episodes: MAP before MADDPG (navigation)", "navigation", "map", "maddpg", "converged"
    ),
    *_standard_claims("communication"),
    *_nonstationary_claims("navigation"),
    *_nonstationary_claims("communication"),
)
"""The paper's claims checked here (Tables 2-5; Figures 4-5's claims are the sensitivity studies')."""


def _paper_value(scenario: str, preset: str, kind: str) -> list[float | None]:
    if scenario.endswith("-ns"):
        table = paper.nonstationary_table(scenario)
        row = table.row(preset) if table else None
        if kind == "rate":
            return [row.perf_change_rate if row else None]
        if kind == "converged":  # stages 2 onwards (stage 1 has no change to recover from)
            return [s.converged_episode for s in row.stages[1:]] if row else [None] * 2
        return [s.std if kind == "std" else s.mean for s in row.stages] if row else [None] * 3
    standard = paper.standard_table(scenario)
    srow = standard.row(preset) if standard else None
    if srow is None:
        return [None]
    return [{"mean": srow.mean, "std": srow.std, "converged": srow.converged_episode}[kind]]


def _run_dir(root: Path, scenario: str, job: str) -> Path:
    return root / _PROTOCOL[scenario][0] / f"{scenario}-{job}"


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
    if ra.change_points:
        return _assess_stages(claim, ra, rb)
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


def _assess_stages(claim: Claim, ra: RunRecord, rb: RunRecord) -> list[tuple[str, str, str, str, str]]:
    """σ̄ per stage, the performance change rate, or the converged episode of stages 2.. (module docstring)."""
    n = min(ra.runs, rb.runs)
    m = _window(ra)
    cps = list(ra.change_points)
    bounds = stage_bounds(cps, ra.returns.shape[1])
    if claim.kind == "rate":
        xa = np.stack(list(record_scores(ra).values()), axis=1)  # [R, stages] per-run stage-window means
        xb = np.stack(list(record_scores(rb).values()), axis=1)

        def rate(x: np.ndarray) -> float:
            return performance_change_rate(float(x[:, 0].mean()), float(x[:, -1].mean()))

        d = _bootstrap_diff(xa, xb, lambda x: abs(rate(x)))
        return [
            (
                f"stage 1 → {len(bounds)}",
                f"{rate(xa):+.2f}%",
                f"{rate(xb):+.2f}%",
                f"|B| − |A| {d.value:+.2f} pp [{d.low:.2f}, {d.high:.2f}]",
                verdict(d, n),
            )
        ]
    every = ra.eval_every if claim.kind == "std" else ra.fine_every
    if any(x % every for x in (*cps, ra.returns.shape[1], m * ra.eval_every)):
        return [("-", "-", "-", f"change points or window off the {every}-episode grid", "-")]
    ca, cb = eval_points(ra.returns, every), eval_points(rb.returns, every)
    out = []
    if claim.kind == "std":
        for k, (_, stop) in enumerate(bounds):
            j = stop // every

            def sigma(x: np.ndarray, j: int = j) -> float:
                return float(np.std(x[:, j - m : j].mean(axis=0), ddof=1))

            d = _bootstrap_diff(ca, cb, sigma)
            out.append(
                (
                    f"stage {k + 1}",
                    f"{sigma(ca):.2f}",
                    f"{sigma(cb):.2f}",
                    f"{d.value:+.2f} [{d.low:.2f}, {d.high:.2f}]",
                    verdict(d, n),
                )
            )
        return out
    span = m * ra.eval_every // every  # the stage window in fine points
    for k, (start, stop) in enumerate(bounds[1:], start=1):
        j = stop // every

        def conv(x: np.ndarray, j: int = j) -> float:
            return float(converged_episode(x[:, :j], span, every))

        d = _bootstrap_diff(ca, cb, conv)
        out.append(
            (
                f"stage {k + 1} (from episode {start:,})",
                f"{conv(ca):,.0f}",
                f"{conv(cb):,.0f}",
                f"{d.value:+,.0f} [{d.low:,.0f}, {d.high:,.0f}]",
                verdict(d, n),
            )
        )
    return out


def _ci(iv: Interval) -> str:
    return f"[{iv.low:.2f}, {iv.high:.2f}]"


def _fmt_paper(v: float | None, kind: str) -> str:
    if v is None:
        return "-"
    if kind == "rate":
        return f"{v:+.2f}%"
    return f"{v:,.0f}" if kind == "converged" else f"{v:.2f}"


def _claims_table(root: Path) -> list[str]:
    lines = [
        "| claim | score | paper A / B | ours A [95% CI] | ours B [95% CI] | A − B (paper's direction) [95% CI] | verdict | command |",
        "|---|---|---|---|---|---|---|---|",
    ]
    for claim in CLAIMS:
        da, db = _run_dir(root, claim.scenario, claim.a), _run_dir(root, claim.scenario, claim.b)
        pa, pb = _paper_value(claim.scenario, claim.a, claim.kind), _paper_value(claim.scenario, claim.b, claim.kind)
        ra, rb = load_finished(da), load_finished(db)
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


def _pooled_pair(
    roots: Sequence[Path], scenario: str, job_a: str, job_b: str
) -> tuple[list[RunRecord], list[RunRecord]]:
    """The finished, uninterrupted records of ``job_a`` and ``job_b`` under each root that holds both, in
    the roots' order. A root with only one side finished adds to neither, so the two sides always pool the
    same batches (the same base seeds and numbers of runs; ``docs/readings.md``, more runs)."""
    pa: list[RunRecord] = []
    pb: list[RunRecord] = []
    for r in roots:
        ra, rb = load_finished(_run_dir(r, scenario, job_a)), load_finished(_run_dir(r, scenario, job_b))
        if ra is not None and rb is not None:
            pa.append(ra)
            pb.append(rb)
    return pa, pb


def _more_runs_table(root: Path, more: Sequence[Path]) -> list[str]:
    """The mean claims again with the runs of ``more`` (the same protocols trained with other base seeds,
    ``macph reproduce --seed``) pooled with ``root``'s: one row per score of every claim for which some
    folder of ``more`` holds both sides; a folder holding one side only is left out of both."""
    lines = [
        "| claim | score | runs A / B | ours A [95% CI] | ours B [95% CI] | A − B [95% CI] | verdict | base seeds |",
        "|---|---|---|---|---|---|---|---|",
    ]
    rows = 0
    for claim in CLAIMS:
        if claim.kind != "mean":
            continue
        pa, pb = _pooled_pair([root, *more], claim.scenario, claim.a, claim.b)
        if len(pa) < 2:  # _pooled_pair keeps both sides the same length
            continue
        ra, rb = merge_runs(pa), merge_runs(pb)
        seeds = ", ".join(str(x) for x in ra.config["merged_seeds"])
        for i, (score, oa, ob, diff, v) in enumerate(_assess(claim, ra, rb)):
            lines.append(
                f"| {claim.text if i == 0 else ''} | {score} | {ra.runs} / {rb.runs} | {oa} | {ob} | {diff} | {v} | "
                f"{seeds if i == 0 else ''} |"
            )
            rows += 1
    if not rows:
        folders = ", ".join(str(m) for m in more)
        lines.append(f"| no claim has both sides in {folders} yet | - | - | - | - | - | - | - |")
    return lines


def _readings_table(root: Path, v1_root: Path | None) -> list[str]:
    lines = [
        "| scenario | MACPH reading | MACPH [95% CI] | MADDPG [95% CI] | MACPH − MADDPG [95% CI] | Welch p | MACPH above MADDPG | command |",
        "|---|---|---|---|---|---|---|---|",
    ]
    for scenario in ("navigation", "communication"):
        base = _run_dir(root, scenario, "maddpg")
        rb = load_finished(base)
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
            ra = load_finished(path)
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


EQUIVALENCE_MARGIN = 2.0
"""bf16 counts as equivalent to fp32 only if the 95 % CI of bf16 − fp32 lies inside ±this (points) and holds 0."""


def _equivalence_table(root: Path, protocol: str, suffix: str, label: str, base_label: str) -> list[str]:
    """One preset per row: the ``protocol``'s ``navigation-<preset>-<suffix>`` job against Table 2's run of the
    preset, the difference's CI, and whether it is shown equivalent (CI within ±:data:`EQUIVALENCE_MARGIN`)."""
    lines = [
        f"| preset | {label} [95% CI] | {base_label} [95% CI] | {label} − {base_label} [95% CI] | Welch p | "
        f"equivalent (CI within ±{EQUIVALENCE_MARGIN:g}, holds 0) | command |",
        "|---|---|---|---|---|---|---|",
    ]
    for preset in PRECISION_PRESETS:
        job = f"navigation-{preset}-{suffix}"
        path, base = root / protocol / job, _run_dir(root, "navigation", preset)
        ra, rb = load_finished(path), load_finished(base)
        if ra is None or rb is None:
            make = f"macph reproduce {protocol} --only {job} --out {root}"
            lines.append(f"| {preset.upper()} | - | - | - | - | not run yet | `{make}` |")
            continue
        c = compare(record_scores(ra)["final"], record_scores(rb)["final"])
        d = c.difference
        ok = -EQUIVALENCE_MARGIN <= d.low <= 0 <= d.high <= EQUIVALENCE_MARGIN
        lines.append(
            f"| {preset.upper()} | {c.a.value:.2f} {_ci(c.a)} | {c.b.value:.2f} {_ci(c.b)} | {d.value:+.2f} {_ci(d)} | "
            f"{c.p_value:.3g} | {'yes' if ok else 'not shown'} | `macph compare {path} {base}` |"
        )
    return lines


def _precision_table(root: Path) -> list[str]:
    return _equivalence_table(root, "precision-navigation", "bf16", "bf16", "fp32")


def _compile_table(root: Path) -> list[str]:
    return _equivalence_table(root, "compile-navigation", "compiled", "compiled", "eager")


_FIGURES = {"fig4": "Figure 4", "fig5": "Figure 5"}


def _point_label(target: str, value: tuple[float, ...]) -> str:
    if target == "fig4":
        return f"\\|T\\|={value[0]:g}"  # escaped: a bare pipe would split the markdown cell
    return f"σ0={value[0]:g}, σdes={value[1]:g}"


def _mean_ci(scores: np.ndarray) -> str:
    iv = interval(scores)
    return f"{iv.value:.2f} {_ci(iv)}"


def _missing_row(text: str, grid: Grid, root: Path) -> str:
    jobs = ",".join(grid.missing)
    return (
        f"| {text} | - | - | - | - | - | not run yet ({len(grid.missing)} jobs) | - | "
        f"`macph reproduce {grid.target} --only {jobs} --out {root}` |"
    )


def _sensitivity_tables(root: Path) -> list[str]:
    lines = [
        "| claim | paper | ours: best point | the paper's point [95% CI] | best other point [95% CI] "
        "| paper's − best other [95% CI] (Welch p) | verdict | best − second [95% CI] | command |",
        "|---|---|---|---|---|---|---|---|---|",
    ]
    grids: dict[tuple[str, str], Grid] = {}
    for target, figure in _FIGURES.items():
        for scenario in ("navigation", "communication"):
            grid = load_grid(root, target, scenario)
            grids[target, scenario] = grid
            label = _point_label(target, PAPER_POINTS[target])
            text = f"{figure}: {label} gives the highest reward ({scenario})"
            claim = assess_point(grid)
            if claim is None:
                lines.append(_missing_row(text, grid, root))
                continue
            if target == "fig4":
                quoted = paper.FIGURE4_NORMALISED[scenario]
                pap = ", ".join(f"{k}: {v:.2f}" for k, v in quoted.items()) + " (normalised)"
            else:
                q = paper.FIGURE5_QUOTES[scenario]
                pap = f"best {q['best'].value:.2f} at {label}; worst {q['worst'].value:.2f}"
            c, bs = claim.against_other, claim.best_vs_second
            lines.append(
                f"| {text} | {pap} | {_point_label(target, claim.best.value)} ({claim.best.mean:.2f}) | "
                f"{_mean_ci(claim.paper_point.scores)} | {_point_label(target, claim.best_other.value)}: "
                f"{_mean_ci(claim.best_other.scores)} | {c.difference.value:+.2f} {_ci(c.difference)} "
                f"(Welch p {c.p_value:.2g}) | {c.verdict} | {bs.difference.value:+.2f} {_ci(bs.difference)}, "
                f"{bs.verdict.replace('holds', 'exceeds noise')} | `macph report {root / target}` |"
            )
    text = "Figure 5: navigation far more sensitive to σ0 × σdes than communication (range of cell means)"
    nav, com = grids["fig5", "navigation"], grids["fig5", "communication"]
    rc = assess_range(nav, com)
    if rc is None:
        missing = Grid("fig5", "both", (), nav.missing + com.missing)
        lines.append(_missing_row(text, missing, root))
    else:
        lines.append(
            f"| {text} | ranges 26.48 / 2.91 | - | navigation {rc.range_a.value:.2f} {_ci(rc.range_a)} "
            f"(cell s.e. {rc.stderr_a:.2f}) | communication {rc.range_b.value:.2f} {_ci(rc.range_b)} "
            f"(cell s.e. {rc.stderr_b:.2f}) | {rc.difference.value:+.2f} {_ci(rc.difference)} | {rc.verdict} | - "
            f"| `macph report {root / 'fig5'}` |"
        )
    lines += ["", *_grid_means(grids)]
    return lines


def _grid_means(grids: dict[tuple[str, str], Grid]) -> list[str]:
    """Every point's mean and CI, so the claims above can be read against the whole grid."""
    lines = [
        "| figure | scenario | point | runs | final mean (M = 10) [95% CI] | normalised (Figure 4) |",
        "|---|---|---|---|---|---|",
    ]
    for (target, scenario), grid in grids.items():
        points = sorted(grid.points, key=lambda p: p.value)
        if not points:
            continue
        lo, hi = min(p.mean for p in points), max(p.mean for p in points)
        for p in points:
            norm = f"{(p.mean - lo) / (hi - lo):.2f}" if target == "fig4" and hi > lo else "-"
            lines.append(
                f"| {_FIGURES[target]} | {scenario} | {_point_label(target, p.value)} | {len(p.scores)} "
                f"| {_mean_ci(p.scores)} | {norm} |"
            )
    return lines


def render_reproduction(
    root: str | Path, v1_root: str | Path | None = None, more_runs: Sequence[str | Path] = ()
) -> str:
    """The text of REPRODUCTION.md from the scale-1 runs under ``root`` (and the first readings' under
    ``v1_root``; ``more_runs``: folders of the same protocols trained with other base seeds, pooled in a
    section of their own)."""
    root = Path(root)
    v1 = Path(v1_root) if v1_root is not None else None
    more = [Path(m) for m in more_runs]
    more_args = "".join(f" --more-runs {m}" for m in more)
    lines = [
        "# Does MACPH reproduce?",
        "",
        f"Generated by `macph claims {root}"
        + (f" --first-readings {v1}" if v1 else "")
        + more_args
        + " --out REPRODUCTION.md` "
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
    ]
    if more:
        lines += [
            "## The same claims with more runs",
            "",
            "The table above at the paper's 5 runs, pooled with the runs of "
            + ", ".join(f"`{m}`" for m in more)
            + " (the same protocols trained with other base seeds, `macph reproduce --seed`; every run's "
            "streams derive from its base seed and index, so the runs are independent). Only the claims whose "
            "two sides were trained again are listed, and a folder counts only where both sides finished in "
            "it, so the two sides pool the same batches. Each added batch is another look at the same "
            "question: the 95 % CIs are nominal (not corrected for repeated looks), so one that clears 0 "
            "only barely is weak evidence (`docs/readings.md`, more runs).",
            "",
            *_more_runs_table(root, more),
            "",
        ]
    lines += [
        "## MACPH against MADDPG under each reading",
        "",
        "Final-window means. One reading changed at a time from the design's defaults (`docs/readings.md`); "
        "the first readings are the runs reported before the register (`results/scale1-readings-v1/`).",
        "",
        *_readings_table(root, v1),
        "",
        "## The sensitivity studies (Figures 4-5)",
        "",
        "MACPH over the paper's grids, final-window means over the last M = 10 evaluation points (Section 5.1). "
        '"The paper\'s point gives the highest reward" is tested against the best *other* point (strict, not '
        "corrected for the grid's many comparisons); \"best − second\" says whether the grid's best stands out "
        "of run-to-run noise. A range of noisy means is biased upwards (about 3 cell standard errors with 9 cells "
        "and no effect at all), so each range is shown with its cells' standard error. "
        "Definitions: `macph/experiments/sensitivity.py`.",
        "",
        *_sensitivity_tables(root),
        "",
        "## bfloat16 matmuls against float32 (not a claim of the paper)",
        "",
        "`learner.precision=bf16` on Table 2's protocol and seeds, against Table 2's float32 runs; final-window "
        "means (M = 40). Every reproduction stays float32 unless this says equivalent for both presets.",
        "",
        *_precision_table(root),
        "",
        "## The compiled update against eager (not a claim of the paper)",
        "",
        "`learner.compile=true` (the update under `torch.compile`, with the oriented narrow matmuls of "
        "`macph/learner/kernels.py`) on Table 2's protocol and seeds, against Table 2's eager runs (trained "
        "before those kernels existed); final-window means (M = 40). Only float32 rounding differs, so the two "
        "should agree within noise; `docs/speed.md` has the per-update comparison.",
        "",
        *_compile_table(root),
        "",
    ]
    return "\n".join(lines)


MARKER = "<!-- everything below is generated by `macph claims`; edit above this line -->"
"""Text above this line in an existing REPRODUCTION.md (the findings, in words) is kept on regeneration."""


def write_reproduction(
    path: str | Path,
    root: str | Path,
    v1_root: str | Path | None = None,
    more_runs: Sequence[str | Path] = (),
    overwrite: bool = False,
    log: Callable[[str], None] | None = None,
) -> Path:
    """(Re)write ``path``: the hand-written part above :data:`MARKER` kept, the tables below regenerated.

    ``path`` must be new or hold :data:`MARKER` (a file macph claims wrote); another file is refused, or with
    ``overwrite`` moved to a dated sibling first (:func:`macph.outdir.claim_output_file`). Written atomically."""
    path = Path(path)
    claim_output_file(path, "--out", MARKER, overwrite, log=log)
    head = ""
    if path.is_file():
        try:
            text = path.read_text(encoding="utf-8")
        except UnicodeDecodeError as exc:
            raise ValueError(
                f"{path} is not UTF-8 text (byte {exc.start}); its text above the marker cannot be kept"
            ) from None
        if MARKER in text:
            head = text.split(MARKER)[0]
    body = head + MARKER + "\n\n" + render_reproduction(root, v1_root, more_runs)
    atomic_write_bytes(path, body.encode("utf-8"))
    return path
