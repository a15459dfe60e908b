"""Checkpoints: atomic, versioned, checksummed.

File layout: an 8-byte magic, a 4-byte format version, the 32-byte SHA-256 of the payload, then the
payload (``torch.save`` bytes). Writes go to a temporary file in the same directory, are fsynced and
renamed over the target, so a crash at any moment leaves either the old or the new file, whole. The
previous checkpoint is kept as ``<name>.prev`` so a damaged latest file falls back to it.

The payload holds only tensors and plain Python values (numbers, strings, lists, dicts): numpy arrays
are stored as tensors (:func:`to_storable`, zero-copy) and come back as numpy arrays. So a checkpoint
is read with ``torch.load(..., weights_only=True)``, which cannot run code from the file. Format 1
(before this) pickled numpy arrays and, earlier still, whole worlds; such a file is still read, with
full unpickling, so resume only a format-1 checkpoint you trust (a note says so when one is read).
"""

from __future__ import annotations

import hashlib
import io
import os
import struct
import sys
from pathlib import Path
from typing import IO, Any, cast

import numpy as np
import torch

from macph import rundir
from macph.rundir import (  # noqa: F401 - atomic_write_bytes: re-exported
    _discard,
    _fsync_dir,
    atomic_write_bytes,
    deferred_signals,
    temp_path,
    write_error,
)

MAGIC = b"MACPHCK\x00"
FORMAT_VERSION = 2
"""2: tensors and plain values only, read with ``weights_only=True``; 1: any pickle (read in full)."""
_TRUSTED_ONLY = (1,)
"""Format versions whose payload can only be read with full unpickling."""
_NDARRAY = "__ndarray__"
_HEADER = len(MAGIC) + 4 + 32


class CheckpointError(RuntimeError):
    """A checkpoint is missing, truncated, corrupted or from an unknown format version."""


class _HashingWriter:
    """File wrapper that hashes what passes through (so a large payload is never held twice).

    ``torch.save`` turns any exception of ``write`` (a full disk, an interruption) into a RuntimeError
    that does not say why; ``failure`` keeps the original, so the caller can report or re-raise it."""

    def __init__(self, fh) -> None:  # noqa: ANN001
        self.fh, self.sha = fh, hashlib.sha256()
        self.failure: BaseException | None = None

    def write(self, data) -> int:  # noqa: ANN001
        try:
            self.sha.update(data)
            return self.fh.write(data)
        except BaseException as exc:
            self.failure = exc
            raise

    def flush(self) -> None:
        try:
            self.fh.flush()
        except BaseException as exc:
            self.failure = exc
            raise


class _OffsetReader(io.RawIOBase):
    """Read-only view of a file from ``offset`` on, as if it started there (for torch.load)."""

    def __init__(self, fh, offset: int) -> None:  # noqa: ANN001
        self.fh, self.offset = fh, offset
        self.fh.seek(offset)

    def readable(self) -> bool:
        return True

    def seekable(self) -> bool:
        return True

    def readinto(self, b) -> int:  # noqa: ANN001
        return self.fh.readinto(b)

    def seek(self, pos: int, whence: int = io.SEEK_SET) -> int:
        if whence == io.SEEK_SET:
            pos += self.offset
        return self.fh.seek(pos, whence) - self.offset

    def tell(self) -> int:
        return self.fh.tell() - self.offset


def to_storable(obj: Any) -> Any:
    """``obj`` with every numpy array (at any depth of dicts, lists and tuples) replaced by
    ``{"__ndarray__": tensor}`` sharing its memory, so ``torch.load(weights_only=True)`` can read it back."""
    if isinstance(obj, np.ndarray):
        if obj.dtype == object:
            raise TypeError("a checkpoint cannot hold a numpy array of Python objects")
        arr = obj if obj.flags.c_contiguous and obj.flags.writeable else np.array(obj, order="C")
        return {_NDARRAY: torch.from_numpy(arr)}
    if isinstance(obj, np.generic):
        return obj.item()
    if isinstance(obj, dict):
        return {k: to_storable(v) for k, v in obj.items()}
    if isinstance(obj, (list, tuple)):
        return type(obj)(to_storable(v) for v in obj)
    return obj


def from_storable(obj: Any) -> Any:
    """The inverse of :func:`to_storable`: tagged tensors back to numpy arrays (sharing memory)."""
    if isinstance(obj, dict):
        if len(obj) == 1 and _NDARRAY in obj:
            return obj[_NDARRAY].numpy()
        return {k: from_storable(v) for k, v in obj.items()}
    if isinstance(obj, (list, tuple)):
        return type(obj)(from_storable(v) for v in obj)
    return obj


def save_checkpoint(path: str | Path, state: dict[str, Any]) -> None:
    """Serialise ``state`` and write it atomically; the old file becomes ``<path>.prev``.

    The payload streams to the temporary file through a hash, so a checkpoint with gigabytes of
    replay buffer never needs a second copy in memory.

    Any failure (``torch.save``'s RuntimeError included) raises :class:`macph.rundir.WriteError` naming
    the file and the cause, after removing the temporary file: the previous checkpoint (and ``.prev``)
    are then as they were. An interruption (Ctrl-C, SIGTERM) during the write is re-raised after the same
    clean-up; the two renames at the end run with those signals deferred, so a checkpoint is never
    left half renamed.
    """
    path = Path(path)
    tmp = temp_path(path)
    existed = path.exists()
    writer: _HashingWriter | None = None
    try:
        with rundir.open_for_write(tmp) as fh:  # through the module: one place for fault injection
            fh.write(MAGIC + struct.pack("<I", FORMAT_VERSION) + bytes(32))
            writer = _HashingWriter(fh)
            torch.save(to_storable(state), cast(IO[bytes], writer))  # torch.save only calls write and flush
            fh.seek(len(MAGIC) + 4)
            fh.write(writer.sha.digest())
            fh.flush()
            os.fsync(fh.fileno())
        with deferred_signals():
            if path.exists():
                os.replace(path, path.with_name(path.name + ".prev"))
            os.replace(tmp, path)
    except BaseException as exc:
        _discard(tmp)
        cause = _cause(exc, writer.failure if writer is not None else None)
        if not isinstance(cause, Exception):  # an interruption: not a write failure
            raise cause from None
        raise write_error(path, cause, existed) from exc
    _fsync_dir(path.parent)


def _cause(exc: BaseException, failure: BaseException | None) -> BaseException:
    """What really stopped a save: torch.save turns an exception raised in its Python callbacks (our writer's
    OSError, an interruption raised by a signal handler) into a RuntimeError whose context is the original.
    An interruption wins, then the first OSError, else ``exc`` itself."""
    chain, seen = [], set()
    for e in (exc, failure):
        while e is not None and id(e) not in seen:
            seen.add(id(e))
            chain.append(e)
            e = e.__cause__ or e.__context__
    for e in chain:
        if not isinstance(e, Exception):
            return e
    return next((e for e in chain if isinstance(e, OSError)), exc)


def _read(path: Path) -> dict[str, Any]:
    try:
        fh = open(path, "rb")
    except FileNotFoundError:
        raise CheckpointError(f"checkpoint {path} does not exist") from None
    with fh:
        head = fh.read(_HEADER)
        if len(head) < _HEADER or head[: len(MAGIC)] != MAGIC:
            raise CheckpointError(f"checkpoint {path} is not a macph checkpoint (or is truncated)")
        (version,) = struct.unpack("<I", head[len(MAGIC) : len(MAGIC) + 4])
        if version != FORMAT_VERSION and version not in _TRUSTED_ONLY:
            raise CheckpointError(
                f"checkpoint {path} has format version {version}; this macph reads {FORMAT_VERSION} "
                f"(and {', '.join(map(str, _TRUSTED_ONLY))})"
            )
        sha = hashlib.sha256()
        for chunk in iter(lambda: fh.read(1 << 22), b""):
            sha.update(chunk)
        if sha.digest() != head[len(MAGIC) + 4 :]:
            raise CheckpointError(f"checkpoint {path} is corrupted (checksum mismatch; truncated or altered)")
        safe = version not in _TRUSTED_ONLY
        if not safe:
            print(
                f"note: {path} is a format-{version} checkpoint (an older macph): it is unpickled in full, "
                "which can run code stored in the file; resume only checkpoints you trust",
                file=sys.stderr,
            )
        try:
            state = torch.load(io.BufferedReader(_OffsetReader(fh, _HEADER)), map_location="cpu", weights_only=safe)
        except Exception as exc:  # noqa: BLE001 - any unpickling failure means a bad file
            raise CheckpointError(f"checkpoint {path} could not be read: {exc}") from None
        return from_storable(state) if safe else state


def load_checkpoint(path: str | Path, fallback: bool = True) -> tuple[dict[str, Any], Path]:
    """Load a checkpoint; if it is damaged and ``fallback``, use ``<path>.prev``.

    Returns the state and the path actually read. Raises :class:`CheckpointError` when neither
    file is usable (the message names both problems).
    """
    path = Path(path)
    try:
        return _read(path), path
    except CheckpointError as first:
        prev = path.with_name(path.name + ".prev")
        if not fallback or not prev.exists():
            raise
        try:
            return _read(prev), prev
        except CheckpointError as second:
            raise CheckpointError(f"{first}; the previous checkpoint is unusable too: {second}") from None
