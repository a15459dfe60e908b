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

Every file the project writes goes through :func:`atomic_write_bytes` or :func:`append_bytes` (checkpoints:
:func:`macph.training.checkpoint.save_checkpoint`, through :func:`open_for_write` too): a write that fails
(a full disk, an I/O error, a read-only file system) raises :class:`WriteError`, naming the file and the
cause, after removing its temporary file; the previous version of the file is left as it was.
"""

from __future__ import annotations

import contextlib
import json
import os
import re
import signal
from collections.abc import Iterator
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
    "WriteError",
    "acquire_lock",
    "append_bytes",
    "atomic_write_bytes",
    "deferred_signals",
    "has_checkpoint",
    "is_temp_file",
    "open_for_write",
    "read_status",
    "remove_stale_temp_files",
    "temp_path",
    "write_error",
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


class WriteError(RunDirError):
    """A file could not be written (disk full, I/O error, read-only file system ...); its temporary file is
    removed and the previous version of the file, if any, is unchanged."""


_TEMP = re.compile(r"^\..+\.tmp(\d+)$")
"""``.<name>.tmp<PID>``: the temporary file of an atomic write by process PID."""


def temp_path(path: Path) -> Path:
    """The temporary file an atomic write of ``path`` goes through (same folder, so the rename is atomic)."""
    return path.with_name(f".{path.name}.tmp{os.getpid()}")


def is_temp_file(path: Path) -> bool:
    """Whether ``path`` is named like the temporary file of an atomic write."""
    return _TEMP.match(path.name) is not None


def _alive(pid: int) -> bool:
    if pid == os.getpid():
        return True
    try:
        os.kill(pid, 0)
    except ProcessLookupError:
        return False
    except OSError:  # exists, owned by someone else
        return True
    return True


def remove_stale_temp_files(folder: Path, every: bool = False) -> None:
    """Remove the temporary files in ``folder`` that a killed writer left: those of processes no longer alive
    (``every``: all of them, for a caller that holds the folder's lock, under which none is live)."""
    try:
        entries = list(folder.iterdir())
    except OSError:
        return
    for entry in entries:
        m = _TEMP.match(entry.name)
        if m and entry.is_file() and (every or not _alive(int(m.group(1)))):
            with contextlib.suppress(OSError):
                entry.unlink()


def _cause(exc: BaseException) -> str:
    """The reason of a failed write, in a few words (an OSError's strerror, else the message's first line)."""
    if isinstance(exc, OSError) and (exc.strerror or exc.errno is not None):
        return exc.strerror or os.strerror(exc.errno or 0)
    text = str(exc).strip().splitlines()
    return text[0] if text else type(exc).__name__


def write_error(path: Path, exc: BaseException, existed: bool) -> WriteError:
    """The :class:`WriteError` of a failed write of ``path`` (``existed``: a previous version is kept)."""
    kept = f"; the previous {path.name} is kept" if existed else ""
    return WriteError(f"cannot write {path}: {_cause(exc)}{kept}")


def open_for_write(path: Path, mode: str = "wb") -> IO[bytes]:
    """Open ``path`` for writing: the one place every project write opens its file (so fault injection can
    replace it in tests)."""
    return open(path, mode)  # noqa: SIM115 - the callers close it


def _discard(tmp: Path) -> None:
    with contextlib.suppress(OSError):
        tmp.unlink(missing_ok=True)


@contextlib.contextmanager
def deferred_signals() -> Iterator[None]:
    """SIGINT and SIGTERM wait until the block ends (a rename pair that must not be split), then reach their
    handlers. Python runs signal handlers in the main thread only, so swapping them there defers every one,
    whichever thread the OS delivers it to; off the main thread this is a no-op."""
    pending: list[int] = []
    try:
        old = {
            s: signal.signal(s, lambda signum, frame: pending.append(signum)) for s in (signal.SIGINT, signal.SIGTERM)
        }
    except ValueError:  # not the main thread: its handlers cannot be changed (nor run) here
        yield
        return
    try:
        yield
    finally:
        for s, handler in old.items():
            signal.signal(s, signal.SIG_DFL if handler is None else handler)
        for signum in pending:
            signal.raise_signal(signum)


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
    """Write ``data`` to ``path`` via ``.<name>.tmp<PID>`` and an atomic rename (durable: fsync'd).

    Any failure raises :class:`WriteError` (an interruption, its own exception) after removing the
    temporary file; ``path`` then holds what it held before."""
    path = Path(path)
    tmp = temp_path(path)
    existed = path.exists()
    try:
        with open_for_write(tmp) as fh:
            fh.write(data)
            fh.flush()
            os.fsync(fh.fileno())
        os.replace(tmp, path)
    except Exception as exc:
        _discard(tmp)
        raise write_error(path, exc, existed) from exc
    except BaseException:
        _discard(tmp)
        raise
    _fsync_dir(path.parent)


def append_bytes(path: str | os.PathLike[str], data: bytes) -> None:
    """Append ``data`` to ``path`` (created if missing), whole or not at all: a failed or interrupted append
    is cut back to the file's previous length, then raises :class:`WriteError` (an interruption, its own)."""
    path = Path(path)
    size = path.stat().st_size if path.exists() else None
    try:
        with open_for_write(path, "ab") as fh:
            fh.write(data)
            fh.flush()
            os.fsync(fh.fileno())
    except BaseException as exc:
        with contextlib.suppress(OSError):
            if size is None:
                path.unlink(missing_ok=True)
            else:
                os.truncate(path, size)
        if isinstance(exc, Exception):
            raise write_error(path, exc, size is not None) from exc
        raise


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
