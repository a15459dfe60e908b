"""Actions are stored in the replay buffer after the next act call: they must not alias."""

import numpy as np

from macph.learner import Learner, make_preset
from macph.spec import EnvSpec


def test_act_returns_fresh_arrays():
    spec = EnvSpec(n_agents=3, obs_dim=18, act_heads=(5,))
    for preset in ("maddpg", "macph"):
        learner = Learner(make_preset(preset, hidden=8), spec, num_runs=2, seed=0)
        obs = np.random.default_rng(0).random((2, 3, 18), dtype=np.float32)
        a1 = learner.act(obs)
        c1 = a1.copy()
        a2 = learner.act(obs + 1)
        np.testing.assert_array_equal(a1, c1)
        assert not np.shares_memory(a1, a2)
