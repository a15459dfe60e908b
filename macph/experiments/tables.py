"""The data of the reports' tables and figures, from run records: groups of records and the rows and grids
built from them (no Markdown here; :mod:`macph.experiments.report` renders them).


Grouping. Records are grouped by ``(scenario, preset, sweep values, change_points, eval_every,
fine_every)``; the runs of all records in a group are stacked (so a configuration trained in several
processes, e.g. seeds split over workers, reports as one), truncated to the episodes all of them have.
The sweep values are read from ``config.yaml``'s nested ``learner`` mapping:

- ``learner.replay.recent``  — transition-buffer size |T| (Figure 4),
- ``learner.apsn.sigma0``    — APSN initial std σ_0 (Figure 5 rows),
- ``learner.apsn.sigma_des`` — APSN desired std σ_des (Figure 5 columns).

A missing key counts as "not swept". Routing: ``write_report(..., target=...)`` (a protocol name),
else a config's ``experiment`` key: ``fig4``/``figure4`` or ``fig5``/``figure5`` feeds only that
figure; any other record feeds the tables and, when its scenario is standard, the figures (Figure 4
uses groups at the paper's σ_0/σ_des, Figure 5 groups at the paper's |T|; a figure is drawn once a
sweep has at least two distinct values).

Windows. M is ``write_report``'s ``window``, else ``config.window`` when present, else the paper's:
40 (navigation) / 20 (communication) for the tables, 10 for the figures. Non-stationary stage windows are ``M·eval_every`` episodes, with
convergence and recovery read on the ``fine_every`` curve (DESIGN, "Evaluation protocol").

Teams. A group whose records hold per-agent returns (``agent_returns.npy``) of agents in more than one
team (names before the last ``_``, :mod:`macph.metrics.teams`; e.g. mpe2 simple_tag's ``adversary`` and
``agent``) gets a per-team table after its scenario's table: each team's final-window mean (the mean over
its agents; the last M points of the run, or of its last stage) with its 95 % CI over runs. Runs of one
team (every built-in scenario) show nothing more.
"""

from __future__ import annotations

import math
from collections.abc import Iterable, Sequence
from dataclasses import dataclass, field
from typing import Any

import numpy as np

from macph.experiments import paper
from macph.experiments.compare import run_scores
from macph.experiments.records import RunRecord
from macph.metrics import (
    StageMetrics,
    converged_episode,
    eval_points,
    final_mean,
    performance_change_rate,
    recovery_time,
    stability_std,
    stage_metrics,
    team_scores,
    teams,
)
from macph.metrics.intervals import Interval, interval

__all__ = [
    "SWEEP_KEYS",
    "RECENT_KEY",
    "SIGMA0_KEY",
    "SIGMA_DES_KEY",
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
    "trained_as",
    "record_readings",
    "world_label",
    "READING_KEYS",
    "WORLD_KEYS",
    "SHARED_KEY",
]

RECENT_KEY = "learner.replay.recent"
SIGMA0_KEY = "learner.apsn.sigma0"
SIGMA_DES_KEY = "learner.apsn.sigma_des"
SWEEP_KEYS = (RECENT_KEY, SIGMA0_KEY, SIGMA_DES_KEY)
SHARED_KEY = "learner.share_params"
"""Parameter-shared runs are their own group, labelled "(shared)", with no paper number beside them."""
_SHORT = {RECENT_KEY: "|T|", SIGMA0_KEY: "σ0", SIGMA_DES_KEY: "σdes"}
READING_KEYS: dict[str, tuple[Any, Any, str]] = {
    # dotted key: (the design's value, the value of a record that predates the field, when it is read)
    "learner.replay.recent_weight": ("joint", "one", "composite"),
    "learner.replay.staging": (False, False, "composite"),
    "learner.replay.weight_norm": ("batch", "batch", "prioritised"),
    "learner.replay.priority_clip": (0.0, 0.0, "prioritised"),
    "learner.replay.new_priority": ("running_max", "running_max", "prioritised"),
    "learner.apsn.sample": (True, False, "param_noise"),
    "learner.apsn.distance": ("softmax", "softmax", "param_noise"),
    "learner.apsn.layer_norm": (False, False, "always"),
    "learner.precision": ("fp32", "fp32", "always"),  # not a reading: bf16 runs are their own row too
}
"""The readings of docs/readings.md: a group whose run used another value than the design's is its own
row, labelled with the differences, and gets no paper number beside it."""


def trained_as(rec: RunRecord) -> tuple[str, tuple[tuple[str, Any], ...]]:
    """What a run trained, by its switches: ``(preset, ())`` for the preset whose switches it has (its own
    label first), else ``(label, differences from the label's switches)`` — a custom configuration."""
    from macph.learner import PRESETS, make_preset
    from macph.learner.presets import SWITCH_KEYS, preset_of, switches

    label = rec.preset
    if label not in PRESETS:
        return label, ()
    learner = rec.config.get("learner") or {}
    ref = switches(make_preset(label))
    mine = {k: v if v is not None else ref[k] for k, v in switches(learner).items()}  # absent: the label's
    found = preset_of(mine, prefer=label)
    if found is not None:
        return found, ()
    return label, tuple((k, mine[k]) for k in SWITCH_KEYS if mine[k] != ref[k])


def record_readings(rec: RunRecord) -> tuple[tuple[str, Any], ...]:
    """``(short key, value)`` for every reading in which ``rec`` differs from the design's."""
    kind = rec.get("learner.replay.kind")
    active = {
        "composite": kind == "composite",
        "prioritised": kind in ("prioritised", "composite"),
        "param_noise": rec.get("learner.exploration") == "param_noise",
        "always": True,
    }
    out = []
    for key, (design, legacy, when) in READING_KEYS.items():
        value = rec.get(key, legacy)
        if active[when] and value != design:
            out.append((key.removeprefix("learner."), value))
    if rec.resumed_without_buffers:  # not an uninterrupted training: never stacked with one, no paper number
        out.append(("resumed without buffers", True))
    return tuple(out)


_PAPER_DEFAULTS = {
    RECENT_KEY: paper.DEFAULT_RECENT,
    SIGMA0_KEY: paper.DEFAULT_SIGMA0,
    SIGMA_DES_KEY: paper.DEFAULT_SIGMA_DES,
}


@dataclass(frozen=True, eq=False)
class Group:
    """Records of one configuration, their runs stacked."""

    scenario: str
    preset: str
    sweep: tuple[tuple[str, Any], ...]
    """(key, value) for each sweep key present in the config."""
    change_points: tuple[int, ...]
    eval_every: int
    fine_every: int
    window: int | None
    """``config.window`` of the first record, if set."""
    experiment: str | None
    episodes: int
    """Planned episodes (the largest of the records')."""
    returns: np.ndarray
    """``[sum of runs, common episodes_done]``."""
    records: tuple[RunRecord, ...]
    shared: bool = False
    """``learner.share_params``: one network per run for all agents (not one of the paper's algorithms)."""
    readings: tuple[tuple[str, Any], ...] = ()
    """Readings in which the runs differ from the design's (:func:`record_readings`)."""
    custom: tuple[tuple[str, Any], ...] = ()
    """Switches in which the runs differ from their preset label's, when they equal no preset (:func:`trained_as`)."""
    agent_returns: np.ndarray | None = None
    """``[sum of runs, common episodes_done, N]`` per-agent returns; None unless every record has them for the
    same agents."""
    agents: tuple[str, ...] = ()
    """The agents' names (``RunRecord.agent_names``) when ``agent_returns`` is set."""

    @property
    def algorithm(self) -> str:
        name = paper.paper_name(self.preset)
        if self.custom:
            name = "custom: " + name + " + " + ", ".join(f"{k}={v}" for k, v in self.custom)
        if self.readings:
            name += " [" + ", ".join(f"{k}={v}" for k, v in self.readings) + "]"
        return f"{name} (shared)" if self.shared else name

    @property
    def episodes_done(self) -> int:
        return int(self.returns.shape[1])

    @property
    def complete(self) -> bool:
        return self.episodes_done >= self.episodes

    @property
    def runs(self) -> int:
        return int(self.returns.shape[0])

    def sweep_value(self, key: str) -> Any:
        return dict(self.sweep).get(key)

    def sweep_label(self, keys: Iterable[str] = SWEEP_KEYS) -> str:
        parts = [
            f"{_SHORT[k]}={v:g}" if isinstance(v, (int, float)) else f"{_SHORT[k]}={v}"
            for k, v in self.sweep
            if k in set(keys)
        ]
        return ", ".join(parts)

    def at_paper_defaults(self, keys: Iterable[str]) -> bool:
        """True if every given sweep key is absent or equal to the paper's chosen value."""
        d = dict(self.sweep)
        return all(k not in d or _close(d[k], _PAPER_DEFAULTS[k]) for k in keys)


def _close(a: Any, b: Any) -> bool:
    try:
        return math.isclose(float(a), float(b), rel_tol=1e-9, abs_tol=1e-12)
    except (TypeError, ValueError):
        return a == b


WORLD_KEYS = (
    "env",
    "env_kwargs",
    "env_phases",
    "env_change",
    "phases",
    "n_agents",
    "convention",
    "episode_length",
    "reward",
)
"""Config keys that define the world a run trained in besides its scenario: runs that differ in any are
never stacked, and a world other than the built-in scenario's default gets its own table (no paper numbers)."""


def world_label(rec: RunRecord) -> str:
    """The table a record belongs to: its scenario (or third-party env), plus every :data:`WORLD_KEYS` value
    that differs from :class:`~macph.training.config.TrainConfig`'s default, e.g. ``navigation [n_agents=4]``."""
    from macph.configs import to_dict
    from macph.training.config import TrainConfig

    defaults = to_dict(TrainConfig())
    name = str(rec.config.get("env") or rec.scenario)
    diff = [
        f"{k}={_compact(_phase_diffs(rec.config[k]) if k == 'phases' else rec.config[k])}"
        for k in WORLD_KEYS
        if k != "env" and k in rec.config and rec.config[k] != defaults.get(k) and rec.config[k] not in (None, {}, [])
    ]
    return f"{name} [{', '.join(diff)}]" if diff else name


def _phase_diffs(phases: Any) -> Any:
    """Recorded phases (every field of every phase) as only what each phase changes from the paper's world,
    e.g. ``[{}, {"action_map": "rot180"}, {}]``."""
    from macph.envs.schedule import Phase

    if not isinstance(phases, (list, tuple)):
        return phases
    base = Phase().to_dict()
    return [{k: v for k, v in p.items() if base.get(k) != v} if isinstance(p, dict) else p for p in phases]


def _compact(value: Any) -> str:
    import json

    return value if isinstance(value, str) else json.dumps(value, separators=(",", ":"), sort_keys=True)


def group_records(records: Iterable[RunRecord], target: str | None = None, window: int | None = None) -> list[Group]:
    """Group records by configuration (see the module docstring); order of first appearance.

    Args:
        records: loaded run records.
        target: the protocol they all belong to (``table2`` ... ``fig4``, ``fig5``); overrides each
            config's ``experiment`` key for routing.
        window: M for every group; overrides each config's ``window`` key.
    """
    buckets: dict[tuple[Any, ...], list[RunRecord]] = {}
    for rec in records:
        sweep = tuple((k, rec.get(k)) for k in SWEEP_KEYS if rec.get(k) is not None)
        exp = target if target is not None else rec.config.get("experiment")
        shared = bool(rec.get(SHARED_KEY))
        preset, custom = trained_as(rec)
        key = (
            world_label(rec),
            preset,
            sweep,
            rec.change_points,
            rec.eval_every,
            rec.fine_every,
            exp,
            shared,
            record_readings(rec),
            custom,
        )
        buckets.setdefault(key, []).append(rec)
    groups = []
    for (scenario, preset, sweep, cps, every, fine, exp, shared, readings, custom), recs in buckets.items():
        n = min(r.episodes_done for r in recs)
        names = {r.agent_names for r in recs}
        per_agent = all(r.agent_returns is not None for r in recs) and len(names) == 1
        groups.append(
            Group(
                scenario=scenario,
                preset=preset,
                sweep=sweep,
                change_points=cps,
                eval_every=every,
                fine_every=fine,
                window=window if window is not None else recs[0].window,
                experiment=None if exp is None else str(exp),
                episodes=max(r.episodes for r in recs),
                returns=np.concatenate([np.asarray(r.returns[:, :n], dtype=np.float64) for r in recs]),
                records=tuple(recs),
                shared=shared,
                readings=readings,
                custom=custom,
                agent_returns=(
                    np.concatenate([np.asarray(r.agent_returns[:, :n], dtype=np.float64) for r in recs])  # type: ignore[index]
                    if per_agent
                    else None
                ),
                agents=tuple(names.pop() or ()) if per_agent else (),
            )
        )
    return groups


_PRESET_ORDER = ("DDPG", "MADDPG", "MATD3", "MAC", "MAP", "MAH", "MACPH")
_SCENARIO_ORDER = ("navigation", "communication", "navigation-ns", "communication-ns")


def _order(groups: Iterable[Group]) -> list[Group]:
    """The paper's row order (baselines, ablations, MACPH), then unknown presets; stable otherwise."""

    def key(g: Group) -> tuple[int, str]:
        a = g.algorithm
        return (_PRESET_ORDER.index(a) if a in _PRESET_ORDER else len(_PRESET_ORDER), a)

    return sorted(groups, key=key)


def _scenarios(groups: Iterable[Group]) -> list[str]:
    """Table scenarios in the paper's order (Tables 2, 3, 4, 5), then any others as they come."""
    found = list(dict.fromkeys(g.scenario for g in groups if _role(g) == "table"))
    known = [s for s in _SCENARIO_ORDER if s in found]
    return known + [s for s in found if s not in known]


def _role(g: Group) -> str:
    exp = (g.experiment or "").lower()
    if exp.startswith(("figure4", "fig4")):
        return "figure4"
    if exp.startswith(("figure5", "fig5")):
        return "figure5"
    return "table"


def _table_window(g: Group) -> int:
    return g.window if g.window is not None else paper.WINDOWS.get(paper.base_scenario(g.scenario), 40)


def _figure_window(g: Group) -> int:
    return g.window if g.window is not None else paper.SENSITIVITY_WINDOW


def _row_label(g: Group, siblings: Sequence[Group]) -> str:
    # Name the sweep values only when the preset appears more than once in this table.
    if (
        sum(1 for s in siblings if s.preset == g.preset and s.shared == g.shared and s.readings == g.readings) > 1
        and g.sweep
    ):
        return f"{g.algorithm} ({g.sweep_label()})"
    return g.algorithm


def _paper_ref(table: Any, g: Group, siblings: Sequence[Group]) -> Any:
    """The paper's row for ``g``: when the preset has one group here, or this group sits at the
    paper's chosen |T|, σ_0, σ_des (so a sweep's other points get no paper number beside them)."""
    if table is None or g.shared or g.readings or g.custom:
        return None
    alone = sum(1 for s in siblings if s.preset == g.preset and not s.shared and not s.readings) == 1
    return table.row(g.preset) if alone or g.at_paper_defaults(SWEEP_KEYS) else None


# --------------------------------------------------------------------------- standard (Tables 2-3)


@dataclass(frozen=True)
class StandardRow:
    """One algorithm on a standard scenario (a row of Table 2/3), ours and the paper's."""

    label: str
    algorithm: str
    runs: int
    window: int
    mean: float | None
    std: float | None
    converged_episode: int | None
    paper: paper.PaperRow | None
    note: str = ""
    ci: Interval | None = None
    """95 % CI of the mean over runs of the per-run final-window means (rliable bootstrap)."""
    greedy: float | None = None
    """Mean greedy (noise-free) return over the final window's evaluation points and runs; None = not logged."""


def _ci(scores: np.ndarray) -> Interval | None:
    return interval(scores) if len(scores) >= 2 and np.all(np.isfinite(scores)) else None


def _greedy(g: Group, windows: Sequence[tuple[int, int]]) -> list[float | None]:
    """Mean greedy return of ``g``'s runs at the evaluation points inside each episode window
    ``(lo, hi]`` (from each record's ``evals.csv``); None where a record logged none."""
    import csv

    per_window: list[list[float]] = [[] for _ in windows]
    for rec in g.records:
        path = rec.path / "evals.csv"
        if not path.is_file():
            return [None] * len(windows)
        with open(path, newline="") as fh:
            rows = list(csv.DictReader(fh))
        for k, (lo, hi) in enumerate(windows):
            vals = [
                float(r["greedy_mean"])
                for r in rows
                if r.get("greedy_mean") not in (None, "") and lo < int(r["episode"]) <= hi
            ]
            if not vals:
                return [None] * len(windows)
            per_window[k].append(float(np.mean(vals)))
    return [float(np.mean(v)) if v else None for v in per_window]


def standard_rows(groups: Sequence[Group], scenario: str) -> list[StandardRow]:
    """Table 2/3 rows for ``scenario`` from the table groups without change points."""
    table = paper.standard_table(scenario)
    mine = _order(g for g in groups if g.scenario == scenario and not g.change_points and _role(g) == "table")
    rows = []
    for g in mine:
        m = _table_window(g)
        curve = eval_points(g.returns, g.eval_every)
        note = "" if g.complete else f"incomplete: {g.episodes_done}/{g.episodes} episodes"
        ref = _paper_ref(table, g, mine)
        if curve.shape[1] < max(m, 2):
            note = "; ".join(filter(None, [note, f"needs M={m} points, has {curve.shape[1]}"]))
            rows.append(StandardRow(_row_label(g, mine), g.algorithm, g.runs, m, None, None, None, ref, note))
            continue
        n_pts = curve.shape[1]
        rows.append(
            StandardRow(
                label=_row_label(g, mine),
                algorithm=g.algorithm,
                runs=g.runs,
                window=m,
                mean=final_mean(curve, m),
                std=stability_std(curve, m),
                converged_episode=converged_episode(curve, m, g.eval_every),
                paper=ref,
                note=note,
                ci=_ci(curve[:, -m:].mean(axis=1)),
                greedy=_greedy(g, [((n_pts - m) * g.eval_every, n_pts * g.eval_every)])[0],
            )
        )
    return rows


# ------------------------------------------------------------------------------------ teams


@dataclass(frozen=True)
class TeamRow:
    """One team of one algorithm's runs: its final-window mean return (mean over the team's agents)."""

    label: str
    team: str
    agents: tuple[str, ...]
    runs: int
    window: int
    start: int
    """The episode the window's points are counted from: 0, or the last change point (the last stage)."""
    mean: float | None
    ci: Interval | None = None
    """95 % CI of the mean over runs of the per-run final-window means (rliable bootstrap)."""
    note: str = ""


def team_rows(groups: Sequence[Group], scenario: str) -> list[TeamRow]:
    """Per-team rows for ``scenario``'s table groups whose agents form more than one team (none otherwise)."""
    mine = _order(g for g in groups if g.scenario == scenario and _role(g) == "table")
    rows = []
    for g in mine:
        if g.agent_returns is None or len(members := teams(g.agents)) < 2:
            continue
        m, start = _table_window(g), (g.change_points[-1] if g.change_points else 0)
        label, points = _row_label(g, mine), max(0, g.episodes_done - start) // g.eval_every
        note = "" if g.complete else f"incomplete: {g.episodes_done}/{g.episodes} episodes"
        if points < m:
            note = "; ".join(filter(None, [note, f"needs M={m} points, has {points}"]))
            for team, idx in members.items():
                rows.append(TeamRow(label, team, tuple(g.agents[i] for i in idx), g.runs, m, start, None, None, note))
            continue
        for team, per_run in team_scores(g.agent_returns, g.agents, g.eval_every, m, start).items():
            agents = tuple(g.agents[i] for i in members[team])
            rows.append(TeamRow(label, team, agents, g.runs, m, start, float(np.mean(per_run)), _ci(per_run), note))
    return rows


# --------------------------------------------------------------------- non-stationary (Tables 4-5)


@dataclass(frozen=True)
class Recovery:
    """Recovery after one change point (this project's metric; the paper publishes none)."""

    change_point: int
    reference_stage: int
    """0-based stage whose final-window mean is the level to regain."""
    reference_level: float
    fraction: float
    episodes: int | None
    """Episodes from the change until the run-averaged fine curve reaches the target; None = not
    before the next change point (or the end)."""


@dataclass(frozen=True)
class NonStationaryRow:
    """One algorithm on a non-stationary scenario (3 rows of Table 4/5) plus recovery times."""

    label: str
    algorithm: str
    runs: int
    window: int
    change_points: tuple[int, ...]
    stages: tuple[StageMetrics, ...]
    perf_change_rate: float | None
    """Between the first and the last stage (stage 1 and stage 3 in the paper)."""
    recoveries: tuple[Recovery, ...]
    paper: paper.PaperStageRow | None
    note: str = ""
    stage_cis: tuple[Interval | None, ...] = ()
    """Per stage: 95 % CI of the mean over runs of the per-run stage-window means."""
    stage_greedy: tuple[float | None, ...] = ()
    """Per stage: mean greedy return over the stage window's evaluation points and runs."""


def _recoveries(g: Group, stages: Sequence[StageMetrics], fractions: Sequence[float]) -> list[Recovery]:
    edges = [*g.change_points, g.episodes_done]
    out = []
    for i, c in enumerate(g.change_points):
        # Blocks counted from the change itself, up to the next change: no block mixes two worlds.
        fine = eval_points(g.returns[:, c : edges[i + 1]], g.fine_every)
        # Against the stage just before the change and, from the second change on, against stage 1:
        # the paper's stage 3 is stage 1's world again, so "back to the old level" is the question.
        refs = [i] if i == 0 else [i, 0]
        for ref in refs:
            for f in fractions:
                t = recovery_time(fine, 0, stages[ref].mean, f, every=g.fine_every)
                out.append(Recovery(c, ref, stages[ref].mean, f, t))
    return out


def nonstationary_rows(
    groups: Sequence[Group], scenario: str, fractions: Sequence[float] = (1.0, 0.9)
) -> list[NonStationaryRow]:
    """Table 4/5 rows for ``scenario`` from the table groups with change points."""
    table = paper.nonstationary_table(scenario)
    mine = _order(g for g in groups if g.scenario == scenario and g.change_points and _role(g) == "table")
    rows = []
    for g in mine:
        m = _table_window(g)
        ref = _paper_ref(table, g, mine)
        label = _row_label(g, mine)
        if not g.complete:
            rows.append(
                NonStationaryRow(
                    label,
                    g.algorithm,
                    g.runs,
                    m,
                    g.change_points,
                    (),
                    None,
                    (),
                    ref,
                    f"incomplete: {g.episodes_done}/{g.episodes} episodes",
                )
            )
            continue
        try:
            stages = stage_metrics(g.returns, g.change_points, m * g.eval_every, g.eval_every, g.fine_every)
        except ValueError as exc:
            rows.append(NonStationaryRow(label, g.algorithm, g.runs, m, g.change_points, (), None, (), ref, str(exc)))
            continue
        rate = (
            performance_change_rate(stages[0].mean, stages[-1].mean)
            if len(stages) >= 2 and stages[0].mean != 0
            else None
        )
        per_run = run_scores(g.returns, g.eval_every, m, g.change_points)
        windows = [(st.window_start, st.stop) for st in stages]
        rows.append(
            NonStationaryRow(
                label,
                g.algorithm,
                g.runs,
                m,
                g.change_points,
                tuple(stages),
                rate,
                tuple(_recoveries(g, stages, fractions)),
                ref,
                stage_cis=tuple(_ci(v) for v in per_run.values()),
                stage_greedy=tuple(_greedy(g, windows)),
            )
        )
    return rows


# ------------------------------------------------------------------------- figures 4 and 5 (data)


@dataclass(frozen=True, eq=False)
class Figure4Data:
    """Figure 4 for one scenario: final mean (M=10) per |T| and its min-max normalisation."""

    scenario: str
    preset: str
    sizes: tuple[int, ...]
    means: tuple[float, ...]
    normalised: tuple[float, ...]
    """``(m − min)/(max − min)``; all 1.0 when every size gives the same mean."""
    cis: tuple[Interval | None, ...] = ()
    """Per size: 95 % CI of the mean over runs of the per-run final-window means (None for one run)."""


@dataclass(frozen=True, eq=False)
class Figure5Data:
    """Figure 5 for one scenario: final mean (M=10) over σ_0 (rows) × σ_des (columns); NaN = not run."""

    scenario: str
    preset: str
    sigma0: tuple[float, ...]
    sigma_des: tuple[float, ...]
    grid: np.ndarray
    cis: dict[tuple[int, int], Interval | None] = field(default_factory=dict)
    """Per cell ``(row, column)``: 95 % CI of the mean over runs (None for one run; absent = not run)."""


def _figure_groups(groups: Sequence[Group], role: str, fixed: Sequence[str]) -> dict[tuple[str, str], list[Group]]:
    tagged: dict[tuple[str, str], list[Group]] = {}
    untagged: dict[tuple[str, str], list[Group]] = {}
    for g in groups:
        if g.change_points:
            continue
        r = _role(g)
        if r == role:
            tagged.setdefault((g.scenario, g.preset), []).append(g)
        elif r == "table" and g.at_paper_defaults(fixed):
            untagged.setdefault((g.scenario, g.preset), []).append(g)
    # A sweep that was run as such (tagged) is not mixed with table runs of other lengths/windows.
    return {**untagged, **tagged}


def _final_or_none(g: Group) -> float | None:
    curve = eval_points(g.returns, g.eval_every)
    m = _figure_window(g)
    return final_mean(curve, m) if curve.shape[1] >= m else None


def _final_ci(g: Group) -> Interval | None:
    """95 % CI of a figure group's final-window mean over its runs (the window of :func:`_final_or_none`)."""
    curve = eval_points(g.returns, g.eval_every)
    m = _figure_window(g)
    return _ci(curve[:, -m:].mean(axis=1)) if curve.shape[1] >= m else None


def normalise(values: Sequence[float]) -> tuple[float, ...]:
    """Min-max normalisation to [0, 1] (Figure 4); a constant sequence maps to all 1.0."""
    v = np.asarray(values, dtype=np.float64)
    span = float(v.max() - v.min()) if v.size else 0.0
    return tuple(float(x) for x in ((v - v.min()) / span if span > 0 else np.ones_like(v)))


def figure4_data(groups: Sequence[Group]) -> dict[str, Figure4Data]:
    """Figure 4 per scenario (first preset with ≥ 2 distinct |T| values, normally MACPH)."""
    out: dict[str, Figure4Data] = {}
    for (scenario, preset), gs in _figure_groups(groups, "figure4", (SIGMA0_KEY, SIGMA_DES_KEY)).items():
        by_size: dict[int, tuple[float, Interval | None]] = {}
        for g in gs:
            size, val = g.sweep_value(RECENT_KEY), _final_or_none(g)
            if size is not None and val is not None:
                by_size.setdefault(int(size), (val, _final_ci(g)))
        if len(by_size) < 2 or scenario in out:
            continue
        sizes = tuple(sorted(by_size))
        means = tuple(by_size[s][0] for s in sizes)
        cis = tuple(by_size[s][1] for s in sizes)
        out[scenario] = Figure4Data(scenario, preset, sizes, means, normalise(means), cis)
    return out


def figure5_data(groups: Sequence[Group]) -> dict[str, Figure5Data]:
    """Figure 5 per scenario (first preset with ≥ 2 distinct (σ_0, σ_des) cells, normally MACPH)."""
    out: dict[str, Figure5Data] = {}
    for (scenario, preset), gs in _figure_groups(groups, "figure5", (RECENT_KEY,)).items():
        cells: dict[tuple[float, float], tuple[float, Interval | None]] = {}
        for g in gs:
            s0, sd, val = g.sweep_value(SIGMA0_KEY), g.sweep_value(SIGMA_DES_KEY), _final_or_none(g)
            if s0 is not None and sd is not None and val is not None:
                cells.setdefault((float(s0), float(sd)), (val, _final_ci(g)))
        if len(cells) < 2 or scenario in out:
            continue
        s0s = tuple(sorted({k[0] for k in cells}))
        sds = tuple(sorted({k[1] for k in cells}))
        grid = np.full((len(s0s), len(sds)), np.nan)
        cis: dict[tuple[int, int], Interval | None] = {}
        for (a, b), (v, ci) in cells.items():
            grid[s0s.index(a), sds.index(b)] = v
            cis[s0s.index(a), sds.index(b)] = ci
        out[scenario] = Figure5Data(scenario, preset, s0s, sds, grid, cis)
    return out
