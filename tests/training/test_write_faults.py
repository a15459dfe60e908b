"""Fault injection: every write of a training, its checkpoints and a report fails in turn (a full disk, an I/O
error, a read-only file system, torch.save's RuntimeError). Each failure is one clean error naming the file and
the cause, leaves no temporary file and the previous files intact, and a rerun continues to the same result as
a training that never failed (bit for bit: save_buffers=true)."""

from __future__ import annotations

import csv
import errno
import json
import os
from pathlib import Path

import numpy as np
import pytest
from typer.testing import CliRunner

from macph import rundir
from macph.cli import app
from macph.experiments.records import load_record
from macph.rundir import WriteError, has_checkpoint
from macph.training import run_training
from macph.training.checkpoint import load_checkpoint

from .conftest import TINY

OVER = {**TINY, "runs": 2, "episodes": 6, "eval_every": 6, "checkpoint_every": 3, "save_buffers": True}
FAULTS = {
    "ENOSPC": (OSError(errno.ENOSPC, os.strerror(errno.ENOSPC)), "No space left on device"),
    "EIO": (OSError(errno.EIO, os.strerror(errno.EIO)), "Input/output error"),
    "EROFS": (OSError(errno.EROFS, os.strerror(errno.EROFS)), "Read-only file system"),
}
EVERY_WRITE = [pytest.param(f, marks=() if f == "ENOSPC" else pytest.mark.slow) for f in sorted(FAULTS)]
"""The faults for the loops over every write: one in the default suite (the path is the same for each errno),
all three under ``make test-slow``."""


class _FailingFile:
    """A file whose writes raise ``exc``."""

    def __init__(self, fh, exc: BaseException) -> None:  # noqa: ANN001
        self.fh, self.exc = fh, exc

    def write(self, data) -> int:  # noqa: ANN001
        raise self.exc

    def __getattr__(self, name: str):  # noqa: ANN204
        return getattr(self.fh, name)

    def __enter__(self):  # noqa: ANN204
        return self

    def __exit__(self, *exc) -> None:  # noqa: ANN002
        self.fh.close()


class Faulty:
    """``macph.rundir.open_for_write`` failing the ``n``-th file opened: EROFS at the open, others at the write."""

    def __init__(self, n: int, exc: OSError | None) -> None:
        self.n, self.exc, self.count = n, exc, 0
        self.hit: Path | None = None
        self.real = rundir.open_for_write

    def __call__(self, path: Path, mode: str = "wb"):  # noqa: ANN204
        self.count += 1
        if self.count != self.n or self.exc is None:
            return self.real(path, mode)
        self.hit = Path(path)
        if self.exc.errno == errno.EROFS:
            raise OSError(self.exc.errno, self.exc.strerror, str(path))
        return _FailingFile(self.real(path, mode), self.exc)


def _train(out: Path, resume: bool = False) -> str:
    if resume:
        return run_training(resume=out, progress=False)[0]
    return run_training("mac", "navigation", overrides=OVER, out=out, progress=False)[0]


def _temp_files(root: Path) -> list[Path]:
    return [p for p in root.rglob(".*") if rundir.is_temp_file(p)]


def _readable(out: Path) -> None:
    """Every record the run directory holds reads back (the previous versions, whole)."""
    if has_checkpoint(out):
        load_checkpoint(out / "checkpoint.pt")
    if (out / "meta.json").exists():
        json.loads((out / "meta.json").read_text())
    if (out / "evals.csv").exists():
        list(csv.reader(open(out / "evals.csv", newline="")))
    if (out / "returns.npy").exists():
        load_record(out)


@pytest.fixture(scope="module")
def reference(tmp_path_factory) -> tuple[np.ndarray, int]:
    out = tmp_path_factory.mktemp("ref") / "run"
    counter = Faulty(0, None)
    rundir_open = rundir.open_for_write
    rundir.open_for_write = counter
    try:
        assert _train(out) == "done"
    finally:
        rundir.open_for_write = rundir_open
    return load_record(out).returns.copy(), counter.count


@pytest.mark.parametrize("fault", EVERY_WRITE)
def test_each_write_of_a_training_fails_cleanly_and_a_rerun_recovers(tmp_path, monkeypatch, reference, fault):
    returns, writes = reference
    assert writes >= 10  # config, meta, evals, 2 checkpoints with their records, summary
    exc, cause = FAULTS[fault]
    seen = set()
    for n in range(1, writes + 1):
        out = tmp_path / f"w{n}"
        faulty = Faulty(n, exc)
        monkeypatch.setattr(rundir, "open_for_write", faulty)
        with pytest.raises(WriteError) as err:
            _train(out)
        monkeypatch.setattr(rundir, "open_for_write", faulty.real)
        msg = str(err.value)
        target = faulty.hit.name.removeprefix(".").rsplit(".tmp", 1)[0]
        seen.add(target)
        assert cause in msg and target in msg and "\n" not in msg, msg
        assert not _temp_files(tmp_path), _temp_files(tmp_path)
        _readable(out)
        assert _train(out, resume=has_checkpoint(out)) == "done"
        np.testing.assert_array_equal(load_record(out).returns, returns)
    assert {"config.yaml", "meta.json", "evals.csv", "checkpoint.pt", "returns.npy", "summary.md"} <= seen


def test_a_runtime_error_of_torch_save_keeps_the_previous_checkpoint(tmp_path, monkeypatch, reference):
    import torch

    out = tmp_path / "run"
    real, calls = torch.save, []

    def failing_save(obj, f, *args, **kwargs):  # noqa: ANN001, ANN002, ANN003
        calls.append(1)
        if len(calls) == 2:  # the second checkpoint: the first one must survive
            raise RuntimeError("[enforce fail at inline_container.cc:672] . unexpected pos 46 vs 0")
        return real(obj, f, *args, **kwargs)

    monkeypatch.setattr(torch, "save", failing_save)
    with pytest.raises(WriteError, match=r"cannot write .*checkpoint\.pt: \[enforce fail.*previous checkpoint\.pt"):
        _train(out)
    monkeypatch.setattr(torch, "save", real)
    assert not _temp_files(tmp_path)
    assert load_checkpoint(out / "checkpoint.pt")[0]["loop"]["episode"] == 3
    assert _train(out, resume=True) == "done"
    np.testing.assert_array_equal(load_record(out).returns, reference[0])


def test_a_full_disk_inside_torch_save_names_the_cause_not_torchs_message(tmp_path, monkeypatch):
    """torch.save turns the writer's OSError into 'unexpected pos ...': the error says what really happened."""
    out = tmp_path / "run"
    real, opened = rundir.open_for_write, []

    def full_at_checkpoint(path: Path, mode: str = "wb"):  # noqa: ANN202
        fh = real(path, mode)
        if ".checkpoint.pt.tmp" in Path(path).name:
            opened.append(path)

            class Full(_FailingFile):
                def write(self, data) -> int:  # noqa: ANN001 - the header passes, the payload does not
                    if len(data) == 44:
                        return self.fh.write(data)
                    raise OSError(errno.ENOSPC, os.strerror(errno.ENOSPC))

            return Full(fh, OSError())
        return fh

    monkeypatch.setattr(rundir, "open_for_write", full_at_checkpoint)
    with pytest.raises(WriteError, match="checkpoint.pt: No space left on device$"):
        _train(out)
    assert opened and not _temp_files(tmp_path)


@pytest.mark.parametrize("fault", sorted(FAULTS))
def test_the_cli_says_one_line_naming_the_file_and_the_cause(tmp_path, monkeypatch, fault):
    exc, cause = FAULTS[fault]
    faulty = Faulty(3, exc)  # after config.yaml and meta.json: the first checkpoint
    monkeypatch.setattr(rundir, "open_for_write", faulty)
    sets = [f"--set={k}={v}" for k, v in OVER.items() if k not in ("runs", "episodes")]
    res = CliRunner().invoke(
        app,
        [
            "train",
            "--preset",
            "mac",
            "--runs",
            "2",
            "--episodes",
            "6",
            "--out",
            str(tmp_path / "r"),
            "--no-progress",
            *sets,
        ],
    )
    assert res.exit_code == 2, res.output
    lines = [line for line in res.output.splitlines() if line.strip()]
    assert len(lines) == 1 and lines[0].startswith("error: cannot write"), res.output
    assert cause in lines[0] and "checkpoint.pt" in lines[0] and "Traceback" not in res.output
    assert not _temp_files(tmp_path)


@pytest.fixture(scope="module")
def finished(tmp_path_factory) -> Path:
    out = tmp_path_factory.mktemp("rep") / "run"
    assert _train(out) == "done"
    return out


@pytest.mark.parametrize("fault", EVERY_WRITE)
def test_each_write_of_a_report_fails_cleanly(tmp_path, monkeypatch, finished, fault):
    from macph.experiments.runner import write_report_folder

    exc, cause = FAULTS[fault]
    folder = tmp_path / "report"
    first = write_report_folder([finished], folder)
    before = {p.name: p.read_bytes() for p in folder.iterdir()}
    n = 1
    while True:
        faulty = Faulty(n, exc)
        monkeypatch.setattr(rundir, "open_for_write", faulty)
        try:
            write_report_folder([finished], folder)
        except WriteError as err:
            assert (
                cause in str(err)
                and faulty.hit is not None
                and faulty.hit.name.lstrip(".").split(".tmp")[0] in str(err)
            )
        else:
            break  # n is past the last write
        finally:
            monkeypatch.setattr(rundir, "open_for_write", faulty.real)
        assert not _temp_files(tmp_path)
        for p in folder.iterdir():  # every file whole: its previous bytes, or the same report written again
            assert p.name in before, p
        n += 1
        assert write_report_folder([finished], folder) == first  # a rerun is not blocked
    assert n > len(first)  # each file and the manifest failed once
