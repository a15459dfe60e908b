"""Non-stationary third-party envs: ``ExternalVecEnv(..., phases=..., change_points=..., env_change=...)``.

``Bonus`` below is a hand-written ParallelEnv whose keyword argument ``bonus`` is a reward constant: every
step each agent receives ``bonus + action`` (its Discrete(3) action). So the phase a copy is in can be
read off the rewards: with phases ``[{}, {"bonus": 10}]`` and ``change_points=[3]`` episodes 0-2 pay
``1 + a`` per step and episodes 3, 4, ... pay ``10 + a``. The agents are never told (their observations
are the step count and a seeded draw only).
"""

from __future__ import annotations

import numpy as np
import pytest
from gymnasium import spaces
from pettingzoo import ParallelEnv

from macph.configs import ConfigError
from macph.envs.external import ExternalVecEnv
from macph.training.config import build_config

REF = "tests.envs.test_external_phases:Bonus"
BONUS = (1.0, 10.0, 100.0)
"""The bonus of phase k under :func:`set_bonus`."""


class Bonus(ParallelEnv):
    """Agents ``a``, ``b`` (and ``c`` when ``extra_agent``); each step agent i receives ``bonus + action_i``."""

    metadata = {"name": "bonus_v0", "render_modes": ["rgb_array"]}

    def __init__(
        self, bonus: float = 1.0, max_cycles: int = 4, extra_agent: bool = False, obs_size: int = 2, render_mode=None
    ) -> None:
        self.bonus = float(bonus)
        self.max_cycles = max_cycles
        self.possible_agents = ["a", "b", "c"] if extra_agent else ["a", "b"]
        self.agents: list[str] = []
        self.obs_size = obs_size
        self.render_mode = render_mode
        self.t = 0

    def observation_space(self, agent: str) -> spaces.Space:
        return spaces.Box(-np.inf, np.inf, (self.obs_size,), np.float32)

    def action_space(self, agent: str) -> spaces.Space:
        return spaces.Discrete(3)

    def _obs(self) -> dict:
        return {a: np.array([self.t, self.r0] + [0.0] * (self.obs_size - 2), np.float32) for a in self.agents}

    def reset(self, seed=None, options=None):
        self.t = 0
        self.r0 = float(np.random.default_rng(seed).random())
        self.agents = list(self.possible_agents)
        return self._obs(), {a: {} for a in self.agents}

    def step(self, actions):
        self.t += 1
        rew = {a: self.bonus + float(actions[a]) for a in self.agents}
        done = self.t >= self.max_cycles
        terms = {a: False for a in self.agents}
        truncs = {a: done for a in self.agents}
        obs = self._obs()
        infos = {a: {} for a in self.agents}
        if done:
            self.agents = []
        return obs, rew, terms, truncs, infos

    def render(self):
        return np.full((4, 6, 3), int(self.bonus) % 256, np.uint8)


CALLS: list[tuple[int, int]] = []
"""(id of the copy, phase) of every :func:`set_bonus` call."""


def set_bonus(env: Bonus, k: int) -> None:
    """An ``env_change`` callable: phase k pays ``BONUS[k]`` (absolute, whatever phase the copy was in)."""
    CALLS.append((id(env), k))
    env.bonus = BONUS[k]


def fail_in_phase_1(env: Bonus, k: int) -> None:
    if k == 1:
        raise RuntimeError("no phase 1 here")


def grow_obs(env: Bonus, k: int) -> None:
    env.obs_size = 2 + k


def _episode_rewards(env: ExternalVecEnv, episode: int, action: int = 0) -> np.ndarray:
    """Rewards ``[T, W, N]`` of an episode in which every agent plays ``action``."""
    env.reset(episode)
    act = np.zeros((env.num_worlds, env.n_agents, env.act_dim), np.float32)
    act[..., action] = 1.0
    out = []
    done = False
    while not done:
        _, r, done = env.step(act)
        out.append(r)
    return np.stack(out)


def test_rewards_change_exactly_at_the_change_point() -> None:
    env = ExternalVecEnv(
        REF, num_worlds=2, seed=0, env_kwargs={"max_cycles": 4}, phases=[{}, {"bonus": 10.0}], change_points=[3]
    )
    assert env.spec.episode_length == 4 and env.n_phases == 2
    first = env.envs
    for ep, bonus in ((0, 1.0), (1, 1.0), (2, 1.0), (3, 10.0), (4, 10.0)):
        r = _episode_rewards(env, ep, action=2)
        np.testing.assert_array_equal(r, np.full((4, 2, 2), bonus + 2, np.float32))
        assert env.phase_index == (ep >= 3)
        assert env.envs[0].max_cycles == 4  # phase k's copies are built with {**env_kwargs, **phases[k]}
        if ep == 2:
            assert env.envs is first  # no rebuild inside a phase
        if ep == 3:
            rebuilt = env.envs
            assert rebuilt[0] is not first[0]
    assert env.envs is rebuilt
    assert _episode_rewards(env, 0)[0, 0, 0] == 1.0  # back to phase 0 (an evaluation in an earlier phase)


def test_a_fresh_env_starts_in_the_phase_of_its_episode_and_seeds_do_not_depend_on_the_phase() -> None:
    """Resume: the phase follows from the episode index alone."""
    phased = ExternalVecEnv(REF, 2, seed=3, phases=[{}, {"bonus": 10.0}, {"bonus": 100.0}], change_points=[3, 5])
    assert _episode_rewards(phased, 7)[0, 0, 0] == 100.0 and phased.phase_index == 2
    assert _episode_rewards(phased, 4)[0, 0, 0] == 10.0
    plain = ExternalVecEnv(REF, 2, seed=3)
    np.testing.assert_array_equal(phased.reset(4), plain.reset(4))  # the same seeded episode
    # greedy evaluation: episode k's seeds, in the phase of phase_episode (None: stay in the current phase)
    np.testing.assert_array_equal(phased.reset_evaluation(1, phase_episode=0), plain.reset(1))
    assert phased.phase_index == 0
    phased.reset_evaluation(0, phase_episode=5)
    assert phased.phase_index == 2
    phased.reset_evaluation(1)
    assert phased.phase_index == 2
    d = phased.describe()
    assert d["change_points"] == [3, 5] and d["env_phases"] == [{}, {"bonus": 10.0}, {"bonus": 100.0}]


def test_env_change_callable_changes_every_copy_in_place() -> None:
    CALLS.clear()
    env = ExternalVecEnv(REF, 3, seed=0, env_change=f"{__name__}:set_bonus", change_points=[2, 4])
    copies = [id(e) for e in env.envs]
    assert CALLS[:3] == [(c, 0) for c in copies]  # phase 0 right after the build (then probes of phases 1, 2)
    for ep, bonus in ((0, 1.0), (1, 1.0), (2, 10.0), (3, 10.0), (4, 100.0), (5, 100.0)):
        n = len(CALLS)
        assert _episode_rewards(env, ep, action=1)[0, 0, 0] == bonus + 1
        assert len(CALLS) - n == (3 if ep in (2, 4) else 0)  # called on each copy at a phase start only
    assert [id(e) for e in env.envs] == copies  # never rebuilt
    assert env.describe()["env_change"] == f"{__name__}:set_bonus"
    fresh = ExternalVecEnv(REF, 1, seed=0, env_change=set_bonus, change_points=[2, 4])  # a callable works too
    assert _episode_rewards(fresh, 4)[0, 0, 0] == 100.0


def test_refusals() -> None:
    for kwargs, needle in (
        ({"phases": [{}], "change_points": [3]}, "give len"),
        ({"phases": [{}, {}, {}], "change_points": [3]}, "give len"),
        ({"change_points": [3]}, "need what changes"),
        ({"phases": [{}, {}], "change_points": [3], "env_change": set_bonus}, "exclude each other"),
        ({"phases": [{}, {}, {}], "change_points": [3, 3]}, "strictly increasing"),
        ({"phases": [{}, {"render_mode": "human"}], "change_points": [3]}, "render_mode"),
        ({"phases": [{}, {"extra_agent": True}], "change_points": [3]}, r"possible_agents \['a', 'b', 'c'\]"),
        ({"phases": [{}, {"obs_size": 3}], "change_points": [3]}, "spaces must stay the same"),
        ({"phases": [{}, {"colour": 3}], "change_points": [3]}, "colour"),  # the env's own TypeError, named
        ({"env_change": f"{__name__}:fail_in_phase_1", "change_points": [3]}, "no phase 1 here"),
        ({"env_change": f"{__name__}:grow_obs", "change_points": [3]}, "spaces must stay the same"),
        ({"env_change": f"{__name__}:nothing", "change_points": [3]}, "no attribute"),
    ):
        with pytest.raises(ConfigError, match=needle):
            ExternalVecEnv(REF, 2, seed=0, **kwargs)


def test_config_fields_for_a_non_stationary_env() -> None:
    over = {"env": REF, "episodes": 10, "change_points": [4], "env_phases": [{}, {"bonus": 10}]}
    cfg = build_config("maddpg", overrides=over)
    assert cfg.non_stationary and cfg.resolved_change_points == (4,) and cfg.episode_length == 4
    assert cfg.env_phases == ({}, {"bonus": 10})
    cfg = build_config("maddpg", overrides={**over, "env_phases": None, "env_change": f"{__name__}:set_bonus"})
    assert cfg.non_stationary and cfg.resolved_change_points == (4,)
    plain = build_config("maddpg", overrides={"env": REF, "episodes": 10})
    assert not plain.non_stationary and plain.resolved_change_points == ()
    # the built-in scenarios say what they said before
    assert not build_config("maddpg", "navigation").non_stationary
    ns = build_config("maddpg", "navigation-ns", overrides={"episodes": 70_000})
    assert ns.non_stationary and ns.resolved_change_points == (40_000, 60_000)
    # the phase 0 kwargs give the default episode length
    assert (
        build_config("maddpg", overrides={**over, "env_phases": [{"max_cycles": 6}, {"max_cycles": 6}]}).episode_length
        == 6
    )
    for more, needle in (
        ({"env_phases": [{}, {"bonus": 10}, {}]}, r"env_phases gives 3 phase\(s\) for change_points \[4\]"),
        ({"change_points": None}, "env_phases needs change_points"),
        ({"env_phases": None}, "change_points with env needs what changes"),
        ({"env_change": f"{__name__}:set_bonus"}, "exclude each other"),
        ({"env_phases": None, "env_change": "no_colon"}, "env_change must be 'module:callable'"),
        ({"env_phases": [{}, 3]}, r"env_phases\[1\] must be a mapping"),
        ({"env_phases": [{}, {"bonus": 1j}]}, "plain YAML"),
        ({"change_points": [12]}, "inside training"),
        ({"phases": [{}, {}]}, "phases is for the built-in -ns scenarios"),
    ):
        with pytest.raises(ConfigError, match=needle):
            build_config("maddpg", overrides={**over, **more})
    with pytest.raises(ConfigError, match="env_phases needs env"):
        build_config("maddpg", "navigation", overrides={"env_phases": [{}]})
