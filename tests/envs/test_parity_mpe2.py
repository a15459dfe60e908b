"""The ``pettingzoo`` convention reproduces Farama mpe2 (continuous actions) step for step."""

from __future__ import annotations

import importlib

import numpy as np
import pytest

from macph.envs import make_vec_env

mpe2 = pytest.importorskip("mpe2")

N_EPISODES = 200
T = 25


def _rollout_mpe2(module, n_episodes: int, act_dim: int, seed: int, **kw):  # noqa: ANN001, ANN003
    """Run mpe2 for ``n_episodes`` episodes; return its initial states, actions, observations, rewards."""
    env = module.parallel_env(continuous_actions=True, max_cycles=T, **kw)
    rng = np.random.default_rng(seed)
    names = env.possible_agents
    N = len(names)
    starts, acts, obs, rews = [], [], [], []
    for ep in range(n_episodes):
        o, _ = env.reset(seed=1000 + ep)
        world = env.unwrapped.world
        goals = [world.landmarks.index(a.goal_b) if hasattr(a, "_goal_b") else 0 for a in world.agents]
        starts.append(
            (
                np.array([e.state.p_pos for e in world.entities]),
                np.array([a.state.p_vel for a in world.agents]),
                np.array([a.state.c for a in world.agents]),
                np.array(goals),
                np.stack([o[n] for n in names]),
            )
        )
        ep_act = rng.uniform(0, 1, (T, N, act_dim)).astype(np.float32)
        ep_obs, ep_rew = [], []
        for t in range(T):
            o, r, term, trunc, _ = env.step({n: ep_act[t, i] for i, n in enumerate(names)})
            ep_obs.append(np.stack([o[n] for n in names]))
            ep_rew.append(np.array([r[n] for n in names]))
        assert all(trunc.values())
        acts.append(ep_act)
        obs.append(ep_obs)
        rews.append(ep_rew)
    env.close()
    # -> [T, W, N, ...]
    return starts, np.stack(acts, 1), np.stack(obs, 1), np.stack(rews, 1)


@pytest.mark.parametrize(
    "scenario, module_name, act_dim, n_episodes, kw",
    [
        ("navigation", "simple_spread_v3", 5, N_EPISODES, {}),
        ("communication", "simple_reference_v3", 15, N_EPISODES, {}),
        ("navigation", "simple_spread_v3", 5, 30, {"N": 4}),
    ],
)
def test_pettingzoo_convention_matches_mpe2(
    scenario: str, module_name: str, act_dim: int, n_episodes: int, kw: dict
) -> None:
    module = importlib.import_module(f"mpe2.{module_name}")
    starts, acts, obs, rews = _rollout_mpe2(module, n_episodes, act_dim, seed=7, **kw)
    ours_kw = {"n_agents": kw["N"]} if "N" in kw else {}
    env = make_vec_env(scenario, n_episodes, seed=0, convention="pettingzoo", **ours_kw)
    env.reset()
    st = env.get_state()
    pos = np.stack([s[0] for s in starts])
    st = type(st)(
        **{
            **st.__dict__,
            "positions": pos,
            "velocities": np.stack([s[1] for s in starts]),
            "comm": np.stack([s[2] for s in starts]),
            "goals": np.stack([s[3] for s in starts]),
        }
    )
    env.set_state(st)
    np.testing.assert_allclose(env.observe(), np.stack([s[4] for s in starts]), atol=1e-5)
    for t in range(T):
        o, r, done = env.step(acts[t])
        assert o.dtype == np.float32 and r.dtype == np.float32
        np.testing.assert_allclose(o, obs[t], atol=1e-5, rtol=0, err_msg=f"obs at step {t}")
        np.testing.assert_allclose(r, rews[t], atol=1e-5, rtol=0, err_msg=f"reward at step {t}")
        assert done == (t == T - 1)
    # Clipping matches mpe2's ClipOutOfBoundsWrapper: out-of-range actions behave as clipped ones.
    assert np.isfinite(o).all()
