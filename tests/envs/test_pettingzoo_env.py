"""PettingZoo adapter: official API and seed tests, schedule by reset count, rendering."""

from __future__ import annotations

import numpy as np
import pytest
from pettingzoo.test import parallel_api_test, parallel_seed_test

from macph.envs import Phase, Schedule
from macph.envs.pettingzoo_env import MacphParallelEnv, parallel_env


@pytest.mark.parametrize("scenario", ["navigation", "communication", "navigation-ns", "communication-ns"])
def test_parallel_api(scenario: str) -> None:
    env = MacphParallelEnv(scenario)
    parallel_api_test(env, num_cycles=60)
    a = env.possible_agents[0]
    assert env.action_space(a).shape == ((5,) if scenario.startswith("navigation") else (15,))
    assert env.observation_space(a).shape == ((18,) if scenario.startswith("navigation") else (21,))
    assert env.action_space(a).low.min() == 0.0 and env.action_space(a).high.max() == 1.0


@pytest.mark.parametrize("scenario", ["navigation", "communication-ns"])
@pytest.mark.parametrize("convention", ["mpe", "pettingzoo"])
def test_parallel_seed(scenario: str, convention: str) -> None:
    parallel_seed_test(lambda: MacphParallelEnv(scenario, convention=convention))


def test_schedule_follows_reset_count() -> None:
    sched = Schedule((2, 3), (Phase(0), Phase(2), Phase(0)), seed=1)
    env = parallel_env(scenario="navigation-ns", schedule=sched)
    phases = [env.reset()[1]["agent_0"]["phase"] for _ in range(4)]
    assert phases == [0, 0, 1, 2]
    assert env.reset(options={"episode": 2})[1]["agent_0"]["phase"] == 1
    # Reseeding restarts the random stream but not the episode counter.
    assert env.reset(seed=3)[1]["agent_0"]["episode"] == 3


def test_truncation_after_25_steps_and_team_reward() -> None:
    env = MacphParallelEnv("navigation")
    env.reset(seed=0)
    for t in range(25):
        _, r, term, trunc, _ = env.step({a: env.action_space(a).sample() for a in env.agents})
        assert len(set(r.values())) == 1
        assert not any(term.values()) and all(trunc.values()) == (t == 24)
    assert env.agents == []


def test_render_rgb_array() -> None:
    env = MacphParallelEnv("communication", render_mode="rgb_array")
    env.reset(seed=0)
    frame = env.render()
    assert frame.shape == (400, 400, 3) and frame.dtype == np.uint8
    assert MacphParallelEnv("navigation").render() is None
