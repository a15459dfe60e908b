"""A tiny end-to-end learning check: a one-step cooperative game every preset must solve quickly."""

from __future__ import annotations

import numpy as np
import pytest

from macph.learner import Learner, make_preset
from macph.spec import EnvSpec

SPEC = EnvSpec(n_agents=2, obs_dim=4, act_heads=(3,))


@pytest.mark.parametrize("name", ["maddpg", "ddpg", "matd3", "macph", "macph-td3"])
def test_one_step_game_is_learned(name):
    """Team reward = mean over agents of the probability put on action 1 (done = 1: y = r).

    Greedy action probability on action 1 must rise well above the initial ~1/3 within 150 updates.
    """
    from macph.buffers.replay import make_buffer

    R, Bsz = 2, 64
    cfg = make_preset(name, batch_size=Bsz, replay={"capacity": 512, "recent": 16})
    L = Learner(cfg, SPEC, R, seed=0)
    buf = make_buffer(cfg.replay, R, SPEC.n_agents, SPEC.obs_dim, SPEC.act_dim, seed=0)
    rng = np.random.default_rng(0)
    ones = np.ones((R, SPEC.n_agents), np.float32)
    test_obs = rng.standard_normal((R, 32, SPEC.n_agents, SPEC.obs_dim)).astype(np.float32)
    start = L.act(test_obs, explore=False)[..., 1].mean()
    for _ in range(150):
        for _ in range(4):
            L.reset_noise()
            obs = rng.standard_normal((R, SPEC.n_agents, SPEC.obs_dim)).astype(np.float32)
            act = L.act(obs)
            team = act[..., 1].mean(axis=-1, keepdims=True) * ones
            buf.add(obs, act, team, obs, ones)
        if len(buf) >= Bsz:
            stats = L.update(buf, 0.4)
            assert stats["finite"].all()
    end = L.act(test_obs, explore=False)[..., 1]
    assert start < 0.5
    assert end.mean() > 0.8, f"{name}: greedy P(action 1) {end.mean():.2f}"
