"""Run records -> the paper's tables and figures as Markdown and PNG, with the paper's own numbers beside ours.

The data of every table and figure (groups of records, their rows and grids, the grouping and window rules)
is built by :mod:`macph.experiments.tables`; this module only renders it (:func:`render_markdown`) and writes
the report folder (:func:`write_report`). The adaptation metrics of non-stationary runs come from
:mod:`macph.experiments.adaptation`. Names of :mod:`macph.experiments.tables` are re-exported here, where
they were defined before the split.
"""

from __future__ import annotations

import os
import re
from collections.abc import Iterable, Sequence
from pathlib import Path

import numpy as np

from macph.experiments import paper, plots
from macph.experiments.records import load_record, split_per_run
from macph.experiments.tables import (
    READING_KEYS,
    RECENT_KEY,
    SHARED_KEY,
    SIGMA0_KEY,
    SIGMA_DES_KEY,
    SWEEP_KEYS,
    WORLD_KEYS,
    Figure4Data,
    Figure5Data,
    Group,
    NonStationaryRow,
    Recovery,
    StandardRow,
    TeamRow,
    _order,
    _role,
    _row_label,
    _scenarios,
    figure4_data,
    figure5_data,
    group_records,
    nonstationary_rows,
    normalise,
    record_readings,
    standard_rows,
    team_rows,
    trained_as,
    world_label,
)
from macph.metrics.intervals import Interval
from macph.rundir import atomic_write_bytes

__all__ = [
    "SWEEP_KEYS",
    "RECENT_KEY",
    "SIGMA0_KEY",
    "SIGMA_DES_KEY",
    "READING_KEYS",
    "WORLD_KEYS",
    "SHARED_KEY",
    "Group",
    "StandardRow",
    "TeamRow",
    "Recovery",
    "NonStationaryRow",
    "Figure4Data",
    "Figure5Data",
    "group_records",
    "normalise",
    "standard_rows",
    "nonstationary_rows",
    "team_rows",
    "figure4_data",
    "figure5_data",
    "record_readings",
    "trained_as",
    "world_label",
    "render_markdown",
    "write_report",
]


# ------------------------------------------------------------------------------------ markdown


def _f(x: float | None, nd: int = 2) -> str:
    return "-" if x is None else f"{x:.{nd}f}"


def _ep(x: int | None) -> str:
    return "-" if x is None else f"{x:,}"


def _pct(x: float | None) -> str:
    return "-" if x is None else f"{x:+.2f}%"


def _table(header: Sequence[str], rows: Sequence[Sequence[str]]) -> list[str]:
    def line(cells: Sequence[str]) -> str:
        # "|T|" inside a cell would split it: escape the pipes.
        return "| " + " | ".join(c.replace("|", "\\|") for c in cells) + " |"

    return [line(header), "|" + "|".join("---" for _ in header) + "|", *(line(r) for r in rows)]


_CI_NOTE = (
    "95% CI: of the mean over runs of each run's window mean (rliable stratified bootstrap, 2,000 "
    "resamples), not the standard deviation. Standard deviation: the paper's stability σ̄ (Eq. 21) over "
    "the window's points of the run-averaged curve. Greedy: 10 noise-free episodes per evaluation point "
    "(clean actor, soft actions), averaged over the window's points and the runs; - where not logged."
)


_REF_POLICIES = ("scripted", "oracle", "random", "noop")


def _references(scenario: str, phase: int) -> dict[str, dict]:
    """Reference policies' measured returns (results/references, macph.envs.reference) for one scenario
    and phase under the mpe convention with the paper's agent counts; {} when not measured."""
    from macph.envs.reference import load_references

    try:
        refs = load_references()
    except (OSError, ValueError, KeyError):
        return {}
    return {p: refs[(scenario, phase, p, "mpe")] for p in _REF_POLICIES if (scenario, phase, p, "mpe") in refs}


def _normalised(mean: float | None, refs: dict[str, dict]) -> str:
    """(mean − random) / (scripted − random): 0 = the random policy, 1 = the scripted reference."""
    if mean is None or "scripted" not in refs or "random" not in refs:
        return "-"
    lo, hi = refs["random"]["mean"], refs["scripted"]["mean"]
    return f"{(mean - lo) / (hi - lo):.2f}"


def _reference_lines(scenario: str, phases: Sequence[int]) -> list[str]:
    rows = []
    for ph in phases:
        refs = _references(scenario, ph)
        for name, r in refs.items():
            rows.append(
                [
                    f"{name} (reference)",
                    "-" if len(phases) == 1 else ("no obstacles" if ph == 0 else "obstacles"),
                    _f(r["mean"]),
                    f"[{r['ci_low']:.2f}, {r['ci_high']:.2f}]",
                    str(r["episodes"]),
                    _normalised(r["mean"], refs),
                ]
            )
    if not rows:
        from macph.envs.reference import REFERENCES_FILE, references_path

        if not references_path().is_file():  # say so rather than drop the rows silently
            return [
                "",
                f"Reference policies: not shown, `{REFERENCES_FILE}` was not found (next to the package or in the working directory).",
            ]
        return []
    return [
        "",
        "Reference policies (not learners; `docs/references.md`), 95% CI over episodes:",
        "",
        *_table(["Policy", "Phase", "Average Reward", "95% CI", "Episodes", "Normalised"], rows),
        "",
        "Normalised = (reward − random) / (scripted − random) of the same scenario and phase.",
    ]


def _iv(iv: Interval | None) -> str:
    return "-" if iv is None else f"[{iv.low:.2f}, {iv.high:.2f}]"


def _standard_section(scenario: str, rows: Sequence[StandardRow]) -> list[str]:
    table = paper.standard_table(scenario)
    title = f"{table.name} — {scenario}" if table else scenario
    ms = sorted({r.window for r in rows})
    lines = [
        f"## {title} (standard)",
        "",
        f"Final window M = {', '.join(map(str, ms))} evaluation points; ours = mean over the runs listed.",
        "",
    ]
    body = []
    refs = _references(scenario, 0)
    for r in rows:
        p = r.paper
        body.append(
            [
                r.label,
                _f(r.mean),
                _iv(r.ci),
                _normalised(r.mean, refs),
                _f(r.std),
                _ep(r.converged_episode),
                _f(r.greedy),
                _f(p.mean if p else None),
                _f(p.std if p else None),
                _ep(p.converged_episode if p else None),
                str(r.runs),
                r.note,
            ]
        )
    lines += _table(
        [
            "Algorithm",
            "Average Reward",
            "95% CI",
            "Normalised",
            "Standard Deviation",
            "Converged Episodes",
            "Greedy",
            "Average Reward (paper)",
            "Standard Deviation (paper)",
            "Converged Episodes (paper)",
            "Runs",
            "Note",
        ],
        body,
    )
    lines += ["", _CI_NOTE]
    lines += _reference_lines(scenario, [0])
    return lines + [""]


def _nonstationary_section(scenario: str, rows: Sequence[NonStationaryRow]) -> list[str]:
    table = paper.nonstationary_table(scenario)
    title = f"{table.name} — {scenario}" if table else scenario
    lines = [
        f"## {title} (non-stationary)",
        "",
        "Stage windows = the last M·eval_every episodes of each stage; converged episodes read on the "
        "fine curve; Perf. Change Rate = (r̄_last − r̄_first)/|r̄_first|·100.",
        "",
    ]
    body = []
    for r in rows:
        if not r.stages:
            # Nothing of ours to show yet; keep the paper's rows so the comparison target is visible.
            pst = r.paper.stages if r.paper else ()
            if not pst:
                body.append([r.label, "-", "-", "-", "-", "-", "-", "-", "-", "-", "-", "-", "-", str(r.runs), r.note])
            for i, ps in enumerate(pst):
                body.append(
                    [
                        r.label if i == 0 else "",
                        _ep(ps.change_point),
                        "-",
                        "-",
                        "-",
                        "-",
                        "-",
                        "-",
                        "-" if i == 0 else "",
                        _f(ps.mean),
                        _f(ps.std),
                        _ep(ps.converged_episode),
                        _pct(r.paper.perf_change_rate) if i == 0 and r.paper else "",
                        str(r.runs) if i == 0 else "",
                        r.note if i == 0 else "",
                    ]
                )
            continue
        for i, s in enumerate(r.stages):
            pstage = r.paper.stages[i] if r.paper and i < len(r.paper.stages) else None
            body.append(
                [
                    r.label if i == 0 else "",
                    _ep(s.start),
                    _f(s.mean),
                    _iv(r.stage_cis[i] if i < len(r.stage_cis) else None),
                    _normalised(s.mean, _references(scenario, i % 2)),
                    _f(s.std),
                    _ep(s.converged_episode),
                    _f(r.stage_greedy[i] if i < len(r.stage_greedy) else None),
                    _pct(r.perf_change_rate) if i == 0 else "",
                    _f(pstage.mean if pstage else None),
                    _f(pstage.std if pstage else None),
                    _ep(pstage.converged_episode if pstage else None),
                    (_pct(r.paper.perf_change_rate) if r.paper else "-") if i == 0 else "",
                    str(r.runs) if i == 0 else "",
                    r.note if i == 0 else "",
                ]
            )
    lines += _table(
        [
            "Algorithm",
            "Change Point",
            "Average Reward",
            "95% CI",
            "Normalised",
            "Standard Dev.",
            "Converged Episodes",
            "Greedy",
            "Perf. Change Rate",
            "Average Reward (paper)",
            "Standard Dev. (paper)",
            "Converged Episodes (paper)",
            "Perf. Change Rate (paper)",
            "Runs",
            "Note",
        ],
        body,
    )
    lines += ["", _CI_NOTE, "Stages 1 and 3 are normalised by the references without obstacles, stage 2 with them."]
    lines += _reference_lines(scenario, [0, 1])
    rec_rows: list[list[str]] = []
    fractions: list[float] = []
    for r in rows:
        for rc in r.recoveries:
            if rc.fraction not in fractions:
                fractions.append(rc.fraction)
    for r in rows:
        keyed: dict[tuple[int, int], dict[float, int | None]] = {}
        for rc in r.recoveries:
            keyed.setdefault((rc.change_point, rc.reference_stage), {})[rc.fraction] = rc.episodes
        for (cp, ref), by_f in keyed.items():
            level = next(x.reference_level for x in r.recoveries if (x.change_point, x.reference_stage) == (cp, ref))
            rec_rows.append(
                [r.label, _ep(cp), f"stage {ref + 1}", _f(level)]
                + [("not recovered" if by_f.get(f) is None else _ep(by_f[f])) for f in fractions]
            )
    if rec_rows:
        lines += [
            "",
            "Recovery after each change point: episodes until the run-averaged fine curve first "
            "regains the reference stage's final-window mean (target = ref − (1 − fraction)·|ref|), "
            "searched up to the next change point.",
            "",
        ]
        lines += _table(
            ["Algorithm", "Change Point", "Reference", "Reference Level"] + [f"Recovery ({f:.0%})" for f in fractions],
            rec_rows,
        )
    return lines + [""]


def _figure4_section(data: dict[str, Figure4Data], image: str | None) -> list[str]:
    lines = ["## Figure 4 — transition buffer size |T| (normalised final reward)", ""]
    for sc, d in data.items():
        quoted = paper.FIGURE4_NORMALISED.get(paper.base_scenario(sc), {})
        lines += [f"**{sc}** ({d.preset.upper()})", ""]
        cis = d.cis or (None,) * len(d.sizes)
        refs = _references(sc, 0)
        lines += _table(
            ["|T|", "Final Reward", "95% CI", "Normalised", "Normalised (paper)", "Normalised (references)"],
            [
                [str(s), _f(m), _iv(ci), _f(n), _f(quoted.get(s)), _normalised(m, refs)]
                for s, m, n, ci in zip(d.sizes, d.means, d.normalised, cis)
            ],
        )
        lines += [
            "",
            "Normalised: min-max over the grid's points, as the paper's Figure 4 (0 = worst size, 1 = best). "
            "Normalised (references): (reward − random) / (scripted − random).",
        ]
        lines += _reference_lines(sc, [0])
        lines.append("")
    if image:
        lines += [f"![Figure 4]({image})", ""]
    return lines


def _cell(v: float, ci: Interval | None) -> str:
    if np.isnan(v):
        return "-"
    return f"{v:.2f}" if ci is None else f"{v:.2f} [{ci.low:.2f}, {ci.high:.2f}]"


def _figure5_section(data: dict[str, Figure5Data], image: str | None) -> list[str]:
    lines = ["## Figure 5 — APSN σ_0 × σ_des (final reward)", ""]
    for sc, d in data.items():
        lines += [f"**{sc}** ({d.preset.upper()}), rows σ_0, columns σ_des", ""]
        lines += _table(
            ["σ_0 \\ σ_des", *[f"{v:g}" for v in d.sigma_des]],
            [
                [f"{a:g}", *[_cell(v, d.cis.get((i, j))) for j, v in enumerate(d.grid[i])]]
                for i, a in enumerate(d.sigma0)
            ],
        )
        lines += ["", "Cells: final-window mean (M = 10) [95% CI of the mean over runs]."]
        q = paper.FIGURE5_QUOTES.get(paper.base_scenario(sc))
        if q:
            b, w = q["best"], q["worst"]
            lines += [
                "",
                f"Paper: best {b.value:.2f} at σ_0 {b.sigma0:g} / σ_des {b.sigma_des:g}; "
                f"worst {w.value:.2f} at σ_0 {w.sigma0:g} / σ_des {w.sigma_des:g}.",
            ]
        lines += _reference_lines(sc, [0])
        lines.append("")
    if image:
        lines += [f"![Figure 5]({image})", ""]
    return lines


def _team_section(scenario: str, rows: Sequence[TeamRow]) -> list[str]:
    if not rows:
        return []
    lines = [
        f"### Teams — {scenario}",
        "",
        "Per team (agents named `<team>_<i>`): the final-window mean of the team's return (the mean over its "
        "agents of each agent's episode return; the last M evaluation points, counted from the last change "
        "point where there is one), with its 95% CI over runs (rliable bootstrap).",
        "",
    ]
    body = [
        [
            r.label,
            r.team,
            ", ".join(r.agents),
            _f(r.mean),
            _iv(r.ci),
            str(r.window),
            _ep(r.start),
            str(r.runs),
            r.note,
        ]
        for r in rows
    ]
    lines += _table(
        ["Algorithm", "Team", "Agents", "Average Reward", "95% CI", "M", "From Episode", "Runs", "Note"], body
    )
    return lines + [""]


def _slug(text: str) -> str:
    """A file-name part for ``text``: its letters, digits, ``.`` and ``-``, the rest as ``_``; a long one is cut
    and keeps a short hash of the whole, so that different long labels stay different."""
    import hashlib

    slug = re.sub(r"[^A-Za-z0-9._-]+", "_", text).strip("_") or "x"
    if len(slug) <= 80:
        return slug
    return f"{slug[:64]}_{hashlib.sha256(text.encode()).hexdigest()[:10]}"


def _adaptation_section(groups: Sequence[Group]) -> list[str]:
    """Per group and change point: the adaptation metrics of :mod:`macph.experiments.adaptation`."""
    from macph.experiments.adaptation import record_adaptation

    def vci(iv: Interval | None) -> str:
        return "-" if iv is None else f"{iv.value:.2f} {_iv(iv)}"

    body, sizes = [], set()
    for g in groups:
        got = record_adaptation(g.records[0], g.returns) if g.change_points else None
        if got is None:
            continue
        for i, ch in enumerate(got.changes):
            sizes.add((ch.window, ch.ma_window))
            refs = "-" if ch.ref is None else f"{ch.ref:.2f} / {ch.rand:.2f}"
            drop = vci(ch.drop) + (f" ({ch.drop_runs} runs)" if ch.drop is not None and ch.drop_runs < g.runs else "")
            body.append(
                [
                    g.algorithm if i == 0 else "",
                    _ep(ch.change),
                    ch.into,
                    refs,
                    vci(ch.pre_level),
                    vci(ch.auc),
                    f"{vci(ch.recovery.time)} ({ch.recovery.recovered}/{ch.recovery.runs})",
                    "-"
                    if ch.recovery_home is None
                    else f"{vci(ch.recovery_home.time)} ({ch.recovery_home.recovered}/{ch.recovery_home.runs})",
                    drop,
                    vci(got.regret) if i == 0 else "",
                    str(g.runs) if i == 0 else "",
                ]
            )
    if not body:
        return []
    W = ", ".join(f"{a:,}" for a in sorted({a for a, _ in sizes}))
    w = ", ".join(f"{b:,}" for b in sorted({b for _, b in sizes}))
    return [
        '### Adaptation after each change (docs/readings.md, "The change suite")',
        "",
        f"AUC: the mean over the W = {W} episodes after the change of (R − R_rand) / (R_ref − R_rand) with the new "
        "world's scripted and random levels (1 = the reference, 0 = random). Recovery: episodes until the "
        f"moving average (w = {w}) of the new phase regains the pre-change level (the mean of the last 10 % of the "
        "previous phase), censored at the phase length + 1; (recovered/runs). Recovery to this world's earlier "
        "level: the same, to the last 10 % of the last earlier phase in the same world (L2Metrics' own reference; "
        "a return to the paper's world). Drop: (pre − min of that moving "
        "average over W) / (pre − R_rand). Regret: dynamic regret, the mean over the run of "
        "(R_ref − R) / (R_ref − R_rand) per phase (0 = the reference throughout, 1 = random). 95 % CIs over runs.",
        "",
        *_table(
            [
                "Algorithm",
                "Change",
                "Into",
                "R_ref / R_rand",
                "Pre-change level",
                "AUC",
                "Recovery (recovered/runs)",
                "Recovery to this world's earlier level",
                "Drop",
                "Regret",
                "Runs",
            ],
            body,
        ),
        "",
    ]


def render_markdown(
    groups: Sequence[Group],
    images: dict[str, str] | None = None,
    fractions: Sequence[float] = (1.0, 0.9),
    title: str | None = None,
) -> str:
    """The whole report as Markdown. ``images`` maps section keys (``curves:<scenario>``,
    ``zoom:<scenario>``, ``figure4``, ``figure5``) to relative image paths to link."""
    images = images or {}
    lines = [
        f"# {title}" if title else "# macph report",
        "",
        "Ours beside the paper's numbers (columns marked “paper”); rewards are team episode returns.",
        "",
    ]
    for sc in _scenarios(groups):
        if any(g.change_points for g in groups if g.scenario == sc and _role(g) == "table"):
            lines += _nonstationary_section(sc, nonstationary_rows(groups, sc, fractions))
            lines += _adaptation_section([g for g in _order(groups) if g.scenario == sc and _role(g) == "table"])
        else:
            lines += _standard_section(sc, standard_rows(groups, sc))
        lines += _team_section(sc, team_rows(groups, sc))
        for key, name in ((f"curves:{sc}", "training curves"), (f"zoom:{sc}", "zoomed view")):
            if key in images:
                lines += [f"![{sc} {name}]({images[key]})", ""]
    f4, f5 = figure4_data(groups), figure5_data(groups)
    if f4:
        lines += _figure4_section(f4, images.get("figure4"))
    if f5:
        lines += _figure5_section(f5, images.get("figure5"))
    return "\n".join(lines).rstrip() + "\n"


def write_report(
    record_dirs: Iterable[str | os.PathLike[str]],
    out_dir: str | os.PathLike[str],
    *,
    window: int | None = None,
    title: str | None = None,
    target: str | None = None,
    fractions: Sequence[float] = (1.0, 0.9),
) -> list[Path]:
    """Load run records, write ``report.md`` and the figures (PNGs) into ``out_dir``.

    Args:
        record_dirs: run directories.
        out_dir: output folder (created).
        window: M for every table and figure (a protocol's window); default: each config's
            ``window`` key, else the paper's (40 navigation / 20 communication / 10 for Figures 4-5).
        title: the report's heading.
        target: the protocol the records belong to (``table2`` ... ``table5``, ``fig4``, ``fig5``);
            routes every record to that table or figure. Default: each config's ``experiment`` key,
            else tables plus any sweeps found (see the module docstring).
        fractions: recovery targets as fractions of the reference level (see ``recovery_target``).

    Figures: ``curves_<scenario>.png`` (full view, eval_every), ``curves_<scenario>_zoom.png`` (fine
    cadence, around change points or over the last quarter), ``figure4.png`` and ``figure5.png`` when
    their sweeps are present.

    Returns:
        The files written, ``report.md`` first.

    Raises:
        ValueError: if a directory is not a valid run record, or no directories are given.
    """
    records = [part for d in record_dirs for part in split_per_run(load_record(d))]  # batched grids: one per point
    if not records:
        raise ValueError("write_report needs at least one run directory")
    out = Path(out_dir)
    out.mkdir(parents=True, exist_ok=True)
    groups = group_records(records, target=target, window=window)
    written: list[Path] = []
    images: dict[str, str] = {}
    for sc in _scenarios(groups):
        mine = _order(g for g in groups if g.scenario == sc and _role(g) == "table")
        labelled = [plots.CurveSeries(_row_label(g, mine), g.returns) for g in mine]
        cps = next((g.change_points for g in mine if g.change_points), ())
        every, fine = mine[0].eval_every, mine[0].fine_every
        refs = _references(sc, 0)  # the obstacle-free phase (stages 1 and 3 of a non-stationary run)
        ref_lines = {f"{k} (reference)": refs[k]["mean"] for k in ("scripted", "random") if k in refs}
        p = plots.plot_curves(
            labelled,
            out / f"curves_{_slug(sc)}.png",
            every=every,
            change_points=cps,
            title=f"{sc}: training curves",
            references=ref_lines,
        )
        images[f"curves:{sc}"] = p.name
        written.append(p)
        p = plots.plot_zoom(
            labelled,
            out / f"curves_{_slug(sc)}_zoom.png",
            every=fine,
            change_points=cps,
            episodes=max(g.episodes for g in mine),
            title=f"{sc}: zoomed view",
            references=ref_lines,
        )
        images[f"zoom:{sc}"] = p.name
        written.append(p)
    f4, f5 = figure4_data(groups), figure5_data(groups)
    if f4:
        p = plots.plot_normalised_bars({k: (d.sizes, d.normalised) for k, d in f4.items()}, out / "figure4.png")
        images["figure4"] = p.name
        written.append(p)
    if f5:
        p = plots.plot_heatmaps({k: (d.sigma0, d.sigma_des, d.grid) for k, d in f5.items()}, out / "figure5.png")
        images["figure5"] = p.name
        written.append(p)
    md = out / "report.md"
    atomic_write_bytes(md, render_markdown(groups, images, fractions, title).encode("utf-8"))
    return [md, *written]
