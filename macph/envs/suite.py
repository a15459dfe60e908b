"""The change suite: change kinds of the built-in worlds that break a stale policy, and their schedules.

A *change kind* is the hidden world of the changed phase, a :class:`~macph.envs.schedule.Phase`; a suite
schedule puts it between two stretches of the paper's world: ``[paper, changed, paper]`` with the change
points of :data:`SUITE_CHANGE_POINTS`. The agents are never told. ``docs/suite.md`` gives each kind's stale
policy regret ρ (how much a policy trained in the paper's world loses in the changed one) with its CI, and
``docs/readings.md`` ("The change suite") why the kinds, lengths and windows are what they are.

:data:`CHANGE_KINDS` lists every kind that was measured, the ones that did not make the suite included
(``in_suite`` says which did: ρ ≥ :data:`RHO_GATE`), so that the record of what was tried stays complete.
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import Any

from .schedule import Phase, Schedule, paper_schedule

__all__ = [
    "ChangeKind",
    "CHANGE_KINDS",
    "RHO_GATE",
    "SUITE_CHANGE_POINTS",
    "SUITE_EPISODES",
    "change_kind",
    "suite_kinds",
    "suite_phases",
    "suite_schedule",
]

RHO_GATE = 0.5
"""A kind enters the suite when its stale policy regret ρ is at least this (the issue's threshold; the
literature suggests it, no paper fixes it)."""

SUITE_CHANGE_POINTS = {"navigation": (20_000, 35_000), "communication": (10_000, 20_000)}
"""Change points of a suite job: the paper's world until the first, the changed world until the second, the
paper's world again until :data:`SUITE_EPISODES` (docs/readings.md, "The change suite")."""
SUITE_EPISODES = {"navigation": 50_000, "communication": 30_000}
"""Episodes of a suite job per run (navigation 50k ≤ Table 4's 80k, communication 30k ≤ Table 5's 40k)."""


def _paper_obstacles(scenario: str) -> dict[str, Any]:
    """The paper's changed phase: its two hidden obstacles at the positions Tables 4-5 train with."""
    sched = paper_schedule(f"{scenario}-ns")
    return {"n_obstacles": 2, "positions": [list(p) for p in sched.obstacle_positions(1)]}


@dataclass(frozen=True)
class ChangeKind:
    """One change kind: the hidden world of a suite job's changed phase."""

    name: str
    """Short name (the job and report label)."""
    scenario: str
    """``navigation`` or ``communication``."""
    phase: dict[str, Any]
    """The changed phase as :class:`Phase` fields (what ``--set phases=[{}, <this>, {}]`` takes)."""
    what: str
    """What changes, in words."""
    in_suite: bool
    """ρ ≥ :data:`RHO_GATE` was measured for it (docs/suite.md); False: measured and left out, or the
    paper's obstacle change kept beside the suite as its baseline."""

    def as_phase(self) -> Phase:
        """The changed phase as a :class:`Phase`."""
        return Phase.from_dict(self.phase)


_PERM10 = [1, 2, 3, 4, 5, 6, 7, 8, 9, 0]  # every symbol heard as the next one
# (scenario, name, the changed phase, what changes, in the suite): in_suite from the measured ρ (docs/suite.md)
_KINDS: list[tuple[str, str, dict[str, Any], str, bool]] = []
for _sc in ("navigation", "communication"):
    _KINDS += [
        (_sc, "obstacles", _paper_obstacles(_sc), "the paper's change: two hidden obstacles appear", False),
        (_sc, "rot90", {"action_map": "rot90"}, "every agent's move turned 90° counter-clockwise", True),
        (_sc, "rot180", {"action_map": "rot180"}, "every agent's move reversed", True),
        (_sc, "mirror_x", {"action_map": "mirror_x"}, "every agent's move mirrored in x", True),
    ]
_KINDS += [
    ("navigation", "rot90_one", {"action_map": ["rot90", "identity", "identity"]}, "agent 0's move turned 90°", True),
    (
        "navigation",
        "offset",
        {"landmark_obs_offset": [0.5, 0.5]},
        "landmarks observed 0.5 right and up of where they are",
        True,
    ),
    ("navigation", "disabled", {"disabled_agents": [0]}, "agent 0's actions stop having any effect", False),
    ("communication", "rot90_one", {"action_map": ["rot90", "identity"]}, "agent 0's move turned 90°", True),
    (
        "communication",
        "offset",
        {"landmark_obs_offset": [0.5, 0.5]},
        "landmarks observed 0.5 right and up of where they are",
        False,
    ),
    ("communication", "message_perm", {"message_permutation": _PERM10}, "every symbol heard as the next one", False),
    ("communication", "goal_perm", {"goal_permutation": [1, 2, 0]}, "colour c names landmark c + 1 (mod 3)", False),
]

CHANGE_KINDS: dict[tuple[str, str], ChangeKind] = {
    (sc, name): ChangeKind(name, sc, phase, what, keep) for sc, name, phase, what, keep in _KINDS
}
"""Every measured change kind, by ``(scenario, name)``."""


def change_kind(scenario: str, name: str) -> ChangeKind:
    """The kind ``name`` of ``scenario`` (ValueError naming the valid ones otherwise)."""
    base = scenario.removesuffix("-ns")
    if (base, name) not in CHANGE_KINDS:
        valid = [n for s, n in CHANGE_KINDS if s == base]
        raise ValueError(f"unknown change kind {name!r} for {base}; valid: {', '.join(valid)}")
    return CHANGE_KINDS[(base, name)]


def suite_kinds(scenario: str) -> list[ChangeKind]:
    """The kinds of ``scenario`` in the suite (ρ ≥ :data:`RHO_GATE`)."""
    return [k for (s, _), k in CHANGE_KINDS.items() if s == scenario.removesuffix("-ns") and k.in_suite]


def suite_phases(kind: ChangeKind) -> list[dict[str, Any]]:
    """A suite job's phases: the paper's world, the changed world, the paper's world."""
    return [{}, dict(kind.phase), {}]


def suite_schedule(kind: ChangeKind, scale: float = 1.0) -> Schedule:
    """The suite schedule of ``kind`` (change points times ``scale``)."""
    phases = tuple(Phase.from_dict(p) for p in suite_phases(kind))
    return Schedule(SUITE_CHANGE_POINTS[kind.scenario], phases).scaled(scale)
