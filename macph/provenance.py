"""Where a result came from: the code revision, the lock file's digest and every installed package's version.

Every run's ``meta.json`` records :func:`environment` so a committed result can be traced to the exact
code and environment that produced it (``requirements/lock.txt``, docs/dependencies.md): ``code`` is
:func:`code_revision`, the git commit of the checkout the package was imported from and whether its tracked
files differed from it (``dirty``), or, for a package not run from a checkout, its version alone.
"""

from __future__ import annotations

import functools
import hashlib
import importlib.metadata
import os
import platform
import subprocess
from collections.abc import Mapping
from pathlib import Path
from typing import Any

__all__ = [
    "LOCK_PATH",
    "PACKAGE_DIR",
    "code_revision",
    "environment",
    "installed_packages",
    "lock_digest",
    "revision_id",
    "revision_label",
]

LOCK_PATH = Path(__file__).resolve().parents[1] / "requirements" / "lock.txt"
"""The lock of a source checkout (absent when macph is installed from a wheel)."""

PACKAGE_DIR = Path(__file__).resolve().parent
"""The folder the ``macph`` package was imported from."""

_GIT_TIMEOUT_S = 5.0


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


def _git(*args: str) -> str | None:
    """``git -C PACKAGE_DIR ARGS``'s stdout, or None when git is missing, fails or hangs. Optional locks off:
    a status never writes the index of a checkout someone is working in."""
    try:
        got = subprocess.run(
            ["git", "-C", str(PACKAGE_DIR), *args],
            capture_output=True,
            text=True,
            timeout=_GIT_TIMEOUT_S,
            env={**os.environ, "GIT_OPTIONAL_LOCKS": "0", "LC_ALL": "C"},
            check=False,
        )
    except (OSError, subprocess.SubprocessError, ValueError):
        return None
    return got.stdout if got.returncode == 0 else None


@functools.lru_cache(maxsize=1)
def code_revision() -> dict[str, Any]:
    """The code this process runs, once per process: ``{"version", "commit", "dirty"}``. ``commit``: the git
    commit of the checkout the package was imported from (None: not imported from a checkout that tracks it,
    e.g. an installed wheel, or no git); ``dirty``: whether the package's tracked files differ from that commit
    (``git status --porcelain --untracked-files=no`` of the package folder; None without a commit). Never
    raises: a record without a commit is still a record."""
    from macph import __version__

    commit: str | None = None
    dirty: bool | None = None
    try:
        # the package's own files must be tracked there: a wheel installed into a virtual environment that
        # lies inside some checkout is not that checkout's code
        if _git("ls-files", "--error-unmatch", "--", "__init__.py") is not None:
            head = (_git("rev-parse", "--verify", "HEAD") or "").strip()
            if len(head) >= 40:
                status = _git("status", "--porcelain", "--untracked-files=no", "--", ".")
                commit, dirty = head, (None if status is None else bool(status.strip()))
    except Exception:  # noqa: BLE001 - provenance never stops a training
        commit, dirty = None, None
    return {"version": __version__, "commit": commit, "dirty": dirty}


def revision_label(code: Mapping[str, Any] | None) -> str | None:
    """A :func:`code_revision` record in one word: the commit (``+dirty`` when its files differed), ``version
    X`` for a package not run from a checkout, None for no record."""
    if not isinstance(code, Mapping):
        return None
    commit = code.get("commit")
    if commit:
        return f"{commit}+dirty" if code.get("dirty") else str(commit)
    return f"version {code.get('version')}"


def revision_id(code: Mapping[str, Any] | None) -> str | None:
    """What identifies a :func:`code_revision` record's code for ``meta.json``'s ``revisions``: the commit,
    else ``version X``; None for no record (a checkpoint written before revisions were recorded)."""
    if not isinstance(code, Mapping):
        return None
    return str(code["commit"]) if code.get("commit") else f"version {code.get('version')}"


def environment() -> dict:
    """The record written into ``meta.json``: the code revision, python, lock digest, installed packages."""
    return {
        "code": dict(code_revision()),
        "python": platform.python_version(),
        "lock_sha256": lock_digest(),
        "packages": installed_packages(),
    }
