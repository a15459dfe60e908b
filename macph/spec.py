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
    act_mask: tuple[tuple[bool, ...], ...] | None = None
    """Per agent, per action slot: True = a real action, False = padding (a third-party env whose agents
    have fewer actions than the largest; the learner gives padded slots probability exactly 0).
    ``[N][act_dim]``; None = every slot of every agent is real (the built-in scenarios)."""

    def __post_init__(self) -> None:
        if self.act_mask is not None:
            rows = self.act_mask
            if len(rows) != self.n_agents or any(len(r) != self.act_dim for r in rows):
                raise ValueError(
                    f"EnvSpec.act_mask must be [n_agents={self.n_agents}][act_dim={self.act_dim}], "
                    f"got {[len(r) for r in rows]}"
                )
            if not all(any(r) for r in rows):
                raise ValueError("EnvSpec.act_mask: every agent needs at least one real action slot")

    @property
    def act_dim(self) -> int:
        """Total size of one agent's (soft) action vector: the sum of the heads."""
        return sum(self.act_heads)
