"""``vmas:<scenario>``: one batched VMAS simulation for every world, VMAS's spaces converted, actions in the env's
units (continuous) or the arg-max (discrete), episodes that end at ``max_steps``, terminated worlds absorbing."""

from __future__ import annotations

import numpy as np
import pytest

from macph.configs import ConfigError
from macph.envs.external import ExternalVecEnv, make_external
from macph.envs.vmas_env import VmasVecEnv, is_vmas, to_gymnasium, vmas_scenario

vmas = pytest.importorskip("vmas")

T = 6


def make(W: int = 4, **kw) -> VmasVecEnv:
    env = make_external("vmas:balance", W, 3, env_kwargs={"max_steps": T, **kw})
    assert isinstance(env, VmasVecEnv) and isinstance(env, ExternalVecEnv)  # the trainer's third-party view
    return env


def test_names_and_the_factory() -> None:
    assert is_vmas("vmas:balance") and not is_vmas("mpe2.simple_spread_v4:parallel_env")
    assert vmas_scenario(" vmas:navigation ") == "navigation"
    with pytest.raises(ConfigError, match="vmas:<scenario>"):
        vmas_scenario("vmas:")


def test_old_gym_spaces_are_converted() -> None:
    import gym
    from gymnasium import spaces

    box = to_gymnasium(gym.spaces.Box(-1.0, 2.0, (3,), np.float32))
    assert isinstance(box, spaces.Box) and box.shape == (3,) and float(box.high[0]) == 2.0
    assert to_gymnasium(gym.spaces.Discrete(9)) == spaces.Discrete(9)
    d = to_gymnasium(gym.spaces.Dict({"b": gym.spaces.Discrete(2), "a": gym.spaces.Box(0, 1, (2,))}))
    assert isinstance(d, spaces.Dict) and spaces.flatdim(d) == 4
    t = to_gymnasium(gym.spaces.Tuple([gym.spaces.Discrete(3)]))
    assert isinstance(t, spaces.Tuple) and t[0] == spaces.Discrete(3)


def test_continuous_spec_is_vmas_spaces() -> None:
    env = make()
    raw = env.vmas
    assert raw.num_envs == 4  # one simulation for all worlds
    s = env.spec
    assert s.n_agents == raw.n_agents == 3 and s.act_spaces == ("box",) * 3 and s.episode_length == T
    for i, agent in enumerate(raw.agents):
        space = raw.get_agent_action_space(agent)
        assert s.act_low[i] == tuple(float(v) for v in space.low) and s.act_high[i] == tuple(
            float(v) for v in space.high
        )
    assert s.obs_dim == raw.observation_space.spaces[0].shape[0]
    assert env.describe()["agents"][0]["name"] == "agent_0"


def test_one_vmas_step_per_step_with_the_actions_in_env_units(monkeypatch) -> None:
    env = make()
    calls = []
    real = env.vmas.step

    def spy(actions):
        calls.append([a.clone() for a in actions])
        return real(actions)

    monkeypatch.setattr(env.vmas, "step", spy)
    obs = env.reset(0)
    assert obs.shape == (4, 3, env.obs_dim) and obs.dtype == np.float32
    act = np.random.default_rng(0).uniform(-1, 1, (4, 3, 2)).astype(np.float32)
    act[0, 0] = [3.0, -3.0]  # outside the box: clipped to it, never an error inside VMAS
    for t in range(T):
        obs, rew, done = env.step(act)
        assert rew.shape == (4, 3) and rew.dtype == np.float32 and done == (t == T - 1)
    assert len(calls) == T and all(c[i].shape == (4, 2) for c in calls for i in range(3))
    np.testing.assert_allclose(calls[0][1].numpy(), act[:, 1])
    np.testing.assert_allclose(calls[0][0][0].numpy(), [1.0, -1.0])
    with pytest.raises(RuntimeError, match="reset"):
        env.step(act)


def test_discrete_actions_are_the_argmax_of_the_flat_choice(monkeypatch) -> None:
    env = make_external("vmas:navigation", 3, 0, env_kwargs={"max_steps": T, "continuous_actions": False})
    assert env.spec.act_spaces == ("discrete",) * env.n_agents and env.spec.act_heads == (9,)
    got = []
    real = env.vmas.step
    monkeypatch.setattr(env.vmas, "step", lambda a: got.append([x.clone() for x in a]) or real(a))
    env.reset(0)
    act = np.zeros((3, env.n_agents, 9), np.float32)
    act[:, :, 4] = 0.9
    act[1, 0, 7] = 1.0
    env.step(act)
    assert got[0][0].tolist() == [4, 7, 4] and got[0][1].tolist() == [4, 4, 4]


def test_reset_is_seeded_per_episode() -> None:
    a, b = make(), make()
    np.testing.assert_array_equal(a.reset(5), b.reset(5))
    assert not np.array_equal(a.reset(5), a.reset(6))
    assert not np.array_equal(a.reset(5)[0], a.reset(5)[1])  # one seed, W different worlds
    np.testing.assert_array_equal(a.reset_evaluation(5), b.reset(5))


def test_the_episode_length_is_max_steps() -> None:
    assert make_external("vmas:balance", 2, 0, episode_length=9).spec.episode_length == 9  # passed as max_steps
    assert make_external("vmas:balance", 2, 0, episode_length=9).vmas.max_steps == 9
    with pytest.raises(ConfigError, match="max_steps"):
        make_external("vmas:balance", 2, 0)
    with pytest.raises(ConfigError, match="differs"):
        make_external("vmas:balance", 2, 0, episode_length=5, env_kwargs={"max_steps": 6})
    with pytest.raises(ConfigError, match="multidiscrete"):
        make_external("vmas:balance", 2, 0, env_kwargs={"max_steps": 6, "multidiscrete_actions": True})
    with pytest.raises(ConfigError, match="non-stationary"):
        make_external("vmas:balance", 2, 0, env_kwargs={"max_steps": 6}, change_points=[3], phases=[{}, {}])


def test_a_terminated_world_is_absorbing_until_the_episode_ends(monkeypatch) -> None:
    import torch

    env = make(W=3)
    real = env.vmas.step
    steps = []

    def step(actions):
        obs, rew, term, trunc, info = real(actions)
        steps.append(1)
        term = term.clone()
        term[1] = len(steps) == 2  # world 1 terminates at the second step only (VMAS's flag is per step)
        return obs, [r + 1.0 for r in rew], term, trunc, info

    monkeypatch.setattr(env.vmas, "step", step)
    env.reset(0)
    act = np.zeros((3, 3, 2), np.float32)
    env.step(act)
    o2, r2, _ = env.step(act)
    assert env.last_dones[1].tolist() == [1, 1, 1] and env.last_dones[[0, 2]].sum() == 0
    o3, r3, _ = env.step(act)
    assert (r3[1] == 0).all() and (r3[0] != 0).all()  # after the termination: reward 0
    np.testing.assert_array_equal(o3[1], o2[1])  # and its last observation held
    assert env.last_dones[1].tolist() == [1, 1, 1]  # until the next reset
    env.reset(1)
    assert env.last_dones.sum() == 0 and not bool(torch.any(env._done_world))


def test_team_reward_is_the_mean_over_agents() -> None:
    own, team = make(W=2), make(W=2)
    team.reward = "team"
    act = np.full((2, 3, 2), 0.3, np.float32)
    own.reset(0)
    team.reset(0)
    r_own, r_team = own.step(act)[1], team.step(act)[1]
    np.testing.assert_allclose(r_team, np.repeat(r_own.mean(axis=1, keepdims=True), 3, axis=1), rtol=1e-6)
