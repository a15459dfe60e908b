"""A pickled world (as in checkpoints) continues exactly like the original."""

import pickle

import numpy as np
import pytest

from macph.envs import make_vec_env


@pytest.mark.parametrize("scenario", ["navigation", "communication-ns"])
def test_pickled_env_continues_identically(scenario):
    env = make_vec_env(scenario, num_worlds=3, seed=4)
    rng = np.random.default_rng(0)
    env.reset(0)
    for _ in range(7):
        env.step(rng.random((3, env.n_agents, env.act_dim), dtype=np.float32))
    copy = pickle.loads(pickle.dumps(env))
    acts = rng.random((30, 3, env.n_agents, env.act_dim), dtype=np.float32)
    for ep in (0, 25_000):
        a, b = env.reset(ep), copy.reset(ep)
        np.testing.assert_array_equal(a, b)
        for t in range(env.episode_length):
            (oa, ra, _), (ob, rb, _) = env.step(acts[t]), copy.step(acts[t])
            np.testing.assert_array_equal(oa, ob)
            np.testing.assert_array_equal(ra, rb)
