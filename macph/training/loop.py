"""The training loop: R independent runs of one preset, in lockstep, over a batched world.

One world per run; every tensor carries the run axis first. The learner never sees the schedule:
phase changes happen inside ``env.reset(episode)`` at episode boundaries, for all runs at once.

Run directory (the run's record)::

    config.yaml     resolved TrainConfig (its record; change points resolved)
    meta.json       versions, seeds, spec, status (running / done / interrupted / failed runs)
    returns.npy     float32 [R, episodes_done]: team return per run per episode
    evals.csv       one row per evaluation point: episode, mean and per-run returns, greedy returns
    checkpoint.pt   latest checkpoint (and checkpoint.pt.prev, the one before)
    tb/             TensorBoard events
    curve.png       training curve (drawn by the CLI and the runner: macph.experiments.plots.draw_run_curve)
"""

from __future__ import annotations

import math
import pickle
import signal
import sys
import time
from collections.abc import Callable
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import numpy as np
import torch

from macph.buffers import make_buffer
from macph.configs import to_dict
from macph.envs import make_vec_env
from macph.envs.external import ExternalVecEnv
from macph.envs.schedule import Schedule, paper_schedule
from macph.learner import Learner
from macph.learner.learner import action_mask
from macph.provenance import environment
from macph.rundir import (  # noqa: E402 - the run-directory format, one owner
    DONE,
    DONE_WITH_FAILED_RUNS,
    FAILED,
    INTERRUPTED,
    PAUSED,
    RUNNING,
    SUMMARY,
)
from macph.training.checkpoint import atomic_write_bytes
from macph.training.config import (
    TrainConfig,
    replace,
)
from macph.training.evaluation import greedy_returns
from macph.training.logger import RunLogger
from macph.training.memory import check_memory
from macph.training.run_dir import SEED_DERIVATION, RunDirectory  # noqa: F401 - SEED_DERIVATION: re-exported
from macph.training.summary import summary_text

TIMED_PHASES = ("world", "acting", "buffer_add", "update", "logging")
"""Wall-clock split of the loop kept in ``Trainer.timer`` (seconds; update includes sampling and priorities)."""


@dataclass
class LoopState:
    """Counters of a training, saved in checkpoints."""

    episode: int = 0
    """Episodes completed per run."""
    steps: int = 0
    """Env steps completed per run."""
    updates: int = 0
    """Updates done (each trains every agent of every run once)."""


def make_env(cfg: TrainConfig, num_worlds: int | None = None, seed: int | None = None, **external: Any):
    """The batched world for ``cfg`` (one world per run unless ``num_worlds`` says otherwise): a
    :class:`~macph.envs.vec_env.VecEnv`, or with ``cfg.env`` an :class:`~macph.envs.external.ExternalVecEnv`
    (``external``: its ``render_mode``, ``render_world``, ``log``)."""
    if cfg.env is not None:
        return ExternalVecEnv(
            cfg.env,
            num_worlds=cfg.runs * cfg.envs_per_run if num_worlds is None else num_worlds,
            seed=cfg.seed if seed is None else seed,
            episode_length=cfg.episode_length,
            env_kwargs=cfg.env_kwargs,
            reward=cfg.reward,
            **external,
        )
    kwargs: dict[str, Any] = {}
    if cfg.base_scenario == "navigation":
        kwargs["n_agents"] = cfg.n_agents
    if cfg.non_stationary:
        # the paper's phases (none, two obstacles, none); more change points keep alternating
        paper = paper_schedule(cfg.scenario, seed=0)
        cps = cfg.resolved_change_points
        phases = tuple(paper.phases[0] if k % 2 == 0 else paper.phases[1] for k in range(len(cps) + 1))
        kwargs["schedule"] = Schedule(cps, phases, paper.seed)
    return make_vec_env(
        cfg.scenario,
        num_worlds=cfg.runs * cfg.envs_per_run if num_worlds is None else num_worlds,
        seed=cfg.seed if seed is None else seed,
        convention=cfg.convention,
        episode_length=cfg.episode_length,
        **kwargs,
    )


class Trainer:
    """Trains ``cfg.runs`` runs of ``cfg.preset`` and keeps the run directory up to date."""

    def __init__(
        self,
        cfg: TrainConfig,
        out_dir: str | Path,
        *,
        resume: bool = False,
        overwrite: bool = False,
        progress: bool = True,
        log: Callable[[str], None] | None = None,
        lock: bool = True,
        readonly: bool = False,
    ) -> None:
        self.out = Path(out_dir)
        self.readonly = readonly
        """Restore only (eval, render): never write to the run directory."""
        self.progress = progress
        self.log = log or (lambda msg: print(msg, file=sys.stderr))
        if cfg.non_stationary and cfg.change_points is None:
            cfg = replace(cfg, change_points=cfg.resolved_change_points)
        self.cfg = cfg
        # a third-party env is built (and its spaces checked) before anything is created: its sizes
        # are only known from it. Then refuse what cannot fit, before anything is created.
        external = make_env(cfg, log=self.log) if cfg.env is not None else None
        if external is not None:  # padded actions and a shared actor: refused here, not in the learner
            action_mask(external.spec, cfg.runs, cfg.learner.agent_groups(external.spec.n_agents))
        check_memory(cfg, None if external is None else external.spec)
        torch.set_num_threads(cfg.threads)
        self.dir = RunDirectory(self.out, cfg, self.log, lock, readonly)
        resume = self.dir.claim(resume, overwrite)
        self.env = make_env(cfg) if external is None else external
        self.spec = self.env.spec
        self.learner = Learner(cfg.learner, self.spec, cfg.runs, seed=cfg.seed)
        self.buffer = make_buffer(
            cfg.learner.replay,
            cfg.runs,
            self.spec.n_agents,
            self.spec.obs_dim,
            self.spec.act_dim,
            seed=cfg.seed,
            groups=cfg.learner.agent_groups(self.spec.n_agents),
        )
        self.state = LoopState()
        self.returns = np.full((cfg.runs, cfg.episodes), np.nan, dtype=np.float32)
        self.failed: dict[int, str] = {}
        self._stats: dict[str, list[np.ndarray]] = {}
        self._stop = False
        self.logger = RunLogger(self.out, cfg.runs, self.spec.n_agents, cfg.eval_every, cfg.tensorboard)
        self.timer: dict[str, float] = dict.fromkeys(TIMED_PHASES, 0.0)
        self._environment = environment()  # lock digest and installed packages, once per process
        if resume:
            self._restore()
        else:
            self._write_meta(RUNNING)

    # ------------------------------------------------------------------ run directory and checkpoints
    def release(self) -> None:
        """Give up the run directory's lock (also happens when the process ends)."""
        self.dir.release()

    def _write_meta(self, status: str) -> None:
        describe = getattr(self.env, "describe", None)  # a third-party env's agents and spaces
        self.dir.write_meta(
            status, vars(self.state).copy(), self.failed, self.spec, self._environment, describe() if describe else None
        )

    def _write_returns(self) -> None:
        self.dir.write_returns(self.returns[:, : self.state.episode])

    def checkpoint(self) -> None:
        """Write the whole training state atomically, then the records that mirror it."""
        self.dir.save(
            {
                "config": to_dict(self.cfg),
                "loop": vars(self.state).copy(),
                "learner": self.learner.state_dict(),
                # a third-party env is rebuilt from the config (it may not pickle; episodes start with a seeded reset)
                "env": {"external": self.cfg.env} if isinstance(self.env, ExternalVecEnv) else pickle.dumps(self.env),
                "buffer": self.buffer.state_dict() if self.cfg.save_buffers else None,
                "returns": self.returns[:, : self.state.episode].copy(),
                "failed": dict(self.failed),
                "stats": self._stats,
            }
        )
        self._write_returns()
        self._write_meta(RUNNING)

    def _restore(self) -> None:
        state = self.dir.load()
        self.state = LoopState(**state["loop"])
        self.learner.load_state_dict(state["learner"])
        if isinstance(state["env"], (bytes, bytearray)):  # a built-in world, pickled; else rebuilt from the config
            self.env = pickle.loads(state["env"])
        if state["buffer"] is not None:
            self.buffer.load_state_dict(state["buffer"])
        elif self.state.steps > 0 and not self.readonly:
            starts = self.cfg.learning_start_transitions
            self.log(
                f"note: the checkpoint holds no replay buffers (save_buffers=false): learning pauses until "
                f"{starts:,} new transitions per run ({-(-starts // self.cfg.episode_length):,} episodes) are stored; "
                f"--set save_buffers=true makes resume exact"
            )
        done = state["returns"]
        self.returns[:, : done.shape[1]] = done
        self.failed = {int(k): v for k, v in state["failed"].items()}
        self._stats = state.get("stats", {})
        # the evaluation log after the checkpoint is rebuilt from the restored returns (a training only)
        if not self.readonly:
            self.logger.rewrite(self.returns, self.state.episode)

    # ------------------------------------------------------------------ training
    def _request_stop(self, signum, frame) -> None:  # noqa: ARG002 - signal handler signature
        if self._stop:  # a second Ctrl-C stops at once
            raise KeyboardInterrupt
        self._stop = True

    def train(self, until: int | None = None) -> str:
        """Train until ``cfg.episodes`` (or stop early at episode ``until`` with a checkpoint).

        Returns the status: done, interrupted (Ctrl-C) or paused (``until`` reached)."""
        cfg = self.cfg
        old_handler = signal.signal(signal.SIGINT, self._request_stop)
        bar = None
        if self.progress:
            from tqdm import tqdm

            bar = tqdm(total=cfg.episodes, initial=self.state.episode, unit="ep", dynamic_ncols=True, file=sys.stderr)
        try:
            status = self._loop(bar, cfg.episodes if until is None else min(until, cfg.episodes))
        finally:
            signal.signal(signal.SIGINT, old_handler)
            if bar is not None:
                bar.close()
            self.logger.close()
        return status

    def _loop(self, bar, until: int) -> str:
        cfg, env, learner, buffer = self.cfg, self.env, self.learner, self.buffer
        R, E, N = cfg.runs, cfg.envs_per_run, self.spec.n_agents
        ep_ret = np.zeros(R, dtype=np.float64)
        starts = cfg.learning_start_transitions
        timer = self.timer
        clock = time.perf_counter
        while self.state.episode < until:
            if self._stop and len(self.failed) == cfg.runs:
                # every run diverged: a failure, not an interruption; the last checkpoint (if any) is kept
                self._write_returns()
                self._write_meta(FAILED)
                self.log(
                    f"error: every run stopped on non-finite values (see {self.out / 'meta.json'}); nothing to continue"
                )
                return FAILED
            if self._stop:
                self.checkpoint()
                self._write_meta(INTERRUPTED)
                self.log(
                    f"interrupted at episode {self.state.episode}; checkpoint written. "
                    f"Continue with: macph train --resume {self.out}"
                )
                return INTERRUPTED
            ep = self.state.episode
            t0 = clock()
            obs = env.reset(ep)
            learner.reset_noise()
            ep_ret[:] = 0.0
            t1 = clock()
            timer["world"] += t1 - t0
            for _ in range(cfg.episode_length):
                act = learner.act(obs if E == 1 else obs.reshape(R, E, N, -1))
                if E > 1:
                    act = act.reshape(R * E, N, -1)
                if not np.isfinite(act).all():
                    self._fail_runs(~np.isfinite(act.reshape(R, -1)).all(axis=1), "actions")
                if self.failed:
                    act.reshape(R, E, N, -1)[list(self.failed)] = 0.0
                t2 = clock()
                next_obs, rew, _ = env.step(act)
                dones = env.last_dones  # [W, N] per-agent terminal flags (zeros for the built-in worlds)
                t3 = clock()
                if E == 1:
                    buffer.add(obs, act, rew, next_obs, dones)
                    ep_ret += rew.mean(axis=1)
                else:  # one transition per run per add: E adds per lockstep step
                    o, a, r_, o2, d = (x.reshape(R, E, *x.shape[1:]) for x in (obs, act, rew, next_obs, dones))
                    for e in range(E):
                        buffer.add(o[:, e], a[:, e], r_[:, e], o2[:, e], d[:, e])
                    ep_ret += r_.mean(axis=(1, 2))
                obs = next_obs
                t4 = clock()
                timer["acting"] += t2 - t1
                timer["world"] += t3 - t2
                timer["buffer_add"] += t4 - t3
                t1 = t4
                self.state.steps += 1
                if self.state.steps % cfg.update_every == 0 and len(buffer) >= starts:
                    beta = self._beta()
                    for _ in range(cfg.updates_per_round):
                        stats = learner.update(buffer, beta)
                        self.state.updates += 1
                        self._collect(stats)
                    t1 = clock()
                    timer["update"] += t1 - t4
            t5 = clock()
            self.returns[:, ep] = ep_ret
            if self.failed:
                self.returns[list(self.failed), ep] = np.nan
            self.state.episode = ep + 1
            if self.state.episode % cfg.eval_every == 0:
                self._evaluate()
            if self.state.episode % cfg.checkpoint_every == 0 or self.state.episode == cfg.episodes:
                self.checkpoint()
            if bar is not None:
                bar.update(1)
                if self.state.episode % cfg.eval_every == 0:
                    bar.set_postfix(eval=f"{self._last_eval:.2f}", refresh=False)
            timer["logging"] += clock() - t5
        if self.state.episode < cfg.episodes:
            self.checkpoint()
            self._write_meta(PAUSED)
            return PAUSED
        self._finish()
        return DONE

    def _beta(self) -> float:
        """PER's β, annealed linearly from beta0 to 1 over the training's steps."""
        return self.cfg.learner.replay.beta_at(self.state.steps / max(1, self.cfg.total_steps))

    def _collect(self, stats: dict[str, torch.Tensor]) -> None:
        finite = stats.get("finite")
        if finite is not None and not bool(finite.all()):
            bad_runs = ~finite.detach().cpu().numpy().astype(bool)
            for r in np.flatnonzero(bad_runs):
                bad = [k for k, v in stats.items() if k != "finite" and not torch.isfinite(v[r]).all()]
                self._fail_runs(np.arange(self.cfg.runs) == r, ", ".join(bad) or "parameters")
        for k, v in stats.items():
            if k == "finite":
                continue
            self._stats.setdefault(k, []).append(v.detach().float().cpu().numpy())

    def _fail_runs(self, mask: np.ndarray, what: str) -> None:
        """Stop the runs in ``mask`` (non-finite ``what``): message, last good checkpoint kept."""
        for r in map(int, np.flatnonzero(mask)):
            if r in self.failed:
                continue
            msg = f"non-finite {what} at step {self.state.steps} (episode {self.state.episode}, update {self.state.updates})"
            self.failed[r] = msg
            kept = self._keep_last_good(r)
            where = f"its last good state is kept as {kept.name}" if kept else "it had no checkpoint yet"
            others = "the other runs go on" if len(self.failed) < self.cfg.runs else "no run is left"
            self.log(f"error: run {r} stopped: {msg}; {where}; {others}")

    def _keep_last_good(self, run: int) -> Path | None:
        kept = self.dir.keep_copy_of_checkpoint(f"checkpoint.run{run}-last-good.pt")
        if len(self.failed) == self.cfg.runs:
            self._stop = True
        return kept

    @property
    def _last_eval(self) -> float:
        ep = self.state.episode
        block = self.returns[:, max(0, ep - self.cfg.eval_every) : ep]
        with np.errstate(all="ignore"):
            return float(np.nanmean(block)) if np.isfinite(block).any() else math.nan

    def _evaluate(self) -> None:
        ep = self.state.episode
        block = self.returns[:, ep - self.cfg.eval_every : ep]
        with np.errstate(all="ignore"):
            per_run = block.mean(axis=1)
        greedy = self.greedy_returns(self.cfg.greedy_eval_episodes) if self.cfg.greedy_eval_episodes else None
        self.logger.append(ep, per_run, greedy)
        self.logger.tensorboard(ep, per_run, greedy, self.buffer.stats(), self._stats)
        self._stats = {}

    def greedy_returns(self, episodes: int, phase_episode: int | None = None) -> np.ndarray:
        """Mean team return per run of ``episodes`` greedy (noise-free) episodes, in the phase of
        ``phase_episode`` (default: the current episode). Uses its own world so training is untouched."""
        ep_idx = self.state.episode if phase_episode is None else phase_episode
        return greedy_returns(self.cfg, self.learner, episodes, ep_idx, make_env)

    def _finish(self) -> None:
        status = DONE if not self.failed else DONE_WITH_FAILED_RUNS
        self._write_meta(status)
        self.write_summary()  # curve.png is drawn by the callers above this layer (plots.draw_run_curve)

    def write_summary(self) -> Path:
        """A short human-readable summary of the run (summary.md; numbers from macph.metrics)."""
        path = self.out / SUMMARY
        text = summary_text(self.cfg, self.returns[:, : self.state.episode], self.timer, self.failed)
        atomic_write_bytes(path, text.encode())
        return path
