"""The per-episode hook through which the Trainer applies the responses to a change (:mod:`macph.adapt`).

With ``trigger = detector`` (:mod:`macph.adapt.detect`) no change point is read: each run's detector sees its
team return after every episode (:meth:`AdaptHook.on_episode_end`) and a run that alarms responds, alone, at the
start of the next episode (the library is refused: a detector does not say which world it is).

One :class:`AdaptHook` per training, built by :func:`make_hook` only when ``TrainConfig.adapt`` can ever respond
(``trigger != none``): otherwise the Trainer calls nothing here and trains bit for bit as before.

The Trainer calls :meth:`AdaptHook.on_episode` at the start of every episode (before the world resets into it)
and :meth:`AdaptHook.skip` before every update round. With ``trigger = oracle`` a response happens at the first
episode of each new phase of the schedule, for every run, each run with its own responses
(:class:`~macph.adapt.config.AdaptConfig`, one value or one per run):

1. with ``library``, the learner as it is is kept as the snapshot of the world that just ended; if the world
   that begins has a snapshot, that run's learner (networks, targets, Adam, exploration state) becomes it and
   steps 2-4 are not taken for the run (a known world is served at once);
2. ``reset``: the named networks drawn anew with a fresh Adam (:meth:`Learner.reinitialise_runs`);
3. ``explore``: APSN's σ back to σ_0;
4. ``warmup``: the run is not updated until ``learning_starts`` transitions were stored after the response;
5. ``replay = empty``: the run's replay forgets what it holds (:meth:`ReplayBuffer.forget`) and the run is not
   updated until it holds one batch (``batch_size`` transitions) again.

A run that waits (4, 5) is skipped by the update (:meth:`Learner.update`'s ``skip``): it acts and stores, its
learning state stays as it is. Worlds are known by their phase's settings: two phases with equal settings
(``Phase`` fields, or a third-party env's ``env_phases`` entry) are one world.
"""

from __future__ import annotations

from collections.abc import Callable
from typing import Any

import numpy as np
import torch

from macph.adapt.config import AdaptConfig
from macph.adapt.detect import make_detector

__all__ = ["AdaptHook", "make_hook", "world_ids"]


def world_ids(phases: tuple | list) -> list[int]:
    """Each phase's world: the index of the first phase with equal settings (``[0, 1, 0]`` for the suite)."""
    out: list[int] = []
    for k, ph in enumerate(phases):
        out.append(next(j for j in range(k + 1) if phases[j] == ph))
    return out


class AdaptHook:
    """The responses of ``cfg.adapt`` for a Trainer's ``learner`` and ``buffer`` (module docstring).

    Per-run state (saved in checkpoints, :meth:`state_dict`): ``steps_at`` ``[R]`` (the env step of the run's
    latest response), ``need`` ``[R]`` (transitions per run it must store after it before its next update), and
    the library's snapshots by world id."""

    def __init__(self, cfg: Any, learner: Any, buffer: Any, log: Callable[[str], None]) -> None:
        self.cfg, self.learner, self.buffer, self.log = cfg, learner, buffer, log
        acfg: AdaptConfig = cfg.adapt
        R = cfg.runs
        self.R = R
        self.per_run = acfg.for_runs(R)
        self.change_points = tuple(cfg.resolved_change_points)
        phases = cfg.resolved_phases if cfg.env is None else (cfg.env_phases or ())
        if not phases:  # env_change: every phase its own world
            phases = tuple(range(len(self.change_points) + 1))
        self.worlds = world_ids(list(phases))
        self.steps_at = np.zeros(R, dtype=np.int64)
        self.need = np.zeros(R, dtype=np.int64)
        self.library: dict[int, dict[str, Any]] = {}
        self.transitions_per_step = cfg.envs_per_run
        self.detector = make_detector(acfg.detect, R) if acfg.trigger == "detector" else None
        self.pending = np.zeros(R, dtype=bool)
        """Runs whose detector alarmed after the last episode: they respond at the start of the next."""

    # ------------------------------------------------------------------ the Trainer's calls

    def on_episode(self, episode: int, steps: int, events: list[dict[str, Any]]) -> None:
        """At the start of ``episode`` (``steps`` env steps so far): respond if a phase begins (oracle); each
        response is appended to ``events`` (``LoopState.adapt_events``, in ``meta.json``)."""
        if self.detector is not None:
            if self.pending.any():
                runs, self.pending = self.pending, np.zeros(self.R, dtype=bool)
                events.append(self.respond(episode, steps, -1, -1, runs))
            return
        if episode not in self.change_points:
            return
        phase = self.change_points.index(episode) + 1
        events.append(self.respond(episode, steps, self.worlds[phase - 1], self.worlds[phase]))

    def on_episode_end(self, episode: int, returns: np.ndarray) -> None:
        """After ``episode``: its team returns ``[R]`` go to the detector (trigger=detector); the runs that alarm
        respond at the next episode's start."""
        if self.detector is not None:
            self.pending |= self.detector.observe(returns)

    def skip(self, steps: int) -> np.ndarray | None:
        """Bool ``[R]``: the runs the update round at ``steps`` leaves as they are (still waiting for their data),
        or None when no run waits."""
        waiting = (steps - self.steps_at) * self.transitions_per_step < self.need
        return waiting if bool(waiting.any()) else None

    # ------------------------------------------------------------------ the responses

    def respond(
        self, episode: int, steps: int, old_world: int, new_world: int, runs: np.ndarray | None = None
    ) -> dict[str, Any]:
        """Apply the responses of the runs ``runs`` (bool ``[R]``; default every run) now (module docstring);
        returns the event as ``meta.json`` records it (``world`` -1: a detector's alarm, the world unknown)."""
        pr, learner = self.per_run, self.learner
        sel = np.ones(self.R, dtype=bool) if runs is None else np.asarray(runs, dtype=bool)
        library = np.array(pr["library"], dtype=bool) & sel
        if library.any():
            self.library[old_world] = learner.save_runs()
        known = library & (new_world in self.library)
        fresh = sel & ~known
        if known.any():
            learner.load_runs(self.library[new_world], torch.as_tensor(known))
        for parts, names in ((("actor", "critic"), ("all",)), (("actor",), ("actor",)), (("critic",), ("critic",))):
            mask = fresh & np.isin(np.array(pr["reset"]), names)
            if mask.any():
                learner.reinitialise_runs(torch.as_tensor(mask), parts, event=episode)
        explore = fresh & np.array(pr["explore"], dtype=bool)
        if explore.any():
            learner.exploration.reset_scale(torch.as_tensor(explore).to(learner.device))
        empty = sel & (np.array(pr["replay"]) == "empty")
        if empty.any():
            self.buffer.forget(empty)
        warm = fresh & np.array(pr["warmup"], dtype=bool)
        need = np.where(warm, self.cfg.learning_start_transitions, 0)
        need = np.maximum(need, np.where(empty, self.cfg.learner.batch_size, 0))
        responded = need > 0
        self.need = np.where(responded, need, self.need)
        self.steps_at = np.where(responded, steps, self.steps_at)
        return {
            "episode": int(episode),
            "world": int(new_world),
            "runs": [int(r) for r in np.flatnonzero(sel)],
            "restored": [int(r) for r in np.flatnonzero(known)],
            "reset": [pr["reset"][r] if fresh[r] else "none" for r in range(self.R)],
            "replay": [pr["replay"][r] if sel[r] else "keep" for r in range(self.R)],
            "explore": [bool(v) for v in explore],
            "warmup": [bool(v) for v in warm],
        }

    # ------------------------------------------------------------------ checkpoints

    def state_dict(self) -> dict[str, Any]:
        return {
            "steps_at": self.steps_at.copy(),
            "need": self.need.copy(),
            "library": self.library,
            "detector": None if self.detector is None else self.detector.state_dict(),
            "pending": self.pending.copy(),
        }

    def load_state_dict(self, sd: dict[str, Any] | None) -> None:
        if sd is None:  # a checkpoint written before the responses existed
            return
        self.steps_at = np.asarray(sd["steps_at"], dtype=np.int64).copy()
        self.need = np.asarray(sd["need"], dtype=np.int64).copy()
        self.library = {int(k): v for k, v in sd["library"].items()}
        if self.detector is not None and sd.get("detector") is not None:
            self.detector.load_state_dict(sd["detector"])
        self.pending = np.asarray(sd.get("pending", np.zeros(self.R, dtype=bool)), dtype=bool).copy()


def make_hook(cfg: Any, learner: Any, buffer: Any, log: Callable[[str], None]) -> AdaptHook | None:
    """The hook of ``cfg`` (a TrainConfig), or None when ``cfg.adapt`` never responds."""
    if not cfg.adapt.active:
        return None
    return AdaptHook(cfg, learner, buffer, log)
