"""The meeting point of the world and the learner: sizes only, no behaviour."""

from __future__ import annotations

from dataclasses import dataclass


@dataclass(frozen=True)
class EnvSpec:
    """Shapes a learner needs to know about a (batched) multi-agent environment."""

    n_agents: int
    """Number of learning agents N."""
    obs_dim: int
    """Observation size per agent (the same for every agent)."""
    act_heads: tuple[int, ...]
    """Sizes of the categorical action heads per agent, e.g. ``(5,)`` to move or ``(5, 10)`` to move and say."""
    episode_length: int = 25
    """Steps per episode (the time limit; MPE never terminates on its own)."""

    @property
    def act_dim(self) -> int:
        """Total size of one agent's (soft) action vector: the sum of the heads."""
        return sum(self.act_heads)
