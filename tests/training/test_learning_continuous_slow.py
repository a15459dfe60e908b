"""Slow learning checks of continuous actions and VMAS worlds (docs/design-choices.md; deselected by default;
``pytest -m slow``): through the CLI, a continuous-control PettingZoo env (mpe2 simple_spread with
``continuous_actions=True``, ``Box(0, 1, (5,))``) and a VMAS scenario (``vmas:simple_spread``, ``Box(-1, 1, (2,))``)
each learn clearly better than uniformly random actions: every run's greedy return beats the random policy's mean by
more than 2.5 (mpe2) or 15 (VMAS).

Measured with these commands on a busy 2-core machine (2026-12-18, twice, the same greedy returns): mpe2
continuous, 2 runs x 1,500 episodes, 80 s: greedy -20.1 (runs -20.0, -20.2) against random -26.2; VMAS
simple_spread, 2 runs x 400 episodes x 8 worlds per run, 55 s: greedy -115.8 (runs -112.4, -119.3) against random
-140.7 (random: the mean of 200 episodes, :func:`random_return`).
"""

from __future__ import annotations

import os
import subprocess
import sys
from pathlib import Path

import pytest

from macph.envs.external import random_returns
from macph.training import evaluate_run

pytestmark = pytest.mark.slow

ROOT = Path(__file__).resolve().parents[2]


def random_return(env: str, env_kwargs: dict, steps: int, episodes: int = 200, seed: int = 123) -> float:
    """The mean return of actions drawn uniformly from each agent's box (:func:`random_returns`)."""
    return float(random_returns(env, episodes, seed, episode_length=steps, env_kwargs=env_kwargs).mean())


def train(out: Path, *args: str) -> None:
    cmd = [sys.executable, "-m", "macph.cli", "train", "--preset", "maddpg", "--out", str(out), "--runs", "2", *args]
    env = {**os.environ, "PYTHONPATH": os.pathsep.join([str(ROOT), os.environ.get("PYTHONPATH", "")])}
    got = subprocess.run(cmd, capture_output=True, text=True, env=env, timeout=3600)
    assert got.returncode == 0, got.stderr[-2000:]


def test_a_continuous_pettingzoo_env_learns_better_than_random(tmp_path: Path) -> None:
    env, kw = "mpe2.simple_spread_v4:parallel_env", {"continuous_actions": True}
    pytest.importorskip("mpe2")
    train(
        tmp_path / "mpe2",
        *("--env", env, "--set", "env_kwargs.continuous_actions=true", "--episodes", "1500"),
        *("--set", "learning_starts=2500", "--set", "update_every=25", "--set", "learner.batch_size=256"),
        *("--set", "tensorboard=false", "--set", "eval_every=100"),
    )
    baseline = random_return(env, kw, 25)
    learned = evaluate_run(tmp_path / "mpe2", episodes=50)["per_run"]
    print(f"mpe2 simple_spread continuous: greedy {learned} vs random {baseline:.2f}")
    assert (learned > baseline + 2.5).all()


def test_a_vmas_scenario_learns_better_than_random(tmp_path: Path) -> None:
    """vmas:simple_spread (3 agents, max_steps 25), 2 runs x 400 episodes of 8 worlds per run."""
    pytest.importorskip("vmas")
    env, kw = "vmas:simple_spread", {"max_steps": 25}
    train(
        tmp_path / "vmas",
        *("--env", env, "--set", "env_kwargs.max_steps=25", "--episodes", "400", "--set", "envs_per_run=8"),
        *("--set", "learning_starts=2500", "--set", "update_every=25", "--set", "updates_per_round=4"),
        *("--set", "learner.batch_size=256", "--set", "tensorboard=false", "--set", "eval_every=40"),
    )
    baseline = random_return(env, kw, 25)
    learned = evaluate_run(tmp_path / "vmas", episodes=20)["per_run"]
    print(f"vmas simple_spread: greedy {learned} vs random {baseline:.2f}")
    assert (learned > baseline + 15).all()
