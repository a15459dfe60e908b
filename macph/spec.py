"""The meeting point of the world and the learner: sizes only, no behaviour."""

from __future__ import annotations

from dataclasses import dataclass

MAX_EPISODE_LENGTH = 100_000
"""The longest episode a training takes (``episode_length``, or a third-party env's ``max_steps`` /
``max_cycles``): the loop acts on a stop signal and writes checkpoints only between episodes."""


def episode_length_refusal(value: int, what: str = "episode_length") -> str | None:
    """Why ``value`` cannot be an episode's length (None: it can): above :data:`MAX_EPISODE_LENGTH`."""
    if value <= MAX_EPISODE_LENGTH:
        return None
    return (
        f"{what}={value:,} is above the limit of {MAX_EPISODE_LENGTH:,} steps per episode: a training checkpoints "
        f"and acts on Ctrl-C or SIGTERM only between episodes, so one episode that long would hold both off for "
        f"hours; use a shorter episode (its time limit) instead"
    )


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
    act_spaces: tuple[str, ...] | None = None
    """Per agent, what its action slots are to the env: ``discrete`` (a categorical choice: the env takes the
    arg-max, so only a softmax head fits) or ``box`` (a bounded vector in ``[act_low, act_high]``, which the env
    takes as it is: a tanh head by default). None = the built-in worlds, whose heads take either MPE's soft
    vectors (a softmax head, the paper's) or MPE's continuous actions in ``[0, 1]`` (a tanh head)."""
    act_low: tuple[tuple[float, ...], ...] | None = None
    """Per agent, per action slot: the lower bound of a ``box`` agent's actions (0 on padded and ``discrete``
    slots). ``[N][act_dim]``; None = 0 everywhere (MPE's continuous actions, ``Box(0, 1)``)."""
    act_high: tuple[tuple[float, ...], ...] | None = None
    """Per agent, per action slot: the upper bound, as ``act_low``; None = 1 everywhere (``Box(0, 1)``)."""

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
        if self.act_spaces is not None:
            if len(self.act_spaces) != self.n_agents or any(k not in ("discrete", "box") for k in self.act_spaces):
                raise ValueError(
                    f"EnvSpec.act_spaces must name 'discrete' or 'box' for each of the {self.n_agents} agents, "
                    f"got {self.act_spaces}"
                )
        for name in ("act_low", "act_high"):
            rows = getattr(self, name)
            if rows is not None and (len(rows) != self.n_agents or any(len(r) != self.act_dim for r in rows)):
                raise ValueError(f"EnvSpec.{name} must be [n_agents={self.n_agents}][act_dim={self.act_dim}]")
        if (self.act_low is None) != (self.act_high is None):
            raise ValueError("EnvSpec.act_low and act_high come together")
        if self.act_low is not None and self.act_high is not None:
            for i, (lo, hi) in enumerate(zip(self.act_low, self.act_high)):
                if any(not (a <= b) for a, b in zip(lo, hi)):
                    raise ValueError(f"EnvSpec: agent {i}'s act_low must be <= act_high, got {lo} and {hi}")

    @property
    def act_dim(self) -> int:
        """Total size of one agent's (soft) action vector: the sum of the heads."""
        return sum(self.act_heads)

    def bounds(self, i: int) -> tuple[tuple[float, ...], tuple[float, ...]]:
        """Agent ``i``'s action bounds ``(low [act_dim], high [act_dim])`` (``Box(0, 1)`` when the spec has none)."""
        if self.act_low is None or self.act_high is None:
            return (0.0,) * self.act_dim, (1.0,) * self.act_dim
        return tuple(self.act_low[i]), tuple(self.act_high[i])
