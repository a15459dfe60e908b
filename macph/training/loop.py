"""The training loop: R independent runs of one preset, in lockstep, over a batched world.

One world per run; every tensor carries the run axis first. The learner never sees the schedule:
phase changes happen inside ``env.reset(episode)`` at episode boundaries, for all runs at once.

Run directory (the run's record)::

    config.yaml     resolved TrainConfig (its record; change points resolved)
    meta.json       versions, seeds, spec, status (running / done / interrupted / failed runs)
    returns.npy     float32 [R, episodes_done]: team return per run per episode
    agent_returns.npy  float32 [R, episodes_done, N]: each agent's summed reward per run per episode
    evals.csv       one row per evaluation point: episode, mean and per-run returns, greedy returns
    checkpoint.pt   latest checkpoint (and checkpoint.pt.prev, the one before)
    tb/             TensorBoard events
    curve.png       training curve (drawn by the CLI and the runner: macph.experiments.plots.draw_run_curve)
"""

from __future__ import annotations

import sys
import time
import weakref
from collections.abc import Callable
from pathlib import Path

import numpy as np

from macph.provenance import environment
from macph.rundir import (  # noqa: E402 - the run-directory format, one owner
    DONE,
    DONE_WITH_FAILED_RUNS,
    PAUSED,
    RUNNING,
)
from macph.training.config import (
    TrainConfig,
)
from macph.training.ending import end_stopped, finish, recorded, restore_into
from macph.training.evaluation import evaluation_point, greedy_returns
from macph.training.health import RunFailures
from macph.training.logger import RunLogger
from macph.training.parts import build_parts, make_env, resolve_device  # noqa: F401 - make_env, resolve_device: re-exported
from macph.training.run_dir import (  # noqa: F401 - SEED_DERIVATION: re-exported
    SEED_DERIVATION,
    RunDirectory,
    agent_names,
    recorded_episodes,
)
from macph.training.state import (
    LoopState,
    StopNow,
    payload,
    progress,
    stopped_again_message,
)
from macph.training.summary import write_summary

TIMED_PHASES = ("world", "acting", "buffer_add", "update", "logging")
"""Wall-clock split of the loop kept in ``Trainer.timer`` (seconds; update includes sampling and priorities)."""


def agent_names_of(trainer: Trainer) -> list[str]:
    """The names of a trainer's agents, as ``meta.json`` records them (their teams: :mod:`macph.metrics.teams`)."""
    return agent_names(trainer.spec.n_agents, getattr(trainer.env, "describe", lambda: None)())


def _log_through(trainer: Trainer) -> Callable[[str], None]:
    """``trainer.log`` through a weak reference: no reference cycle (the run directory's lock goes when the
    trainer does), and a replaced ``trainer.log`` is the one called."""
    me = weakref.ref(trainer)

    def log(msg: str) -> None:
        live = me()
        assert live is not None  # RunFailures is used only through its live Trainer
        live.log(msg)

    return log


class Trainer:
    """Trains ``cfg.runs`` runs of ``cfg.preset`` in lockstep (the paper's Algorithm 1 batched over runs) and
    keeps the run directory up to date through :class:`RunDirectory`, :class:`RunLogger` and :class:`RunFailures`."""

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
        self.out, self.readonly, self.progress = Path(out_dir), readonly, progress
        self.log = log or (lambda msg: print(msg, file=sys.stderr))
        # what the parts refuse (a phase the scenario cannot have, a learner option) leaves nothing behind
        cfg, self.env, self.learner, self.buffer, self.adapt = build_parts(cfg, self.log, readonly)
        self.cfg, self.spec = cfg, self.env.spec
        self.dir = RunDirectory(self.out, cfg, self.log, lock, readonly)
        try:  # a training that cannot start gives its lock back at once (not when it is garbage)
            self._set_up(self.dir.claim(resume, overwrite))
        except BaseException:
            self.dir.release()
            raise

    def _set_up(self, resume: bool) -> None:
        """The records of a claimed run directory (restored from its checkpoint when ``resume``)."""
        cfg, spec = self.cfg, self.spec
        self.state = LoopState()
        self.returns = np.full((cfg.runs, cfg.episodes), np.nan, dtype=np.float32)
        self.agent_returns = np.full((cfg.runs, cfg.episodes, spec.n_agents), np.nan, dtype=np.float32)
        self.failures = RunFailures(cfg.runs, self.dir, _log_through(self))
        self._stop: int | None = None  # the signal (SIGINT, SIGTERM) that asked to stop at the next episode
        self._stopped_cleanly = False  # the interrupted training's checkpoint is written and said so
        self._stopping_now = False  # a second signal stops the training at once (a third changes nothing)
        self.logger = RunLogger(
            self.out, cfg.runs, spec.n_agents, cfg.eval_every, cfg.tensorboard, agent_names_of(self)
        )
        self.timer: dict[str, float] = dict.fromkeys(TIMED_PHASES, 0.0)
        self._environment = environment()  # lock digest and installed packages, once per process
        if resume:
            self._restore()
        else:
            self._write_meta(RUNNING)

    @property
    def failed(self) -> dict[int, str]:
        """Stopped runs: run -> why (:class:`RunFailures`)."""
        return self.failures.failed

    def release(self) -> None:
        """Give up the run directory's lock (also happens when the process ends)."""
        self.dir.release()

    def _write_meta(self, status: str) -> None:
        info = getattr(self.env, "describe", lambda: None)()  # a third-party env's agents and spaces
        fns = self.learner._fns
        update = {"compiled": fns.compiled, "compile_seconds": round(fns.compile_seconds, 2), "fallback": fns.fallback}
        self.dir.write_meta(status, vars(self.state).copy(), self.failed, self.spec, self._environment, info, update)

    def checkpoint(self) -> None:
        """Write the whole training state atomically, then the records that mirror it."""
        adapt = None if self.adapt is None else self.adapt.state_dict()
        self.dir.save(
            {**payload(self), "agent_returns": self.agent_returns[:, : self.state.episode].copy(), "adapt": adapt}
        )
        self.dir.write_returns(*recorded(self))
        self._write_meta(RUNNING)

    _restore = restore_into  # the records meet the checkpoint (macph.training.ending)
    finish = finish
    _stopped = end_stopped

    def _request_stop(self, signum: int) -> None:
        """A stop signal (Ctrl-C, SIGTERM): stop at the next episode boundary; a second one stops at once (one
        after the stop is complete changes nothing: the training is ending)."""
        if self._stopped_cleanly or self._stopping_now:
            return
        if self._stop is not None:
            self._stopping_now = True
            raise StopNow(signum)
        self._stop = signum

    def train(self, until: int | None = None) -> str:
        """Train until ``cfg.episodes`` (or stop early at episode ``until`` with a checkpoint).

        Returns the status: done, interrupted (Ctrl-C or SIGTERM: a checkpoint at the episode boundary), paused
        (``until`` reached) or failed (no run left). A second stop signal raises :class:`StopNow` at once
        (after one line saying so): the last complete checkpoint is kept, and no temporary file. A training
        that fails (a write that failed, a second signal) gives its lock back before it raises."""
        try:
            return self._train(until)
        except BaseException:
            self.release()
            raise

    def _train(self, until: int | None) -> str:
        cfg = self.cfg
        try:
            with progress(self.progress, cfg.episodes, self.state.episode, self._request_stop) as bar:
                while self.state.episode < (cfg.episodes if until is None else min(until, cfg.episodes)):
                    if self.failures.all_failed or self._stop is not None:
                        return self._stopped()
                    self._episode()
                    self._after_episode(bar)
        except StopNow as exc:
            self.log(stopped_again_message(exc.signum, self.out))
            exc.reported = True
            raise
        finally:
            self.logger.close()
        if self.state.episode < cfg.episodes:
            self.checkpoint()
            self._write_meta(PAUSED)
            return PAUSED
        self._write_meta(DONE if not self.failed else DONE_WITH_FAILED_RUNS)
        returns, per_agent = recorded(self)
        write_summary(self.out, cfg, returns, self.timer, self.failed, per_agent, agent_names_of(self))
        return DONE  # curve.png is drawn by the callers above this layer (plots.draw_run_curve)

    def _episode(self) -> None:
        """One episode of every run in lockstep: act, step, store, and update every ``update_every`` steps."""
        cfg, env, learner, buffer, timer, clock = (
            self.cfg,
            self.env,
            self.learner,
            self.buffer,
            self.timer,
            time.perf_counter,
        )
        R, E, N = cfg.runs, cfg.envs_per_run, self.spec.n_agents
        ep = self.state.episode
        ep_ret, agent_ret = np.zeros(R, dtype=np.float64), np.zeros((R, N), dtype=np.float64)
        t0 = clock()
        if self.adapt is not None:  # a response to a change, before the world enters the episode
            self.adapt.on_episode(ep, self.state.steps, self.state.adapt_events)
        obs = env.reset(ep)
        learner.reset_noise()
        t1 = clock()
        timer["world"] += t1 - t0
        for _ in range(cfg.episode_length):
            act = learner.act(obs if E == 1 else obs.reshape(R, E, N, -1)).reshape(R * E, N, -1)
            self.failures.check_actions(act, self.state.where())
            t2 = clock()
            next_obs, rew, _ = env.step(act)
            dones = env.last_dones  # [W, N] per-agent terminal flags (zeros for the built-in worlds)
            t3 = clock()
            # one transition per run per add: E adds per lockstep step
            o, a, r_, o2, d = (x.reshape(R, E, *x.shape[1:]) for x in (obs, act, rew, next_obs, dones))
            for e in range(E):
                buffer.add(o[:, e], a[:, e], r_[:, e], o2[:, e], d[:, e])
            ep_ret += r_.mean(axis=(1, 2))
            agent_ret += r_.mean(axis=1)  # [R, N]: the mean over a run's E worlds
            obs = next_obs
            t4 = clock()
            timer["acting"] += t2 - t1
            timer["world"] += t3 - t2
            timer["buffer_add"] += t4 - t3
            t1 = t4
            self.state.steps += 1
            if self.state.steps % cfg.update_every == 0 and len(buffer) >= cfg.learning_start_transitions:
                # PER's β, annealed linearly from beta0 to 1 over the training's steps
                beta = cfg.learner.replay.beta_at(self.state.steps / max(1, cfg.total_steps))
                skip = None if self.adapt is None else self.adapt.skip(self.state.steps)
                for _ in range(cfg.updates_per_round if skip is None or not skip.all() else 0):
                    stats = learner.update(buffer, beta, skip)
                    self.state.updates += 1
                    self.failures.check_update(stats, self.state.where())
                    self.logger.collect(stats)
                t1 = clock()
                timer["update"] += t1 - t4
        self.returns[:, ep], self.agent_returns[:, ep] = ep_ret, agent_ret
        self.returns[list(self.failed), ep] = self.agent_returns[list(self.failed), ep] = np.nan
        if self.adapt is not None:  # a detector reads the episode's returns
            self.adapt.on_episode_end(ep, self.returns[:, ep])

    def _after_episode(self, bar) -> None:  # noqa: ANN001 - a tqdm bar or None
        """Count the episode; evaluate, checkpoint and show progress at their cadences."""
        t5 = time.perf_counter()
        cfg = self.cfg
        self.state.episode += 1
        ep = self.state.episode
        if ep % cfg.eval_every == 0:
            evaluation_point(self, ep, bar)
        if ep % cfg.checkpoint_every == 0 or ep == cfg.episodes:
            self.checkpoint()
        if bar is not None:
            bar.update(1)
        self.timer["logging"] += time.perf_counter() - t5

    def greedy_returns(self, episodes: int, phase_episode: int | None = None) -> np.ndarray:
        """Mean team return per run of ``episodes`` greedy (noise-free) episodes, in the phase of
        ``phase_episode`` (default: the current episode). Uses its own world so training is untouched."""
        ep_idx = self.state.episode if phase_episode is None else phase_episode
        return greedy_returns(self.cfg, self.learner, episodes, ep_idx, make_env)
