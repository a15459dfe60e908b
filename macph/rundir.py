"""The run-directory format, in one place: file names, status values, atomic writes, the lock.

Training writes a run directory through this module and experiments read it through this module, so
the format has one owner. A run directory holds::

    config.yaml         the resolved TrainConfig (the run's record)
    meta.json           status, seeds, stopped runs, config digest, versions, environment
    returns.npy         float32 [R, episodes_done]: team return per run per episode
    agent_returns.npy   float32 [R, episodes_done, N]: each agent's summed reward per run per episode
    evals.csv           one row per evaluation point (training and greedy returns)
    checkpoint.pt       the latest checkpoint (checkpoint.pt.prev: the one before)
    summary.md          a short summary, written at the end
    curve.png           the training curve (drawn by the CLI and the runner)
    tb/                 TensorBoard events
    .lock               held (flock) by the one training that writes the directory
"""

from __future__ import annotations

import json
import os
from pathlib import Path
from typing import IO

__all__ = [
    "AGENT_RETURNS",
    "CHECKPOINT",
    "CHECKPOINT_PREV",
    "CONFIG",
    "CURVE",
    "DONE",
    "DONE_WITH_FAILED_RUNS",
    "EVALS",
    "FAILED",
    "FINISHED",
    "INTERRUPTED",
    "LOCK",
    "META",
    "PAUSED",
    "RETURNS",
    "RUNNING",
    "SUMMARY",
    "TENSORBOARD",
    "RunDirError",
    "acquire_lock",
    "atomic_write_bytes",
    "has_checkpoint",
    "read_status",
]

CONFIG = "config.yaml"
META = "meta.json"
RETURNS = "returns.npy"
AGENT_RETURNS = "agent_returns.npy"
EVALS = "evals.csv"
CHECKPOINT = "checkpoint.pt"
CHECKPOINT_PREV = CHECKPOINT + ".prev"
SUMMARY = "summary.md"
CURVE = "curve.png"
TENSORBOARD = "tb"
LOCK = ".lock"

RUNNING = "running"
PAUSED = "paused"
INTERRUPTED = "interrupted"
DONE = "done"
DONE_WITH_FAILED_RUNS = "done-with-failed-runs"
FAILED = "failed"
FINISHED = (DONE, DONE_WITH_FAILED_RUNS)
"""Statuses of a run that trained all its episodes."""


class RunDirError(RuntimeError):
    """The run directory cannot be used as asked (holds another run, holds no run, ...)."""


def _fsync_dir(directory: Path) -> None:
    try:  # make the rename durable too
        dir_fd = os.open(directory, os.O_RDONLY)
        try:
            os.fsync(dir_fd)
        finally:
            os.close(dir_fd)
    except OSError:
        pass


def atomic_write_bytes(path: str | os.PathLike[str], data: bytes) -> None:
    """Write ``data`` to ``path`` via ``.<name>.tmp<PID>`` and an atomic rename (durable: fsync'd)."""
    path = Path(path)
    tmp = path.with_name(f".{path.name}.tmp{os.getpid()}")
    try:
        with open(tmp, "wb") as fh:
            fh.write(data)
            fh.flush()
            os.fsync(fh.fileno())
        os.replace(tmp, path)
    except BaseException:
        tmp.unlink(missing_ok=True)
        raise
    _fsync_dir(path.parent)


def acquire_lock(run_dir: str | os.PathLike[str]) -> IO[str]:
    """Hold an exclusive lock on ``run_dir`` (its ``.lock``) while the returned file stays open.

    Two trainings writing one directory would corrupt each other's records; the OS releases the lock
    when the process ends, even on SIGKILL."""
    import fcntl

    run_dir = Path(run_dir)
    try:
        fh = open(run_dir / LOCK, "a+")  # noqa: SIM115 - the lock lives as long as the open file
    except OSError as exc:
        raise RunDirError(f"cannot write to the run directory {run_dir}: {exc.strerror}") from None
    try:
        fcntl.flock(fh.fileno(), fcntl.LOCK_EX | fcntl.LOCK_NB)
    except OSError:
        fh.close()
        raise RunDirError(f"{run_dir} is in use by another training (its {LOCK} is held)") from None
    return fh


def has_checkpoint(run_dir: str | os.PathLike[str]) -> bool:
    """Whether ``run_dir`` holds a checkpoint (the latest or the previous one)."""
    run_dir = Path(run_dir)
    return (run_dir / CHECKPOINT).exists() or (run_dir / CHECKPOINT_PREV).exists()


def read_status(run_dir: str | os.PathLike[str]) -> str | None:
    """The status ``meta.json`` records, or None (no or unreadable meta.json)."""
    try:
        status = json.loads((Path(run_dir) / META).read_text()).get("status")
    except (OSError, json.JSONDecodeError, UnicodeDecodeError, AttributeError):
        return None
    return status if isinstance(status, str) else None
