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

MAGIC = b"MACPHCK\x00"
FORMAT_VERSION = 1
_HEADER = len(MAGIC) + 4 + 32


class CheckpointError(RuntimeError):
    """A checkpoint is missing, truncated, corrupted or from an unknown format version."""


def atomic_write_bytes(path: Path, data: bytes) -> None:
    """Write ``data`` to ``path`` via a temporary file and an atomic rename."""
    path = Path(path)
    tmp = path.with_name(f".{path.name}.tmp{os.getpid()}")
    with open(tmp, "wb") as fh:
        fh.write(data)
        fh.flush()
        os.fsync(fh.fileno())
    os.replace(tmp, path)
    try:  # make the rename durable too
        dir_fd = os.open(path.parent, os.O_RDONLY)
        try:
            os.fsync(dir_fd)
        finally:
            os.close(dir_fd)
    except OSError:
        pass


def save_checkpoint(path: str | Path, state: dict[str, Any]) -> None:
    """Serialise ``state`` and write it atomically; the old file becomes ``<path>.prev``."""
    path = Path(path)
    buf = io.BytesIO()
    torch.save(state, buf)
    payload = buf.getvalue()
    blob = MAGIC + struct.pack("<I", FORMAT_VERSION) + hashlib.sha256(payload).digest() + payload
    if path.exists():
        os.replace(path, path.with_name(path.name + ".prev"))
    atomic_write_bytes(path, blob)


def _read(path: Path) -> dict[str, Any]:
    try:
        blob = path.read_bytes()
    except FileNotFoundError:
        raise CheckpointError(f"checkpoint {path} does not exist") from None
    if len(blob) < _HEADER or blob[: len(MAGIC)] != MAGIC:
        raise CheckpointError(f"checkpoint {path} is not a macph checkpoint (or is truncated)")
    (version,) = struct.unpack("<I", blob[len(MAGIC) : len(MAGIC) + 4])
    if version != FORMAT_VERSION:
        raise CheckpointError(f"checkpoint {path} has format version {version}; this macph reads {FORMAT_VERSION}")
    digest, payload = blob[len(MAGIC) + 4 : _HEADER], blob[_HEADER:]
    if hashlib.sha256(payload).digest() != digest:
        raise CheckpointError(f"checkpoint {path} is corrupted (checksum mismatch; truncated or altered)")
    try:
        return torch.load(io.BytesIO(payload), map_location="cpu", weights_only=False)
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
