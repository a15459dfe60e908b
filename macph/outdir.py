"""Where a command may write: the ``--out`` rules of train, report, render, claims and reproduce.

Nothing is deleted or overwritten that the project did not write there for that purpose:

- a **run directory** (``train --out``): a new path, an empty folder, or a folder whose ``config.yaml``
  records this run (:meth:`macph.training.run_dir.RunDirectory.claim`);
- an **output folder** (``report --out``, ``render --out``): a new path, an empty folder, or a folder the
  command wrote before. Such a folder holds :data:`MANIFEST`, the files the project wrote there with their
  sha256, and every file in it that the command may write again (its names, e.g. ``report.md``,
  ``curves_*.png``) must be one of them, unchanged since (a write that failed or was cut short leaves the
  manifest marked incomplete: the next one may replace those names again). A report folder from before the
  manifest is recognised by its files (only report names) and its ``report.md`` (:data:`REPORT_SIGNATURE`).
  ``render`` may also write into a run directory (its GIFs belong there);
- an **output file** (``claims --out``): a new file, or a file holding the generated marker line (its text
  above the marker is kept, the part below is regenerated).

Anything else is refused with one line naming what is there, unless ``--overwrite``, which first moves the
old contents to a dated sibling (:func:`move_aside`: ``<name>.old-YYYYMMDD-HHMMSS``) instead of deleting
them. A folder that holds only a lock and the temporary files of killed writers counts as empty.
``--out ''`` is refused: it would be the working directory.
"""

from __future__ import annotations

import contextlib
import fcntl
import fnmatch
import hashlib
import json
import os
import re
import shutil
import time
from collections.abc import Callable, Collection, Iterable, Iterator, Sequence
from pathlib import Path

from macph.rundir import CONFIG, LOCK, RunDirError, atomic_write_bytes, is_temp_file, remove_stale_temp_files

__all__ = [
    "MANIFEST",
    "REPORT_NAMES",
    "REPORT_SIGNATURE",
    "RENDER_NAMES",
    "check_out_text",
    "claim_output_file",
    "claim_output_folder",
    "describe",
    "folder_lock",
    "is_moved_aside",
    "listing",
    "move_aside",
    "output_folder",
]

MANIFEST = ".macph-outputs.json"
"""In an output folder: ``{"files": {file name: sha256}, "incomplete": bool}``, every file the project wrote
there; ``incomplete`` while a command writes (or after one failed or was killed while writing)."""
REPORT_NAMES = ("report.md", "curves_*.png", "figure*.png")
"""The files ``macph report`` (and ``reproduce``'s report) may write into its folder."""
RENDER_NAMES = ("episode-phase*.gif",)
"""The files ``macph render`` may write into its folder."""
REPORT_SIGNATURE = "Ours beside the paper's numbers"
"""A line every generated ``report.md`` holds (:func:`macph.experiments.report.render_markdown`): how a report
folder written before :data:`MANIFEST` existed is recognised."""
_MOVED = re.compile(r"\.old-\d{8}-\d{6}(-\d+)?$")


def check_out_text(flag: str, value: str | os.PathLike[str] | None) -> Path | None:
    """``value`` as a path, refusing an empty one (``--out ''`` would be the working directory)."""
    if value is None:
        return None
    if not str(value).strip():
        raise RunDirError(f"{flag} is empty: name a folder (an empty value would be the working directory)")
    return Path(value)


def is_moved_aside(path: Path) -> bool:
    """Whether ``path`` is a dated sibling that :func:`move_aside` made (reports do not count its runs)."""
    return _MOVED.search(path.name) is not None


def listing(folder: Path, ignore: Collection[str] = (LOCK,), temps: bool = False) -> list[str]:
    """The names in ``folder`` except ``ignore`` and (unless ``temps``) temporary files of atomic writes
    (sorted; empty for a missing folder)."""
    try:
        entries = list(folder.iterdir())
    except (FileNotFoundError, NotADirectoryError):
        return []
    return sorted(e.name for e in entries if e.name not in ignore and (temps or not is_temp_file(e)))


def describe(names: Sequence[str], most: int = 4) -> str:
    """``a, b, c and 5 more``: a short list of names for a one-line message."""
    shown = ", ".join(names[:most])
    return shown + (f" and {len(names) - most} more" if len(names) > most else "")


def _sibling(path: Path) -> Path:
    stamp = time.strftime("%Y%m%d-%H%M%S")
    candidate = path.with_name(f"{path.name}.old-{stamp}")
    k = 1
    while candidate.exists():
        k += 1
        candidate = path.with_name(f"{path.name}.old-{stamp}-{k}")
    return candidate


def move_aside(path: Path, keep: Collection[str] = (), copy: Collection[str] = ()) -> Path:
    """Move ``path``'s old contents to a new dated sibling ``<name>.old-YYYYMMDD-HHMMSS`` and return it.

    A file is renamed. For a folder, every entry but ``keep`` moves into the sibling
    and the folder itself stays (with its ``keep`` entries); ``copy``: kept entries the sibling gets a copy
    of (a run's ``config.yaml``, so the sibling still says what it recorded)."""
    path = Path(path)
    dest = _sibling(path)
    try:
        if not path.is_dir():
            os.rename(path, dest)
            return dest
        dest.mkdir()
        for name in listing(path, ignore=keep, temps=True):
            os.rename(path / name, dest / name)
        for name in copy:
            if (path / name).is_file():
                shutil.copy2(path / name, dest / name)
    except OSError as exc:
        raise RunDirError(f"cannot move the old contents of {path} to {dest}: {exc.strerror or exc}") from None
    return dest


def _sha256(path: Path) -> str:
    digest = hashlib.sha256()
    with open(path, "rb") as fh:
        for chunk in iter(lambda: fh.read(1 << 20), b""):
            digest.update(chunk)
    return digest.hexdigest()


def _manifest(folder: Path) -> tuple[dict[str, str], bool] | None:
    """``(files, incomplete)`` of ``folder``'s :data:`MANIFEST`, or None (none, or unreadable)."""
    try:
        data = json.loads((folder / MANIFEST).read_text(encoding="utf-8"))
    except (OSError, ValueError):
        return None
    files = data.get("files") if isinstance(data, dict) else None
    if not isinstance(files, dict) or not all(isinstance(k, str) and isinstance(v, str) for k, v in files.items()):
        return None
    return files, bool(data.get("incomplete", False))


def _write_manifest(folder: Path, files: dict[str, str], incomplete: bool) -> None:
    data = {"files": dict(sorted(files.items())), "incomplete": incomplete}
    atomic_write_bytes(folder / MANIFEST, json.dumps(data, indent=1).encode())


def _matches(name: str, patterns: Iterable[str]) -> bool:
    return any(fnmatch.fnmatchcase(name, p) for p in patterns)


def _legacy_report(folder: Path, names: Sequence[str]) -> bool:
    """A report folder written before :data:`MANIFEST`: only report files, and a generated report.md."""
    if "report.md" not in names or not all(_matches(n, REPORT_NAMES) for n in names):
        return False
    try:
        head = (folder / "report.md").read_text(encoding="utf-8")[:4096]
    except (OSError, UnicodeDecodeError):
        return False
    return REPORT_SIGNATURE in head


def _foreign(folder: Path, patterns: Sequence[str], legacy: Callable[[Path, Sequence[str]], bool] | None) -> list[str]:
    """The names in ``folder`` that stop the command from writing there (empty: it may)."""
    names = listing(folder, ignore=(MANIFEST,))
    if not names:
        return []
    found = _manifest(folder)
    if found is None:
        return [] if legacy is not None and legacy(folder, names) else names
    manifest, incomplete = found
    changed = []
    for name in names:
        if not _matches(name, patterns) or (incomplete and (folder / name).is_file()):
            continue  # never written by the command (left alone), or cut short while it wrote
        path = folder / name
        if name not in manifest or not path.is_file() or _sha256(path) != manifest[name]:
            changed.append(name)
    return changed


def _check_place(path: Path, flag: str) -> None:
    """``path`` must be (or become) a folder: not a file, not under a file."""
    if path.exists() and not path.is_dir():
        raise RunDirError(f"{flag} {path} is a file, not a folder")
    for parent in path.parents:
        if parent.exists():
            if not parent.is_dir():
                raise RunDirError(f"{flag} {path} lies under {parent}, which is a file")
            break


def claim_output_folder(
    out: Path,
    flag: str,
    patterns: Sequence[str],
    overwrite: bool,
    log: Callable[[str], None] | None = None,
    run_dirs: bool = False,
) -> None:
    """Check that a command writing ``patterns`` may write into ``out`` (module docstring); with ``overwrite``
    move what stops it aside first. ``run_dirs``: a run directory is fine too (render's GIFs). Raises
    :class:`~macph.rundir.RunDirError` naming what is there."""
    out = Path(out)
    _check_place(out, flag)
    if not out.exists():
        return
    remove_stale_temp_files(out)
    if run_dirs and (out / CONFIG).is_file():
        return
    legacy = _legacy_report if tuple(patterns) == REPORT_NAMES else None
    foreign = _foreign(out, patterns, legacy)
    if not foreign:
        return
    if not overwrite:
        raise RunDirError(
            f"{flag} {out} holds files macph did not write there ({describe(foreign)}); choose a new or empty "
            f"folder, or pass --overwrite to move its contents to a dated sibling ({out.name}.old-<date>)"
        )
    moved = move_aside(out)
    if log is not None:
        log(f"note: moved the previous contents of {out} to {moved}")


@contextlib.contextmanager
def output_folder(
    out: Path,
    flag: str,
    patterns: Sequence[str],
    overwrite: bool,
    log: Callable[[str], None] | None = None,
    run_dirs: bool = False,
) -> Iterator[list[Path]]:
    """Write into the output folder ``out``: :func:`claim_output_folder`, then the block appends the files it
    wrote to the yielded list, which go into the folder's :data:`MANIFEST` with their sha256 when it ends.
    While it runs the manifest is marked incomplete and the folder is held exclusively (:func:`_lock_folder`:
    a second command writing the same folder waits, then checks again); a block that fails in a folder it
    created before writing anything leaves nothing behind."""
    out = Path(out)
    claim_output_folder(out, flag, patterns, overwrite, log=log, run_dirs=run_dirs)  # refuse before any work
    written: list[Path] = []
    if run_dirs and (out / CONFIG).is_file():  # a run directory: its GIFs need no manifest
        yield written
        return
    existed = out.exists()
    with folder_lock(out):
        # again under the lock: another command may have written here since the first check (it left a
        # complete manifest, so this passes; a folder that became foreign meanwhile is refused, not moved)
        claim_output_folder(out, flag, patterns, overwrite=False, run_dirs=run_dirs)
        files = (_manifest(out) or ({}, False))[0]
        try:
            _write_manifest(out, files, incomplete=True)
            yield written
        except BaseException:
            if not existed and not listing(out, ignore=(MANIFEST,)):
                with contextlib.suppress(OSError):
                    (out / MANIFEST).unlink(missing_ok=True)
                    out.rmdir()
            raise
        for f in written:
            if f.parent.resolve() == out.resolve() and f.is_file():
                files[f.name] = _sha256(f)
        _write_manifest(out, files, incomplete=False)


@contextlib.contextmanager
def folder_lock(out: Path) -> Iterator[None]:
    """Hold the folder ``out`` exclusively for the block (:func:`_lock_folder`; created if needed)."""
    fd = _lock_folder(out)
    try:
        yield
    finally:
        os.close(fd)  # releases the lock


def _lock_folder(out: Path) -> int:
    """Create ``out`` if needed and hold it exclusively (``flock`` on the folder itself: nothing is written
    there), so that two commands writing the same output folder write and record their files one after the
    other. Without it both read the manifest, both wrote, and the one that finished last recorded hashes of
    files the other had replaced since, so every later call refused the folder as foreign. Returns the open
    descriptor that holds the lock. A folder removed or renamed while this waited (a failed first writer
    removes the folder it created) is created again and locked anew."""
    while True:
        try:
            out.mkdir(parents=True, exist_ok=True)
            fd = os.open(out, os.O_RDONLY | os.O_DIRECTORY)
        except OSError as exc:
            raise RunDirError(f"cannot create the output folder {out}: {exc.strerror or exc}") from None
        fcntl.flock(fd, fcntl.LOCK_EX)
        held = os.fstat(fd)
        try:
            now = os.stat(out)
        except OSError:
            now = None
        if now is not None and (now.st_ino, now.st_dev) == (held.st_ino, held.st_dev):
            return fd
        os.close(fd)  # the folder this waited on is gone: lock the one at ``out`` now


def claim_output_file(
    path: Path, flag: str, marker: str, overwrite: bool, log: Callable[[str], None] | None = None
) -> None:
    """A generated file (``claims --out``) may replace ``path`` when it is new or holds ``marker`` (the line
    above which the user's text is kept); else refused, or with ``overwrite`` moved to a dated sibling."""
    path = Path(path)
    if path.is_dir():
        raise RunDirError(f"{flag} {path} is a folder, not a file")
    for parent in path.parents:
        if parent.exists():
            if not parent.is_dir():
                raise RunDirError(f"{flag} {path} lies under {parent}, which is a file")
            break
    if not path.exists():
        return
    text = ""
    with contextlib.suppress(OSError, UnicodeDecodeError):
        text = path.read_text(encoding="utf-8")
    if marker in text:
        return
    if not overwrite:
        raise RunDirError(
            f"{flag} {path} exists and was not written by macph (it holds no generated-part marker line); choose "
            f"another file, or pass --overwrite to move it to a dated sibling ({path.name}.old-<date>)"
        )
    moved = move_aside(path)
    if log is not None:
        log(f"note: moved the previous {path} to {moved}")
