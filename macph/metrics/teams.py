"""Teams of agents and their returns (pure numpy, no torch).

A *team* is the agents whose names share the part before the last ``_``: PettingZoo's convention
(``adversary_0``, ``adversary_1`` -> ``adversary``; ``agent_0`` -> ``agent``). The built-in scenarios name
their agents ``agent_0 .. agent_{N-1}``: one team. A name without ``_`` (or with nothing before it) is a
team of its own name.

Per-agent returns are ``[R, E, N]``: agent i's summed episode reward per run per episode
(``agent_returns.npy``); a team's return is the mean over its agents, ``[R, E]``.
"""

from __future__ import annotations

from collections.abc import Sequence

import numpy as np

from macph.metrics.curves import eval_points

__all__ = ["default_agent_names", "team_of", "teams", "team_returns", "team_scores"]


def default_agent_names(n_agents: int) -> list[str]:
    """The built-in scenarios' agent names: ``agent_0 .. agent_{N-1}`` (one team)."""
    return [f"agent_{i}" for i in range(n_agents)]


def team_of(agent: str) -> str:
    """The team of an agent: its name before the last ``_`` (the whole name when there is none)."""
    head, sep, _ = str(agent).rpartition("_")
    return head if sep and head else str(agent)


def teams(agents: Sequence[str]) -> dict[str, list[int]]:
    """Team name -> indices of its agents, teams in order of their first agent."""
    out: dict[str, list[int]] = {}
    for i, name in enumerate(agents):
        out.setdefault(team_of(name), []).append(i)
    return out


def team_returns(agent_returns: np.ndarray, agents: Sequence[str]) -> dict[str, np.ndarray]:
    """Each team's return ``[R, E]`` (float64): the mean over its agents of ``agent_returns [R, E, N]``."""
    arr = np.asarray(agent_returns, dtype=np.float64)
    if arr.ndim != 3 or arr.shape[2] != len(agents):
        raise ValueError(f"agent returns must be [runs, episodes, {len(agents)} agents], got shape {arr.shape}")
    return {team: arr[:, :, idx].mean(axis=2) for team, idx in teams(agents).items()}


def team_scores(
    agent_returns: np.ndarray, agents: Sequence[str], every: int, window: int, start: int = 0
) -> dict[str, np.ndarray]:
    """Each team's per-run final-window mean ``[R]``: the mean of the last ``window`` evaluation points (blocks
    of ``every`` episodes, counted from episode ``start``, e.g. the last change point) of its team return.

    Raises:
        ValueError: if fewer than ``window`` points are recorded after ``start``.
    """
    out = {}
    for team, ret in team_returns(agent_returns, agents).items():
        pts = eval_points(ret[:, start:], every)
        if window < 1 or pts.shape[1] < window:
            raise ValueError(f"team {team}: needs M={window} points of {every} episodes, has {pts.shape[1]}")
        out[team] = pts[:, -window:].mean(axis=1)
    return out
