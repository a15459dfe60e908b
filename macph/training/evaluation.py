"""Greedy (noise-free) evaluation of a learner, in worlds of its own so training is untouched."""

from __future__ import annotations

import numpy as np

from macph.learner import Learner
from macph.training.config import TrainConfig

__all__ = ["GREEDY_SEED_OFFSET", "greedy_returns"]

GREEDY_SEED_OFFSET = 7_919
"""The evaluation worlds are seeded ``cfg.seed + 7919``: the same episodes at every evaluation point."""


def greedy_returns(cfg: TrainConfig, learner: Learner, episodes: int, episode_index: int, make_env) -> np.ndarray:  # noqa: ANN001
    """Mean team return per run ``[R]`` of ``episodes`` greedy episodes in the phase of ``episode_index``.

    ``make_env(cfg, num_worlds, seed)`` builds the worlds (the training's own builder)."""
    env = make_env(cfg, num_worlds=cfg.runs, seed=cfg.seed + GREEDY_SEED_OFFSET)
    # a third-party env has no phases: its k-th evaluation episode is its episode k of the evaluation seed
    reset_evaluation = getattr(env, "reset_evaluation", None)
    total = np.zeros(cfg.runs)
    for k in range(episodes):
        obs = env.reset(episode_index) if reset_evaluation is None else reset_evaluation(k)
        for _ in range(cfg.episode_length):
            obs, rew, _ = env.step(learner.act(obs, explore=False))
            total += rew.mean(axis=1)
    return total / episodes
