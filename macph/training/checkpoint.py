"""Checkpoints: atomic, versioned, checksummed.

File layout: an 8-byte magic, a 4-byte format version, the 32-byte SHA-256 of the payload, then the
payload (``torch.save`` bytes). Writes go to a temporary file in the same directory, are fsynced and
renamed over the target, so a crash at any moment leaves either the old or the new file, whole. The
previous checkpoint is kept as ``<name>.prev`` so a damaged latest file falls back to it.
"""

from __future__ import annotations

import hashlib
import io
import os
import struct
from pathlib import Path
from typing import Any

import torch

from macph.rundir import _fsync_dir, atomic_write_bytes  # noqa: F401 - atomic_write_bytes: re-exported

MAGIC = b"MACPHCK\x00"
FORMAT_VERSION = 1
_HEADER = len(MAGIC) + 4 + 32


class CheckpointError(RuntimeError):
    """A checkpoint is missing, truncated, corrupted or from an unknown format version."""


class _HashingWriter:
    """File wrapper that hashes what passes through (so a large payload is never held twice)."""

    def __init__(self, fh) -> None:  # noqa: ANN001
        self.fh, self.sha = fh, hashlib.sha256()

    def write(self, data) -> int:  # noqa: ANN001
        self.sha.update(data)
        return self.fh.write(data)

    def flush(self) -> None:
        self.fh.flush()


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


def save_checkpoint(path: str | Path, state: dict[str, Any]) -> None:
    """Serialise ``state`` and write it atomically; the old file becomes ``<path>.prev``.

    The payload streams to the temporary file through a hash, so a checkpoint with gigabytes of
    replay buffer never needs a second copy in memory.
    """
    path = Path(path)
    tmp = path.with_name(f".{path.name}.tmp{os.getpid()}")
    with open(tmp, "wb") as fh:
        fh.write(MAGIC + struct.pack("<I", FORMAT_VERSION) + bytes(32))
        writer = _HashingWriter(fh)
        torch.save(state, writer)
        fh.seek(len(MAGIC) + 4)
        fh.write(writer.sha.digest())
        fh.flush()
        os.fsync(fh.fileno())
    if path.exists():
        os.replace(path, path.with_name(path.name + ".prev"))
    os.replace(tmp, path)
    _fsync_dir(path.parent)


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
        if version != FORMAT_VERSION:
            raise CheckpointError(f"checkpoint {path} has format version {version}; this macph reads {FORMAT_VERSION}")
        sha = hashlib.sha256()
        for chunk in iter(lambda: fh.read(1 << 22), b""):
            sha.update(chunk)
        if sha.digest() != head[len(MAGIC) + 4 :]:
            raise CheckpointError(f"checkpoint {path} is corrupted (checksum mismatch; truncated or altered)")
        try:
            return torch.load(io.BufferedReader(_OffsetReader(fh, _HEADER)), map_location="cpu", weights_only=False)
        except Exception as exc:  # noqa: BLE001 - any unpickling failure means a bad file
            raise CheckpointError(f"checkpoint {path} could not be read: {exc}") from None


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
