"""Evaluation points of a training: block means of its returns, and greedy (noise-free) evaluation of a learner,
in worlds of its own so training is untouched."""

from __future__ import annotations

import math
from typing import Any

import numpy as np

from macph.learner import Learner
from macph.training.config import TrainConfig

__all__ = ["GREEDY_SEED_OFFSET", "block_means", "evaluation_point", "greedy_returns"]

GREEDY_SEED_OFFSET = 7_919
"""The evaluation worlds are seeded ``cfg.seed + 7919``: the same episodes at every evaluation point."""


def greedy_returns(cfg: TrainConfig, learner: Learner, episodes: int, episode_index: int, make_env) -> np.ndarray:  # noqa: ANN001
    """Mean team return per run ``[R]`` of ``episodes`` greedy episodes in the phase of ``episode_index``.

    ``make_env(cfg, num_worlds, seed)`` builds the worlds (the training's own builder)."""
    env = make_env(cfg, num_worlds=cfg.runs, seed=cfg.seed + GREEDY_SEED_OFFSET)
    # a third-party env: its k-th evaluation episode is seeded as its episode k, in the phase of episode_index
    reset_evaluation = getattr(env, "reset_evaluation", None)
    total = np.zeros(cfg.runs)
    for k in range(episodes):
        obs = env.reset(episode_index) if reset_evaluation is None else reset_evaluation(k, episode_index)
        for _ in range(cfg.episode_length):
            obs, rew, _ = env.step(learner.act(obs, explore=False))
            total += rew.mean(axis=1)
    return total / episodes


def block_means(returns: np.ndarray, episode: int, every: int) -> np.ndarray:
    """Each run's mean team return over the ``every`` training episodes before ``episode``, ``[R]``
    (an evaluation point; NaN for a stopped run)."""
    with np.errstate(all="ignore"):
        return returns[:, max(0, episode - every) : episode].mean(axis=1)


def evaluation_point(trainer: Any, episode: int, bar: Any) -> None:
    """The evaluation point of a :class:`~macph.training.loop.Trainer` at ``episode``: each run's mean return over
    the last ``eval_every`` episodes and, with ``greedy_eval_episodes``, greedy returns, to ``evals.csv`` and
    TensorBoard (its logger) and to the progress bar ``bar`` (or None)."""
    cfg = trainer.cfg
    per_run = block_means(trainer.returns, episode, cfg.eval_every)
    greedy = trainer.greedy_returns(cfg.greedy_eval_episodes) if cfg.greedy_eval_episodes else None
    block = trainer.agent_returns[:, max(0, episode - cfg.eval_every) : episode]  # [R, eval_every, N]
    trainer.logger.append(episode, per_run, greedy, block)
    trainer.logger.tensorboard(episode, per_run, greedy, trainer.buffer.stats(), block)
    if bar is not None:
        with np.errstate(all="ignore"):
            shown = float(np.nanmean(per_run)) if np.isfinite(per_run).any() else math.nan
        fns = getattr(trainer.learner, "_fns", None)
        extra = {"compile": f"{fns.compile_seconds:.0f}s"} if fns is not None and fns.compiled else {}
        bar.set_postfix(eval=f"{shown:.2f}", **extra, refresh=False)
