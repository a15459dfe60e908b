"""What a training checkpoint holds besides the file format (:mod:`macph.training.checkpoint`): the loop's
counters and the payload composed from the trainer's parts, and the progress bar with Ctrl-C handling."""

from __future__ import annotations

import contextlib
import pickle
import signal
import sys
import threading
from collections.abc import Callable, Iterator
from dataclasses import dataclass, field
from typing import Any

import numpy as np

from macph.configs import to_dict
from macph.envs.external import ExternalVecEnv
from macph.envs.vec_env import WorldState
from macph.provenance import code_revision
from macph.rundir import has_checkpoint

__all__ = [
    "STOP_SIGNALS",
    "LoopState",
    "Restored",
    "StopNow",
    "last_stop_signal",
    "missing_buffers_note",
    "payload",
    "progress",
    "restore",
    "signal_name",
    "stopped_again_message",
]

STOP_SIGNALS = (signal.SIGINT, signal.SIGTERM)
"""The signals that stop a training cleanly: Ctrl-C, and what schedulers, ``timeout``, Docker and Slurm send."""


class StopNow(KeyboardInterrupt):
    """A second stop signal during a training: it stops at once (its writes remove their temporary files,
    the last complete checkpoint stays). ``reported``: the trainer already said so."""

    def __init__(self, signum: int) -> None:
        super().__init__(signal_name(signum))
        self.signum = signum
        self.reported = False


def signal_name(signum: int) -> str:
    """``SIGTERM`` for 15, ..."""
    try:
        return signal.Signals(signum).name
    except ValueError:
        return f"signal {signum}"


def stopped_again_message(signum: int, out: Any) -> str:
    """The line a second stop signal ends a training with: the last complete checkpoint is kept, or, before the
    first one, there is none (``macph train --resume`` then starts the run again from scratch)."""
    again = f"interrupted again ({signal_name(signum)}): stopped at once"
    if has_checkpoint(out):
        return f"{again}, keeping the last complete checkpoint. Continue with: macph train --resume {out}"
    return (
        f"{again}, before the first checkpoint: there is none to resume from, so the training is lost; "
        f"macph train --resume {out} starts it again from scratch"
    )


_last_signal: list[int] = []


def last_stop_signal() -> int | None:
    """The stop signal the last training in this process received (None: none); the CLI's exit status is
    128 + it."""
    return _last_signal[-1] if _last_signal else None


@dataclass
class LoopState:
    """Counters of a training, saved in checkpoints."""

    episode: int = 0
    """Episodes completed per run."""
    steps: int = 0
    """Env steps completed per run."""
    updates: int = 0
    """Updates done (each trains every agent of every run once)."""
    inexact_resumes: list[int] = field(default_factory=list)
    """Episodes at which the training resumed from a checkpoint without replay buffers (``save_buffers``
    off): the buffers restarted empty, so the run differs from an uninterrupted one (``meta.json`` shows it)."""
    adapt_events: list[dict] = field(default_factory=list)
    """The responses to a change so far (``TrainConfig.adapt``, :mod:`macph.adapt.hook`): per event its episode,
    the world that began, the runs restored from the library and each run's responses."""
    revisions: list[dict] = field(default_factory=list)
    """Resumes under another code revision than the checkpoint was written under: ``{"episode", "from",
    "to"}`` each, ``from``/``to`` the commits (:func:`macph.provenance.revision_id`; ``from`` None: a checkpoint
    written before the revision was recorded). ``meta.json`` shows them (:attr:`RunRecord.code_revisions`)."""

    def where(self) -> str:
        """The moment, for messages: ``step S (episode E, update U)``."""
        return f"step {self.steps} (episode {self.episode}, update {self.updates})"


def payload(trainer: Any) -> dict[str, Any]:
    """The checkpoint payload of a :class:`~macph.training.loop.Trainer`: config, counters, learner, world,
    replay (with ``save_buffers``), returns so far, stopped runs, the pending update statistics and the code
    revision it was written under (:func:`macph.provenance.code_revision`)."""
    env = trainer.env
    return {
        "config": to_dict(trainer.cfg),
        "code": dict(code_revision()),
        "loop": vars(trainer.state).copy(),
        "learner": trainer.learner.state_dict(),
        # a third-party env is rebuilt from the config (it may not pickle; episodes start with a seeded reset)
        # a built-in world as plain arrays (VecEnv.get_state), restored into a world built from the config
        "env": {"external": trainer.cfg.env} if isinstance(env, ExternalVecEnv) else {"world": vars(env.get_state())},
        "buffer": trainer.buffer.state_dict() if trainer.cfg.save_buffers else None,
        "returns": trainer.returns[:, : trainer.state.episode].copy(),
        "failed": dict(trainer.failed),
        "stats": trainer.logger.pending,
    }


@dataclass
class Restored:
    """A payload read back: what the trainer takes over (the learner and buffer are restored in place)."""

    loop: LoopState
    env: Any | None
    """A pickled built-in world from an older checkpoint, or None (the world passed in was restored, or a
    third-party env, rebuilt from the config)."""
    returns: np.ndarray
    failed: dict[int, str]
    pending: dict[str, list[np.ndarray]]
    buffers: bool
    """Whether the replay buffers were in the checkpoint."""


def restore(state: dict[str, Any], learner: Any, buffer: Any, env: Any = None) -> Restored:
    """Load ``state`` (a :func:`payload`) into ``learner``, ``buffer`` and the built-in world ``env`` (built from
    the run's config) and return the rest. A checkpoint written before worlds were saved as arrays holds the
    pickled world: it is unpickled and returned as ``Restored.env``."""
    learner.load_state_dict(state["learner"])
    if state["buffer"] is not None:
        buffer.load_state_dict(state["buffer"])
    saved = state["env"]
    world = None
    if isinstance(saved, (bytes, bytearray)):
        world = pickle.loads(saved)
    elif isinstance(saved, dict) and "world" in saved and env is not None:
        env.set_state(WorldState(**saved["world"]))
    failed = {int(k): v for k, v in state["failed"].items()}
    return Restored(
        LoopState(**state["loop"]), world, state["returns"], failed, state.get("stats", {}), state["buffer"] is not None
    )


def missing_buffers_note(cfg: Any) -> str:
    """What resuming from a checkpoint without replay buffers means for ``cfg`` (a TrainConfig)."""
    starts = cfg.learning_start_transitions
    return (
        f"note: the checkpoint holds no replay buffers (save_buffers=false): learning pauses until "
        f"{starts:,} new transitions per run ({-(-starts // cfg.episode_length):,} episodes) are stored, and the "
        f"run is no longer the uninterrupted training (meta.json lists it under inexact_resumes; reports and "
        f"claims leave it out); --set save_buffers=true makes resume exact"
    )


@contextlib.contextmanager
def progress(show: bool, total: int, initial: int, on_signal: Callable[[int], None]) -> Iterator[Any]:
    """A tqdm bar (or None) for the training's episodes, with Ctrl-C and SIGTERM routed to ``on_signal(signum)``
    meanwhile (in the main thread; elsewhere signals keep their handlers)."""

    def handler(signum: int, frame: Any) -> None:
        _last_signal.append(signum)
        on_signal(signum)

    old: dict[int, Any] = {}
    _last_signal.clear()
    if threading.current_thread() is threading.main_thread():
        old = {s: signal.signal(s, handler) for s in STOP_SIGNALS}
    bar = None
    try:
        if show:
            from tqdm import tqdm

            bar = tqdm(total=total, initial=initial, unit="ep", dynamic_ncols=True, file=sys.stderr)
        yield bar
    finally:
        for s, h in old.items():
            signal.signal(s, h)
        if bar is not None:
            bar.close()
