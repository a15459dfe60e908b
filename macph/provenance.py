"""Where a result came from: the lock file's digest and every installed package's version.

Every run's ``meta.json`` records :func:`environment` so a committed result can be traced to the exact
environment that produced it (``requirements/lock.txt``, docs/dependencies.md).
"""

from __future__ import annotations

import hashlib
import importlib.metadata
import platform
from pathlib import Path

__all__ = ["LOCK_PATH", "environment", "installed_packages", "lock_digest"]

LOCK_PATH = Path(__file__).resolve().parents[1] / "requirements" / "lock.txt"
"""The lock of a source checkout (absent when macph is installed from a wheel)."""


def installed_packages() -> list[str]:
    """``name==version`` of every installed distribution, sorted by name, as ``pip freeze`` lists them."""
    seen: dict[str, str] = {}
    for dist in importlib.metadata.distributions():
        name = dist.metadata["Name"]
        if name and name.lower() not in seen:
            seen[name.lower()] = f"{name}=={dist.version}"
    return [seen[k] for k in sorted(seen)]


def lock_digest(path: Path = LOCK_PATH) -> str | None:
    """sha256 of the lock file's bytes, or None when there is no lock beside the package."""
    try:
        return hashlib.sha256(path.read_bytes()).hexdigest()
    except OSError:
        return None


def environment() -> dict:
    """The record written into ``meta.json``: python, lock digest, installed packages."""
    return {
        "python": platform.python_version(),
        "lock_sha256": lock_digest(),
        "packages": installed_packages(),
    }
