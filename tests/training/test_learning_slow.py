"""Slow learning check (deselected by default; run with `make test-slow` or `pytest -m slow`).

MADDPG and MACPH on navigation must clearly beat a random policy after a short training: 5,000
episodes of 2 runs (learning starts after 1,024 episodes), a few minutes each on 2 cores.
"""

import numpy as np
import pytest

from macph.envs import make_vec_env
from macph.experiments.records import load_record
from macph.training import run_training

pytestmark = pytest.mark.slow


def random_policy_return(episodes=200, seed=123):
    """Mean team return of uniformly random soft actions (Gumbel-softmax samples of zero logits)."""
    env = make_vec_env("navigation", num_worlds=episodes, seed=seed)
    rng = np.random.default_rng(seed)
    env.reset(0)
    total = np.zeros(episodes)
    for _ in range(env.episode_length):
        g = -np.log(-np.log(rng.random((episodes, env.n_agents, env.act_dim))))
        act = np.exp(g) / np.exp(g).sum(-1, keepdims=True)
        _, rew, _ = env.step(act.astype(np.float32))
        total += rew.mean(axis=1)
    return float(total.mean())


@pytest.mark.parametrize("preset", ["maddpg", "macph"])
def test_learns_to_beat_a_random_policy(tmp_path, preset):
    baseline = random_policy_return()
    status, out = run_training(
        preset,
        "navigation",
        overrides={"runs": 2, "episodes": 5000, "eval_every": 250, "tensorboard": False},
        out=tmp_path / preset,
        progress=False,
    )
    assert status == "done"
    last = load_record(out).returns[:, -500:].mean()
    # random play scores about -150 per episode; a learned policy covers the landmarks
    assert last > baseline + 20, (last, baseline)
