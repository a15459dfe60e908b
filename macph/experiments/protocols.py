"""The paper's experiments as data: which trainings make each table and figure.

A :class:`Protocol` lists :class:`Job` s (one training of ``runs`` runs each); the runner executes
them resumably and the report turns their run directories into the paper's table or figure.
Numbers follow the design's evaluation protocol (docs/design-choices.md §Training and experiments).
"""

from __future__ import annotations

from dataclasses import dataclass, field

from macph.envs.schedule import PAPER_CHANGE_POINTS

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


def _fig4() -> Protocol:
    jobs = []
    for scenario, episodes in (("navigation", 60_000), ("communication", 30_000)):
        for size in RECENT_SIZES:
            jobs.append(Job(f"{scenario}-recent{size}", "macph", scenario, episodes, {"learner.replay.recent": size}))
    return Protocol("fig4", "Normalised reward over transition-buffer sizes |T| (MACPH)", tuple(jobs), 10)


def _fig5() -> Protocol:
    jobs = []
    for scenario, episodes in (("navigation", 60_000), ("communication", 30_000)):
        for s0 in SIGMA0S:
            for sd in SIGMA_DESIRED:
                jobs.append(
                    Job(
                        f"{scenario}-sigma0_{s0}-sigmades_{sd}",
                        "macph",
                        scenario,
                        episodes,
                        {"learner.apsn.sigma0": s0, "learner.apsn.sigma_des": sd},
                    )
                )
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
}
"""Every reproducible target by name."""


def get_protocol(name: str) -> Protocol:
    """The protocol called ``name`` (ValueError listing the valid names otherwise)."""
    if name not in PROTOCOLS:
        raise ValueError(f"unknown target {name!r}; choose from {', '.join([*PROTOCOLS, 'all'])}")
    return PROTOCOLS[name]
