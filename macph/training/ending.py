"""How a training's records meet its checkpoint: restoring one (:func:`restore_into`), ending a training that was
stopped or whose every run failed (:func:`end_stopped`), bringing a finished run's records in step (:func:`finish`).
Functions of a :class:`~macph.training.loop.Trainer` (its ``self``)."""

from __future__ import annotations

from typing import Any

from macph.rundir import DONE, DONE_WITH_FAILED_RUNS, FAILED, INTERRUPTED, SUMMARY, read_status
from macph.training.run_dir import recorded_episodes
from macph.training.state import missing_buffers_note, restore, signal_name
from macph.training.summary import write_summary

__all__ = ["end_stopped", "finish", "restore_into"]


def recorded(trainer: Any) -> tuple[Any, Any]:
    """A trainer's records so far: team returns ``[R, episodes_done]``, per-agent returns ``[R, episodes_done, N]``."""
    return trainer.returns[:, : trainer.state.episode], trainer.agent_returns[:, : trainer.state.episode]


def _names(trainer: Any) -> list[str]:
    from macph.training.run_dir import agent_names

    return agent_names(trainer.spec.n_agents, getattr(trainer.env, "describe", lambda: None)())


def restore_into(self: Any) -> None:
    """Restore a Trainer from its run directory's checkpoint: learner, replay (if saved), world, counters, returns,
    stopped runs, the adapt hook; a resume without replay buffers is recorded as inexact."""
    saved = self.dir.load()
    got = restore(saved, self.learner, self.buffer, self.env)
    self.state, self.env = got.loop, got.env if got.env is not None else self.env
    self.returns[:, : got.returns.shape[1]] = got.returns
    per_agent = saved.get("agent_returns", self.agent_returns[:, :0])  # older checkpoints lack it: NaN
    self.agent_returns[:, : per_agent.shape[1]] = per_agent
    self.failures.failed, self.logger.pending = got.failed, got.pending
    if self.adapt is not None:
        self.adapt.load_state_dict(saved.get("adapt"))
    if not self.readonly:  # the evaluation log after the checkpoint is rebuilt from the restored returns
        self.logger.rewrite(self.returns, self.state.episode, self.agent_returns)
    left = self.state.episode < self.cfg.episodes  # a finished run resumed trains nothing: not inexact
    if not got.buffers and self.state.steps > 0 and not self.readonly and left:
        self.log(missing_buffers_note(self.cfg))
        self.state.inexact_resumes.append(self.state.episode)


def finish(self: Any) -> str:
    """A restored training with nothing left to train: its records brought in step with its checkpoint where
    a failed write left them behind (returns, meta.json, summary.md); returns its status."""
    status = DONE if not self.failed else DONE_WITH_FAILED_RUNS
    if (
        recorded_episodes(self.out) != self.state.episode
        or read_status(self.out) != status
        or not (self.out / SUMMARY).exists()
    ):
        self.dir.write_returns(*recorded(self))
        self._write_meta(status)
        returns, per_agent = recorded(self)
        write_summary(self.out, self.cfg, returns, self.timer, self.failed, per_agent, _names(self))
    return DONE


def end_stopped(self: Any) -> str:
    """End a training that Ctrl-C interrupted (a checkpoint) or whose every run failed (none)."""
    if self.failures.all_failed:  # a failure, not an interruption; the last checkpoint (if any) is kept
        self.dir.write_returns(*recorded(self))
        self._write_meta(FAILED)
        self.log(f"error: every run stopped on non-finite values (see {self.out / 'meta.json'}); nothing to continue")
        return FAILED
    self.checkpoint()
    self._write_meta(INTERRUPTED)
    by = f" ({signal_name(self._stop)})" if self._stop is not None else ""
    self._stopped_cleanly = True
    self.log(
        f"interrupted{by} at episode {self.state.episode}; checkpoint written. Continue with: "
        f"macph train --resume {self.out}"
    )
    return INTERRUPTED
