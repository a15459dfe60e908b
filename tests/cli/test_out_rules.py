"""Nothing is deleted or overwritten that the project did not write there: the ``--out`` rules of train, report,
render, claims and reproduce (``macph.outdir``), and ``--overwrite`` moving old contents to a dated sibling."""

from __future__ import annotations

import shutil
from pathlib import Path

import numpy as np
import pytest
from typer.testing import CliRunner

from macph.cli import app
from macph.outdir import MANIFEST, is_moved_aside

from ._tiny import TINY

runner = CliRunner()


def _train(out: Path | str, *extra: str, episodes: int = 10):  # noqa: ANN202
    return runner.invoke(
        app, ["train", "--preset", "mac", "--episodes", str(episodes), "--out", str(out), *TINY, *extra]
    )


def _snapshot(root: Path) -> dict[str, bytes]:
    return {str(p.relative_to(root)): (p.read_bytes() if p.is_file() else b"<dir>") for p in root.rglob("*")}


def _one_error(res, *needles: str) -> str:  # noqa: ANN001
    assert res.exit_code == 2, res.output
    lines = [line for line in res.output.splitlines() if line.strip()]
    assert len(lines) == 1 and lines[0].startswith("error:"), res.output
    for needle in needles:
        assert needle in lines[0], lines[0]
    return lines[0]


def _siblings(path: Path) -> list[Path]:
    return sorted(p for p in path.parent.iterdir() if p.name.startswith(path.name + ".old-"))


@pytest.fixture(scope="module")
def done_run(tmp_path_factory) -> Path:
    out = tmp_path_factory.mktemp("out") / "run"
    assert _train(out).exit_code == 0
    return out


# ------------------------------------------------------------------ train --out


def test_a_folder_of_the_users_files_is_refused_and_kept(tmp_path):
    notes = tmp_path / "notes"
    notes.mkdir()
    (notes / "summary.md").write_text("my notes")
    (notes / "returns.npy").write_bytes(b"mine")
    before = _snapshot(tmp_path)
    line = _one_error(_train(notes), str(notes), "summary.md", "--overwrite")
    assert "holds no run" in line
    assert _snapshot(tmp_path) == before  # not even a .lock


def test_overwrite_moves_the_old_contents_to_a_dated_sibling(tmp_path):
    notes = tmp_path / "notes"
    notes.mkdir()
    (notes / "summary.md").write_text("my notes")
    res = _train(notes, "--overwrite")
    assert res.exit_code == 0, res.output
    (moved,) = _siblings(notes)
    assert (moved / "summary.md").read_text() == "my notes" and is_moved_aside(moved)
    assert "my notes" not in (notes / "summary.md").read_text()


def test_an_empty_out_value_is_refused_everywhere(tmp_path, done_run):
    cwd_before = _snapshot(tmp_path)
    for args in (
        ["train", "--episodes", "4", "--out", ""],
        ["train", "--resume", ""],
        ["report", str(done_run), "--out", ""],
        ["render", str(done_run), "--out", " "],
        ["claims", str(tmp_path), "--out", ""],
        ["reproduce", "table4", "--scale", "0.001", "--out", ""],
        ["demo", "--out", ""],
    ):
        _one_error(runner.invoke(app, args), "is empty")
    assert _snapshot(tmp_path) == cwd_before


def test_an_empty_folder_or_one_with_only_stale_leftovers_is_fine(tmp_path):
    empty = tmp_path / "empty"
    empty.mkdir()
    assert _train(empty, episodes=4).exit_code == 0
    stale = tmp_path / "stale"
    stale.mkdir()
    (stale / ".lock").touch()
    (stale / ".checkpoint.pt.tmp999999").write_bytes(b"half a checkpoint")
    assert _train(stale, episodes=4).exit_code == 0
    assert not (stale / ".checkpoint.pt.tmp999999").exists()


def test_a_run_whose_checkpoints_are_gone_restarts_with_its_records_moved_aside(done_run, tmp_path):
    run = tmp_path / "run"
    shutil.copytree(done_run, run)
    old_returns = (run / "returns.npy").read_bytes()
    for name in ("checkpoint.pt", "checkpoint.pt.prev"):
        (run / name).unlink(missing_ok=True)
    res = _train(run)
    assert res.exit_code == 0, res.output
    assert "records of 10 episodes" in res.output and "checkpoints" in res.output and "missing" in res.output
    assert "stopped before its first one" not in res.output
    (moved,) = _siblings(run)
    assert (moved / "returns.npy").read_bytes() == old_returns and (moved / "config.yaml").exists()
    (run / "checkpoint.pt").unlink()
    (run / "checkpoint.pt.prev").unlink(missing_ok=True)
    res = runner.invoke(app, ["train", "--resume", str(run), "--no-progress"])  # resume: the same rule
    assert res.exit_code == 0 and "moved to" in res.output, res.output
    assert len(_siblings(run)) == 2


def test_overwrite_of_another_run_moves_it_aside(done_run, tmp_path):
    run = tmp_path / "run"
    shutil.copytree(done_run, run)
    res = _train(run, "--seed", "3", "--overwrite")
    assert res.exit_code == 0, res.output
    (moved,) = _siblings(run)
    assert (moved / "checkpoint.pt").exists() and "seed: 0" in (moved / "config.yaml").read_text()


def test_reports_do_not_count_moved_aside_runs(done_run, tmp_path):
    from macph.experiments.runner import find_run_dirs

    shutil.copytree(done_run, tmp_path / "runs" / "a")
    shutil.copytree(done_run, tmp_path / "runs" / "a.old-20250101-120000")
    assert find_run_dirs([tmp_path / "runs"]) == [tmp_path / "runs" / "a"]
    assert find_run_dirs([tmp_path / "runs" / "a.old-20250101-120000"])  # named itself: counted


# ------------------------------------------------------------------ report / render --out


def test_report_refuses_a_folder_of_other_files_and_rewrites_its_own(done_run, tmp_path):
    mine = tmp_path / "mine"
    mine.mkdir()
    (mine / "report.md").write_text("my own report")
    before = _snapshot(tmp_path)
    _one_error(runner.invoke(app, ["report", str(done_run), "--out", str(mine)]), "report.md", "--overwrite")
    assert _snapshot(tmp_path) == before
    rep = tmp_path / "rep"
    assert runner.invoke(app, ["report", str(done_run), "--out", str(rep)]).exit_code == 0
    assert (rep / MANIFEST).exists()
    (rep / "notes.txt").write_text("kept")  # a file the report never writes: allowed beside it, left alone
    assert runner.invoke(app, ["report", str(done_run), "--out", str(rep)]).exit_code == 0  # its own folder
    assert (rep / "notes.txt").read_text() == "kept"
    (rep / "report.md").write_text("edited by hand")  # changed since macph wrote it: refused
    _one_error(runner.invoke(app, ["report", str(done_run), "--out", str(rep)]), "report.md")
    res = runner.invoke(app, ["report", str(done_run), "--out", str(rep), "--overwrite"])
    assert res.exit_code == 0, res.output
    (moved,) = _siblings(rep)
    assert (moved / "report.md").read_text() == "edited by hand" and (moved / "notes.txt").exists()


def test_a_report_folder_from_before_the_manifest_is_recognised(done_run, tmp_path):
    rep = tmp_path / "rep"
    assert runner.invoke(app, ["report", str(done_run), "--out", str(rep)]).exit_code == 0
    (rep / MANIFEST).unlink()  # as an older macph left it
    assert runner.invoke(app, ["report", str(done_run), "--out", str(rep)]).exit_code == 0


def test_the_committed_report_folders_stay_writable():
    from macph.outdir import REPORT_NAMES, _foreign, _legacy_report

    root = Path(__file__).resolve().parents[2] / "results" / "scale1"
    folders = sorted(root.glob("*/report"))
    if not folders:
        pytest.skip("no committed reports")
    for folder in folders:
        assert _foreign(folder, REPORT_NAMES, _legacy_report) == [], folder


def test_render_refuses_a_folder_of_other_files(done_run, tmp_path):
    other = tmp_path / "other"
    other.mkdir()
    (other / "episode-phase0.gif").write_bytes(b"my gif")
    _one_error(runner.invoke(app, ["render", str(done_run), "--out", str(other)]), "episode-phase0.gif")
    assert (other / "episode-phase0.gif").read_bytes() == b"my gif"
    gifs = tmp_path / "gifs"
    assert runner.invoke(app, ["render", str(done_run), "--out", str(gifs)]).exit_code == 0
    assert runner.invoke(app, ["render", str(done_run), "--out", str(gifs)]).exit_code == 0  # its own folder


# ------------------------------------------------------------------ claims / reproduce --out


def test_claims_refuses_a_file_it_did_not_write(tmp_path):
    from macph.experiments.reproduction import MARKER

    results = tmp_path / "results"
    results.mkdir()
    notes = tmp_path / "NOTES.md"
    notes.write_text("my notes, no marker")
    _one_error(runner.invoke(app, ["claims", str(results), "--out", str(notes)]), "NOTES.md", "marker")
    assert notes.read_text() == "my notes, no marker"
    mine = tmp_path / "REPRODUCTION.md"
    mine.write_text("hand-written head\n" + MARKER + "\nold tables\n")
    assert runner.invoke(app, ["claims", str(results), "--out", str(mine)]).exit_code == 0
    text = mine.read_text()
    assert text.startswith("hand-written head\n" + MARKER) and "old tables" not in text
    res = runner.invoke(app, ["claims", str(results), "--out", str(notes), "--overwrite"])
    assert res.exit_code == 0, res.output
    (moved,) = _siblings(notes)
    assert moved.read_text() == "my notes, no marker" and MARKER in notes.read_text()


def test_adaptation_refuses_a_file_it_did_not_write(tmp_path):
    from macph.experiments.adaptation_claims import MARKER
    from macph.experiments.protocols import PROTOCOLS
    from macph.experiments.records import write_record

    results = tmp_path / "results"
    job = PROTOCOLS["suite-navigation"].jobs[0].name  # one run of the study: a report to write
    write_record(
        results / "suite-navigation" / job,
        {"preset": "maddpg", "scenario": "navigation-ns", "runs": 1, "episodes": 4},
        np.zeros((1, 2)),
    )
    notes = tmp_path / "NOTES.md"
    notes.write_text("my notes, no marker")
    _one_error(runner.invoke(app, ["adaptation", str(results), "--out", str(notes)]), "NOTES.md", "marker")
    assert notes.read_text() == "my notes, no marker"
    _one_error(runner.invoke(app, ["adaptation", str(results), "--out", ""]), "is empty")
    res = runner.invoke(app, ["adaptation", str(results), "--out", str(notes), "--overwrite"])
    assert res.exit_code == 0, res.output
    (moved,) = _siblings(notes)
    assert moved.read_text() == "my notes, no marker" and MARKER in notes.read_text()


def test_reproduce_refuses_foreign_job_folders_before_any_training(tmp_path):
    from macph.experiments.protocols import PROTOCOLS

    job = PROTOCOLS["table4"].jobs[0].name
    folder = tmp_path / "results" / "table4" / job
    folder.mkdir(parents=True)
    (folder / "draft.txt").write_text("mine")
    before = _snapshot(tmp_path)
    _one_error(
        runner.invoke(app, ["reproduce", "table4", "--scale", "0.001", "--out", str(tmp_path / "results")]),
        "draft.txt",
        "--overwrite",
    )
    assert _snapshot(tmp_path) == before  # no job trained, nothing written
    (tmp_path / "results" / "table4" / job / "draft.txt").unlink()
    (tmp_path / "results" / "table4" / "protocol.json").write_text('{"name": "someone else"}')
    _one_error(
        runner.invoke(app, ["reproduce", "table4", "--scale", "0.001", "--out", str(tmp_path / "results")]),
        "protocol.json",
    )


def test_two_writers_of_one_output_folder_write_one_after_the_other(tmp_path):
    """The second writer waits for the first to finish and record its files, then checks the folder again and
    writes: the manifest afterwards matches every file, so a third call may write there (before the lock the
    second writer's manifest recorded hashes of files the first had replaced, and the folder was refused)."""
    import threading
    import time

    from macph.outdir import REPORT_NAMES, claim_output_folder, output_folder

    out = tmp_path / "report"
    first_inside = threading.Event()
    order: list[str] = []

    def first() -> None:
        with output_folder(out, "--out", REPORT_NAMES, overwrite=False) as written:
            first_inside.set()
            time.sleep(0.3)  # the second writer is waiting on the lock meanwhile
            (out / "report.md").write_text("first\n")
            written.append(out / "report.md")
            order.append("first done")

    t = threading.Thread(target=first)
    t.start()
    assert first_inside.wait(5)
    with output_folder(out, "--out", REPORT_NAMES, overwrite=False) as written:
        order.append("second inside")
        assert (out / "report.md").read_text() == "first\n"  # the first had finished before this got in
        (out / "report.md").write_text("second\n")
        written.append(out / "report.md")
    t.join()
    assert order == ["first done", "second inside"]
    claim_output_folder(out, "--out", REPORT_NAMES, overwrite=False)  # not refused: the manifest matches
    import hashlib
    import json

    manifest = json.loads((out / MANIFEST).read_text())
    assert manifest["incomplete"] is False
    assert manifest["files"] == {"report.md": hashlib.sha256(b"second\n").hexdigest()}


def test_a_writer_waiting_on_a_folder_that_the_first_removed_writes_a_new_one(tmp_path):
    """A first writer that fails in a folder it created removes it; the waiting writer then creates the folder
    again and writes there (it does not write into the removed folder's ghost)."""
    import threading
    import time

    from macph.outdir import REPORT_NAMES, output_folder

    out = tmp_path / "report"
    first_inside = threading.Event()

    def first() -> None:
        with pytest.raises(RuntimeError), output_folder(out, "--out", REPORT_NAMES, overwrite=False):
            first_inside.set()
            time.sleep(0.3)
            raise RuntimeError("the report failed")

    t = threading.Thread(target=first)
    t.start()
    assert first_inside.wait(5)
    with output_folder(out, "--out", REPORT_NAMES, overwrite=False) as written:
        (out / "report.md").write_text("second\n")
        written.append(out / "report.md")
    t.join()
    assert (out / "report.md").read_text() == "second\n"
    assert sorted(p.name for p in out.iterdir()) == [MANIFEST, "report.md"]
