"""The paper's experiments as data: which trainings make each table and figure.

A :class:`Protocol` lists :class:`Job` s (one training of ``runs`` runs each); the runner executes
them resumably and the report turns their run directories into the paper's table or figure.
Numbers follow the design's evaluation protocol (docs/design-choices.md §Training and experiments).
"""

from __future__ import annotations

from dataclasses import dataclass, field

from macph.envs.schedule import PAPER_CHANGE_POINTS
from macph.envs.suite import SUITE_CHANGE_POINTS, SUITE_EPISODES, change_kind, suite_phases

ABLATIONS = ("maddpg", "mac", "map", "mah", "macph")
"""Table 2/3 presets: MADDPG, its three single-mechanism ablations, MACPH."""
BASELINES = ("ddpg", "maddpg", "matd3", "macph")
"""Table 4/5 presets: the non-stationary comparison."""
RECENT_SIZES = (32, 64, 96, 128, 160, 192, 224, 256)
"""Figure 4: transition-buffer sizes |T|."""
SIGMA0S = (0.1, 0.2, 0.3)
"""Figure 5: APSN initial std."""
SIGMA_DESIRED = (0.05, 0.1, 0.2)
"""Figure 5: APSN desired action std."""
GRID_POINTS_PER_JOB = 3
"""Grid points of Figures 4 and 5 trained as the runs of one batched job (3 points x 5 runs = 15 runs, about
8 GiB of replay in navigation, so two such jobs fit this machine side by side)."""


@dataclass(frozen=True)
class Job:
    """One training: a preset on a scenario with config overrides, ``runs`` seeds in one batch."""

    name: str
    """Directory name under the protocol's folder (unique within the protocol)."""
    preset: str
    """Learner preset."""
    scenario: str
    """Scenario name."""
    episodes: int
    """Episodes per run at scale 1."""
    overrides: dict = field(default_factory=dict)
    """Dotted config overrides (e.g. ``{"learner.replay.recent": 64}``)."""
    change_points: tuple[int, ...] = ()
    """Change points at scale 1 (empty for standard scenarios)."""
    grid: dict = field(default_factory=dict)
    """Grid points trained together: dotted key -> one value per point (all the same length P). The job
    then trains ``P x runs`` runs, point p's value repeated for its ``runs`` runs (a per-run list,
    ``macph.buffers.config.PER_RUN_FIELDS``); reports split the record back into points."""

    @property
    def points(self) -> int:
        """P, the grid points of this job (1 without a grid)."""
        return len(next(iter(self.grid.values()))) if self.grid else 1


@dataclass(frozen=True)
class Protocol:
    """A paper table or figure: its jobs and how its report reads them."""

    name: str
    """table2 | table3 | table4 | table5 | fig4 | fig5."""
    title: str
    """What the paper shows there."""
    jobs: tuple[Job, ...]
    """Trainings it needs."""
    window: int
    """M: evaluation points in the final window (per stage for non-stationary runs)."""
    eval_every: int = 500
    """Episodes per evaluation point."""


def _table(name: str, title: str, scenario: str, episodes: int, window: int, presets, cps=()) -> Protocol:
    jobs = tuple(Job(f"{scenario}-{p}", p, scenario, episodes, change_points=cps) for p in presets)
    return Protocol(name, title, jobs, window)


def _grid_jobs(scenario: str, episodes: int, names: dict[str, str], points: list[tuple]) -> list[Job]:
    """Batched MACPH jobs over ``points`` (tuples of values of the keys of ``names``, in order),
    :data:`GRID_POINTS_PER_JOB` per job; a job's name lists its values (``navigation-recent32+64+96``)."""
    jobs = []
    for start in range(0, len(points), GRID_POINTS_PER_JOB):
        chunk = points[start : start + GRID_POINTS_PER_JOB]
        grid = {key: tuple(p[i] for p in chunk) for i, key in enumerate(names)}
        label = "-".join(f"{names[k]}{'+'.join(f'{v:g}' for v in dict.fromkeys(vals))}" for k, vals in grid.items())
        jobs.append(Job(f"{scenario}-{label}", "macph", scenario, episodes, grid=grid))
    return jobs


def _fig4() -> Protocol:
    jobs = []
    for scenario, episodes in (("navigation", 60_000), ("communication", 30_000)):
        jobs += _grid_jobs(scenario, episodes, {"learner.replay.recent": "recent"}, [(t,) for t in RECENT_SIZES])
    return Protocol("fig4", "Normalised reward over transition-buffer sizes |T| (MACPH)", tuple(jobs), 10)


def _fig5() -> Protocol:
    jobs = []
    names = {"learner.apsn.sigma0": "sigma0_", "learner.apsn.sigma_des": "sigmades_"}
    for scenario, episodes in (("navigation", 60_000), ("communication", 30_000)):
        jobs += _grid_jobs(scenario, episodes, names, [(s0, sd) for s0 in SIGMA0S for sd in SIGMA_DESIRED])
    return Protocol("fig5", "Reward over APSN initial x desired std (MACPH)", tuple(jobs), 10)


ALTERNATIVE_READINGS: dict[str, dict] = {
    "recent_weight_one": {"learner.replay.recent_weight": "one"},
    "recent_weight_mean": {"learner.replay.recent_weight": "mean"},
    "apsn_softmax_acting": {"learner.apsn.sample": False},
    "apsn_distance_logits": {"learner.apsn.distance": "logits"},
    "staging": {"learner.replay.staging": True},
    "layer_norm": {"learner.apsn.layer_norm": True},
    "priority_clip1_tree_max": {"learner.replay.priority_clip": 1.0, "learner.replay.new_priority": "tree_max"},
}
"""MACPH under each single alternative to the design's readings (docs/readings.md): name -> overrides."""


def _readings(scenario: str, episodes: int, window: int, table: str) -> Protocol:
    jobs = tuple(
        Job(f"{scenario}-macph-{name}", "macph", scenario, episodes, dict(over))
        for name, over in ALTERNATIVE_READINGS.items()
    )
    return Protocol(
        f"readings-{scenario}", f"MACPH under each alternative reading, {scenario} ({table}'s protocol)", jobs, window
    )


PRECISION_PRESETS = ("maddpg", "macph")
"""Presets of the bf16 equivalence study: trained in bf16 on Table 2's protocol, compared with Table 2's fp32 runs."""


def _precision(scenario: str, episodes: int, window: int, table: str) -> Protocol:
    jobs = tuple(
        Job(f"{scenario}-{p}-bf16", p, scenario, episodes, {"learner.precision": "bf16"}) for p in PRECISION_PRESETS
    )
    return Protocol(
        f"precision-{scenario}", f"bf16 matmuls against fp32, {scenario} ({table}'s protocol)", jobs, window
    )


COMPILE_PRESETS = PRECISION_PRESETS
"""Presets of the compiled-update equivalence study: trained with ``learner.compile=true`` on Table 2's protocol
and seeds, compared with Table 2's eager runs."""


def _compiled(scenario: str, episodes: int, window: int, table: str) -> Protocol:
    jobs = tuple(
        Job(f"{scenario}-{p}-compiled", p, scenario, episodes, {"learner.compile": True}) for p in COMPILE_PRESETS
    )
    return Protocol(
        f"compile-{scenario}", f"The compiled update against eager, {scenario} ({table}'s protocol)", jobs, window
    )


STUDY_KINDS = {"navigation": ("rot180", "offset"), "communication": ("rot180", "rot90_one")}
"""The change kinds of the adaptation study, pre-registered in docs/readings.md ("The adaptation study"): per
scenario the suite kind with the largest ρ, and the largest-ρ kind that changes something else (sensors
instead of every actuator, or one agent instead of all)."""
SUITE_PRESETS = ("maddpg", "macph", "mah")
"""The paper's methods in the adaptation study."""
MECHANISMS: dict[str, dict] = {
    "reset": {"learner.reset.enabled": True},
    "shrink_perturb": {"learner.shrink_perturb.enabled": True},
    "redo": {"learner.redo.enabled": True},
    "ere": {"learner.ere.enabled": True},
    "lnwd": {"learner.apsn.layer_norm": True, "learner.critic_layer_norm": True, "learner.weight_decay.enabled": True},
}
"""The adaptation mechanisms of docs/readings.md (M1-M5) at their published defaults: name -> switches. The study
trains MADDPG with each (job label ``maddpg-<name>``)."""
BEST_MECHANISM: str | None = "ere"
"""The pre-registered "best mechanism on MACPH" (docs/readings.md, "The adaptation study"): a name of
:data:`MECHANISMS`, set by hand from ``macph adaptation``'s "pre-registered next step" once every mechanism had
run in every cell (2026-12-18: ``ere``, mean +0.08 against reset -0.11, shrink-and-perturb -0.12, ReDo -0.02,
LayerNorm + weight decay -0.16); None before. When set, each suite protocol also trains MACPH with it (job label
``macph-<name>``, overrides :func:`macph_with`)."""


def macph_with(name: str) -> dict:
    """The overrides that add mechanism ``name`` to MACPH: its switches, and for ERE (a uniform-replay sampler,
    which does not combine with CERB) uniform replay in place of CERB, so MACPH's APSN and Huber loss with ERE,
    as pre-registered."""
    if name not in MECHANISMS:
        raise ValueError(f"unknown mechanism {name!r}; valid: {', '.join(MECHANISMS)}")
    over = dict(MECHANISMS[name])
    if name == "ere":
        over["learner.replay.kind"] = "uniform"
    return over


SUITE_WINDOW = 10
"""M for a suite job's per-stage final windows: the last 10 evaluation points (5,000 episodes) of each stage."""


def suite_job(scenario: str, kind: str, preset: str, label: str | None = None, overrides: dict | None = None) -> Job:
    """One suite job: ``preset`` on ``scenario``'s suite schedule for ``kind`` (the paper's world, the changed
    world, the paper's world), the update compiled (docs/speed.md)."""
    k = change_kind(scenario, kind)
    over = {"phases": suite_phases(k), "learner.compile": True, **(overrides or {})}
    return Job(
        f"{scenario}-{kind}-{label or preset}",
        preset,
        f"{scenario}-ns",
        SUITE_EPISODES[scenario],
        over,
        change_points=SUITE_CHANGE_POINTS[scenario],
    )


FRESH = "maddpg-fresh"
"""The job label of a study cell's fresh learner: MADDPG from scratch in the changed world alone, for as many
episodes as a suite job spends there (Continual World's single-task baseline; docs/readings.md, "The fresh
learner")."""


def fresh_job(scenario: str, kind: str) -> Job:
    """``scenario``'s changed world of ``kind`` alone, learnt from scratch by MADDPG for the changed phase's
    length (navigation 15,000 episodes, communication 10,000), the update compiled as in the suite jobs."""
    k = change_kind(scenario, kind)
    first, second = SUITE_CHANGE_POINTS[scenario]
    over = {"phases": [dict(k.phase)], "change_points": [], "learner.compile": True}
    return Job(f"{scenario}-{kind}-{FRESH}", "maddpg", f"{scenario}-ns", second - first, over)


ORACLE_ARMS = {
    "adapt.reset": ("all", "none", "all"),
    "adapt.replay": ("keep", "empty", "empty"),
    "adapt.warmup": (True, False, True),
    "adapt.explore": (True, False, True),
}
"""The oracle 2×2's three arms trained in one job (docs/readings.md, "Responses to a change, and the oracle 2×2"):
networks reset (replay kept), replay emptied (networks kept), both; the fourth cell is the study's warm learner."""
ORACLE_PRESETS = {
    "navigation": {"rot180": ("maddpg", "macph"), "offset": ("maddpg",)},
    "communication": {"rot180": ("maddpg", "macph"), "rot90_one": ("maddpg",)},
}
"""Who the 2×2 trains in each study cell: MADDPG everywhere, MACPH on both reversals."""


def oracle_job(scenario: str, kind: str, preset: str) -> Job:
    """``preset`` on the suite's schedule for ``kind`` with the change points told: the three arms of
    :data:`ORACLE_ARMS` as the runs of one job, each with the library (its first-world snapshot at the return)."""
    base = suite_job(scenario, kind, preset)
    over = {**base.overrides, "adapt.trigger": "oracle", "adapt.library": True}
    grid = {k: list(v) for k, v in ORACLE_ARMS.items()}
    return Job(f"{base.name}-oracle", preset, base.scenario, base.episodes, over, base.change_points, grid)


def _oracle(scenario: str) -> Protocol:
    jobs = tuple(oracle_job(scenario, kind, p) for kind, ps in ORACLE_PRESETS[scenario].items() for p in ps)
    return Protocol(
        f"oracle-{scenario}",
        f"Why a warm start loses: responses at told change points, {scenario} (docs/readings.md)",
        jobs,
        SUITE_WINDOW,
    )


DETECT_ARMS = {
    "adapt.reset": ("none", "all"),
    "adapt.replay": ("empty", "empty"),
    "adapt.warmup": (False, True),
    "adapt.explore": (False, True),
}
"""The detect-and-respond learner's two responses to its own alarm, trained as the runs of one job (docs/readings.md,
"The detect-and-respond study"): *empty* (the replay emptied, networks kept) and *both* (and networks, Adam and σ
drawn anew, warm-up restarted: a fresh learner)."""
DETECT_EPISODES_STATIONARY = 60_000
"""The stationary control's length in both scenarios (the false-alarm budget: none in 5 × 60,000 episodes)."""


def detect_job(scenario: str, kind: str | None, preset: str = "macph") -> Job:
    """``preset`` with ``adapt.trigger=detector`` and :data:`DETECT_ARMS`: on the suite's schedule for ``kind``, or
    (``kind`` None) the stationary control, the paper's world for :data:`DETECT_EPISODES_STATIONARY` episodes."""
    arms = {k: list(v) for k, v in DETECT_ARMS.items()}
    if kind is None:
        over = {"learner.compile": True, "adapt.trigger": "detector"}
        name = f"{scenario}-stationary-{preset}-detect"
        return Job(name, preset, scenario, DETECT_EPISODES_STATIONARY, over, grid=arms)
    base = suite_job(scenario, kind, preset)
    over = {**base.overrides, "adapt.trigger": "detector"}
    return Job(f"{base.name}-detect", preset, base.scenario, base.episodes, over, base.change_points, arms)


DETECT_PRESETS = ("macph", "maddpg")
"""Who the detect-and-respond study trains: MACPH first, then MADDPG (docs/readings.md)."""


def _detect(scenario: str) -> Protocol:
    jobs = tuple(detect_job(scenario, kind, p) for p in DETECT_PRESETS for kind in (*STUDY_KINDS[scenario], None))
    return Protocol(
        f"detect-{scenario}",
        f"Adapting without being told: a detector's alarm and two responses, {scenario} (docs/readings.md)",
        jobs,
        SUITE_WINDOW,
    )


def _suite(scenario: str, best: str | None = None) -> Protocol:
    jobs = tuple(suite_job(scenario, kind, p) for kind in STUDY_KINDS[scenario] for p in SUITE_PRESETS)
    jobs += tuple(
        suite_job(scenario, kind, "maddpg", f"maddpg-{name}", over)
        for kind in STUDY_KINDS[scenario]
        for name, over in MECHANISMS.items()
    )
    jobs += tuple(fresh_job(scenario, kind) for kind in STUDY_KINDS[scenario])
    if best is not None:  # the pre-registered last step (BEST_MECHANISM)
        jobs += tuple(
            suite_job(scenario, kind, "macph", f"macph-{best}", macph_with(best)) for kind in STUDY_KINDS[scenario]
        )
    return Protocol(
        f"suite-{scenario}",
        f"Adaptation to changes that break a stale policy, {scenario} (docs/suite.md)",
        jobs,
        SUITE_WINDOW,
    )


PROTOCOLS: dict[str, Protocol] = {
    "table2": _table("table2", "Ablations, navigation (Table 2, Figure 6)", "navigation", 60_000, 40, ABLATIONS),
    "table3": _table("table3", "Ablations, communication (Table 3, Figure 7)", "communication", 30_000, 20, ABLATIONS),
    "table4": _table(
        "table4",
        "Non-stationary navigation (Table 4, Figure 9)",
        "navigation-ns",
        80_000,
        40,
        BASELINES,
        PAPER_CHANGE_POINTS["navigation-ns"],
    ),
    "table5": _table(
        "table5",
        "Non-stationary communication (Table 5, Figure 10)",
        "communication-ns",
        40_000,
        20,
        BASELINES,
        PAPER_CHANGE_POINTS["communication-ns"],
    ),
    "fig4": _fig4(),
    "fig5": _fig5(),
    "readings-navigation": _readings("navigation", 60_000, 40, "Table 2"),
    "readings-communication": _readings("communication", 30_000, 20, "Table 3"),
    "precision-navigation": _precision("navigation", 60_000, 40, "Table 2"),
    "compile-navigation": _compiled("navigation", 60_000, 40, "Table 2"),
    "suite-navigation": _suite("navigation", BEST_MECHANISM),
    "suite-communication": _suite("communication", BEST_MECHANISM),
    "oracle-navigation": _oracle("navigation"),
    "oracle-communication": _oracle("communication"),
    "detect-navigation": _detect("navigation"),
    "detect-communication": _detect("communication"),
}
"""Every reproducible target by name."""


def get_protocol(name: str) -> Protocol:
    """The protocol called ``name`` (ValueError listing the valid names otherwise)."""
    if name not in PROTOCOLS:
        raise ValueError(f"unknown target {name!r}; choose from {', '.join([*PROTOCOLS, 'all'])}")
    return PROTOCOLS[name]
