"""Batched MPE worlds (navigation, communication and their non-stationary variants), change-point
schedules, a PettingZoo adapter and headless rendering."""

from .core import CONVENTIONS, BatchedWorld, CounterRNG, PhysicsConfig
from .scenarios import Communication, Navigation
from .schedule import Phase, Schedule, paper_schedule
from .vec_env import SCENARIO_NAMES, VecEnv, WorldState, make_vec_env, original_view
from .vmas_env import is_vmas  # noqa: F401 - imported for its registration with envs.external (vmas: references)

__all__ = [
    "CONVENTIONS",
    "SCENARIO_NAMES",
    "BatchedWorld",
    "Communication",
    "CounterRNG",
    "Navigation",
    "Phase",
    "PhysicsConfig",
    "Schedule",
    "VecEnv",
    "WorldState",
    "make_vec_env",
    "original_view",
    "paper_schedule",
]
