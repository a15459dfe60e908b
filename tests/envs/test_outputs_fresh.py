"""The training loop keeps obs from one step as the next transition's obs: outputs must not alias."""

import numpy as np
import pytest

from macph.envs import make_vec_env


@pytest.mark.parametrize("scenario", ["navigation", "communication-ns"])
def test_step_outputs_are_not_overwritten_by_the_next_step(scenario):
    env = make_vec_env(scenario, 3, 0)
    rng = np.random.default_rng(1)
    o0 = env.reset(0)
    c0 = o0.copy()
    o1, r1, _ = env.step(rng.random((3, env.n_agents, env.act_dim), dtype=np.float32))
    c1, cr1 = o1.copy(), r1.copy()
    o2, r2, _ = env.step(rng.random((3, env.n_agents, env.act_dim), dtype=np.float32))
    np.testing.assert_array_equal(o0, c0)
    np.testing.assert_array_equal(o1, c1)
    np.testing.assert_array_equal(r1, cr1)
    assert not np.shares_memory(o1, o2) and not np.shares_memory(r1, r2)
