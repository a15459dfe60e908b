"""Replay buffers batched over runs: uniform, prioritised (sum-tree) and composite (CERB).

Build one with ``make_buffer(cfg, num_runs, n_agents, obs_dim, act_dim, seed)``; every buffer
returns the same ``Batch`` type (``batch.py``).
"""

from .batch import Batch
from .config import ReplayConfig, ReplayKind
from .replay import CompositeReplay, PrioritisedReplay, ReplayBuffer, UniformReplay, make_buffer
from .sumtree import SumTree

__all__ = [
    "Batch",
    "CompositeReplay",
    "PrioritisedReplay",
    "ReplayBuffer",
    "ReplayConfig",
    "ReplayKind",
    "SumTree",
    "UniformReplay",
    "make_buffer",
]
