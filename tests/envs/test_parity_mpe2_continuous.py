"""The built-in worlds' continuous mode against mpe2's ``continuous_actions=True``, closed loop: a tanh actor
(``learner.action=tanh``, its Gaussian exploration on) acts in our ``pettingzoo``-convention worlds, the very same
actions go to mpe2's, and observations and rewards agree to 1e-6 at every step (the open-loop uniform actions of
``test_parity_mpe2.py`` cover the world itself). The spec's bounds are mpe2's ``Box(0, 1)`` action spaces."""

from __future__ import annotations

import numpy as np
import pytest

from macph.envs import make_vec_env
from macph.learner import Learner, make_preset

from .test_parity_mpe2 import ATOL, T, mpe2_module

pytest.importorskip("mpe2")

EPISODES = 60


@pytest.mark.parametrize(
    "scenario, base, action",
    [("navigation", "simple_spread", "tanh"), ("communication", "simple_reference", ["tanh", "softmax"])],
)
def test_a_tanh_actor_acts_alike_in_our_worlds_and_mpe2s(scenario: str, base: str, action) -> None:
    module = mpe2_module(base)
    envs = [module.parallel_env(continuous_actions=True, max_cycles=T) for _ in range(EPISODES)]
    names = envs[0].possible_agents
    N = len(names)
    ours = make_vec_env(scenario, EPISODES, seed=0, convention="pettingzoo")
    for i, name in enumerate(names):  # the spec's bounds are mpe2's action spaces
        space = envs[0].action_space(name)
        lo, hi = ours.spec.bounds(i)
        assert space.shape == (ours.spec.act_dim,) and np.allclose(space.low, lo) and np.allclose(space.high, hi)
    learner = Learner(make_preset("maddpg", hidden=16, action=action, action_noise={"sigma": 0.3}), ours.spec, 1, 0)
    starts = []
    for w, env in enumerate(envs):
        env.reset(seed=2000 + w)
        world = env.unwrapped.world
        goals = [world.landmarks.index(a.goal_b) if hasattr(a, "_goal_b") else 0 for a in world.agents]
        starts.append(
            (
                np.array([e.state.p_pos for e in world.entities]),
                np.array([a.state.p_vel for a in world.agents]),
                np.array([a.state.c for a in world.agents]),
                np.array(goals),
            )
        )
    ours.reset()
    st = ours.get_state()
    st = type(st)(
        **{
            **st.__dict__,
            "positions": np.stack([s[0] for s in starts]),
            "velocities": np.stack([s[1] for s in starts]),
            "comm": np.stack([s[2] for s in starts]),
            "goals": np.stack([s[3] for s in starts]),
        }
    )
    ours.set_state(st)
    obs = ours.observe()
    clipped = 0
    for t in range(T):
        act = learner.act(obs[None])[0]  # [W, N, act_dim], in [0, 1] on tanh slots
        assert (act >= 0).all() and (act <= 1).all()
        clipped += int((act[..., :5] == 0).sum() + (act[..., :5] == 1).sum())
        obs, rew, _ = ours.step(act)
        for w, env in enumerate(envs):
            o, r, *_ = env.step({n: act[w, i] for i, n in enumerate(names)})
            np.testing.assert_allclose(obs[w], np.stack([o[n] for n in names]), atol=ATOL, rtol=0, err_msg=f"t={t}")
            np.testing.assert_allclose(rew[w], [r[n] for n in names], atol=ATOL, rtol=0, err_msg=f"t={t}")
    assert clipped > 0  # the exploration noise reached the bounds, where both clip alike
    for env in envs:
        env.close()
    assert N == ours.n_agents
