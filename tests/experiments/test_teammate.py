"""The teammate change's policies (macph.experiments.teammate)."""

import numpy as np

from macph.envs import make_vec_env
from macph.envs.reference import NoopPolicy, RandomPolicy
from macph.experiments.teammate import Swapped


def test_swapped_takes_one_agents_actions_from_the_partner():
    env = make_vec_env("navigation", 4, 0)
    obs = env.reset(0)
    team, partner = NoopPolicy(), RandomPolicy(seed=3)
    a = Swapped(team, partner, agent=1).act(env, obs)
    ref = RandomPolicy(seed=3).act(env, obs)  # the partner's draw at this step
    assert a.shape == (4, 3, env.act_dim)
    np.testing.assert_array_equal(a[:, 1], ref[:, 1])
    assert not a[:, 0].any() and not a[:, 2].any()  # the others act as the team (no-op)
