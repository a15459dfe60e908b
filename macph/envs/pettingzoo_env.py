"""PettingZoo ``ParallelEnv`` over one world of any macph scenario (standard or non-stationary).

The episode index that selects the schedule's phase is the number of previous resets (or
``options={"episode": k}``), so a long-running env goes through the schedule's change points.
"""

from __future__ import annotations

from typing import Any

import numpy as np
from gymnasium import spaces
from pettingzoo import ParallelEnv

from .schedule import Schedule
from .vec_env import VecEnv, make_vec_env

__all__ = ["MacphParallelEnv", "parallel_env"]


class MacphParallelEnv(ParallelEnv):
    """One world of ``scenario`` as a PettingZoo parallel env (agents ``agent_0`` ... ``agent_{N-1}``).

    Actions: ``Box(0, 1, (act_dim,), float32)`` soft vectors (5, or 5 + 10 for communication).
    Observations: ``Box(-inf, inf, (obs_dim,), float32)``. Rewards follow the chosen convention
    (``mpe``: every agent gets the team reward). Episodes truncate after ``episode_length`` steps.
    """

    metadata = {"render_modes": ["rgb_array"], "name": "macph_v0", "is_parallelizable": True, "render_fps": 10}

    def __init__(
        self,
        scenario: str = "navigation",
        convention: str = "mpe",
        schedule: Schedule | None = None,
        seed: int = 0,
        render_mode: str | None = None,
        **scenario_kwargs: Any,
    ) -> None:
        if render_mode not in (None, "rgb_array"):
            raise ValueError(f"render_mode must be one of (None, 'rgb_array'), got {render_mode!r}")
        self.render_mode = render_mode
        self._args = (scenario, convention, schedule, scenario_kwargs)
        self._env: VecEnv = make_vec_env(scenario, 1, seed, convention, schedule, **dict(scenario_kwargs))
        n = self._env.n_agents
        self.possible_agents = [f"agent_{i}" for i in range(n)]
        self.agents: list[str] = []
        self.metadata = {**self.metadata, "name": f"macph_{scenario}_v0"}
        self._obs_space = spaces.Box(-np.inf, np.inf, (self._env.obs_dim,), np.float32)
        self._act_space = spaces.Box(0.0, 1.0, (self._env.act_dim,), np.float32)
        self.observation_spaces = {a: self._obs_space for a in self.possible_agents}
        self.action_spaces = {a: self._act_space for a in self.possible_agents}
        self._resets = 0

    def observation_space(self, agent: str) -> spaces.Space:
        return self.observation_spaces[agent]

    def action_space(self, agent: str) -> spaces.Space:
        return self.action_spaces[agent]

    @property
    def vec_env(self) -> VecEnv:
        """The underlying one-world :class:`VecEnv`."""
        return self._env

    def reset(
        self, seed: int | None = None, options: dict[str, Any] | None = None
    ) -> tuple[dict[str, np.ndarray], dict[str, dict]]:
        if seed is not None:
            scenario, convention, schedule, kw = self._args
            self._env = make_vec_env(scenario, 1, int(seed), convention, schedule, **dict(kw))
            for a in self.possible_agents:
                self.action_spaces[a].seed(int(seed))
        episode = self._resets
        if options and "episode" in options:
            episode = int(options["episode"])
        self._resets = episode + 1
        obs = self._env.reset(episode)[0]
        self.agents = self.possible_agents[:]
        infos = {a: {"phase": self._env.phase_index, "episode": episode} for a in self.agents}
        return {a: obs[i] for i, a in enumerate(self.agents)}, infos

    def step(self, actions: dict[str, np.ndarray]) -> tuple[dict, dict, dict, dict, dict]:
        if not self.agents:
            raise RuntimeError("step called after the episode ended: call reset()")
        act = np.zeros((1, self._env.n_agents, self._env.act_dim), dtype=np.float32)
        for i, a in enumerate(self.possible_agents):
            if a in actions:
                act[0, i] = np.asarray(actions[a], dtype=np.float32)
        obs, rew, done = self._env.step(act)
        agents = self.agents
        o = {a: obs[0, i] for i, a in enumerate(agents)}
        r = {a: float(rew[0, i]) for i, a in enumerate(agents)}
        term = {a: False for a in agents}
        trunc = {a: bool(done) for a in agents}
        info: dict[str, dict] = {a: {} for a in agents}
        if done:
            self.agents = []
        return o, r, term, trunc, info

    def state(self) -> np.ndarray:
        """All agents' observations concatenated, float32 ``[N * obs_dim]`` (as mpe2)."""
        return self._env.observe()[0].reshape(-1)

    def render(self) -> np.ndarray | None:
        if self.render_mode is None:
            return None
        from .render import render_world

        return render_world(self._env, 0)

    def close(self) -> None:
        pass


def parallel_env(**kwargs: Any) -> MacphParallelEnv:
    """Factory in PettingZoo style: ``parallel_env(scenario="navigation-ns", seed=0, ...)``."""
    return MacphParallelEnv(**kwargs)
