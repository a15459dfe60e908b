"""The one batch type every replay buffer returns and the learner consumes."""

from __future__ import annotations

from dataclasses import dataclass

import torch


@dataclass(frozen=True)
class Batch:
    """One minibatch per (run, learning agent), all float32 on the learner's device.

    Shapes use R runs, N agents, B batch size. Learning agent i of run r draws its own B
    transitions; each carries the joint observation/action of all N agents (for centralised critics).

    - ``obs``, ``next_obs``: ``[R, N, B, N, obs_dim]`` (dim 1 = the learning agent whose batch it is,
      dim 3 = the agent the observation belongs to)
    - ``act``: ``[R, N, B, N, act_dim]``
    - ``rew``, ``done``: ``[R, N, B]`` (the learning agent's own reward and done flag)
    - ``weights``: ``[R, N, B]`` importance-sampling weights (ones for uniform replay and for
      the recent-transition part of a composite batch)
    - ``indices``: ``[R, N, B]`` int64 storage slots, to hand back to ``update_priorities``

    From a buffer with ``groups = 1`` (parameter sharing) every learning agent's batch is the run's
    one draw: ``obs``, ``act``, ``next_obs``, ``weights`` and ``indices`` are broadcast views along
    dim 1 (read ``x[:, 0]``), while ``rew`` and ``done`` hold each agent's own values at those slots.
    """

    obs: torch.Tensor
    act: torch.Tensor
    rew: torch.Tensor
    next_obs: torch.Tensor
    done: torch.Tensor
    weights: torch.Tensor
    indices: torch.Tensor
