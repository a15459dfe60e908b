"""The code revision behind every run: ``meta.json``'s ``environment.code`` (the checkout's commit and whether
its files differed), a resume under another commit recorded in ``revisions``, records that read both back, and
``macph compare``'s note when two runs come from different code."""

from __future__ import annotations

import json
import shutil
import subprocess
from pathlib import Path

import numpy as np
import pytest
from typer.testing import CliRunner

import macph
from macph import provenance
from macph.cli import app
from macph.experiments.records import load_record, write_record
from macph.training import run_training
from macph.training.checkpoint import load_checkpoint
from macph.training.config import build_config
from macph.training.loop import Trainer

REPO = Path(macph.__file__).resolve().parents[1]


def _head() -> str:
    """This checkout's commit (the test needs git and a checkout)."""
    if shutil.which("git") is None:
        pytest.skip("git is not installed")
    got = subprocess.run(["git", "-C", str(REPO), "rev-parse", "HEAD"], capture_output=True, text=True)
    if got.returncode != 0:
        pytest.skip("macph is not imported from a git checkout here")
    return got.stdout.strip()


def _paused(tmp_path: Path, tiny: dict) -> Path:
    cfg = build_config("maddpg", "navigation", overrides={**tiny, "runs": 1, "episodes": 20})
    t = Trainer(cfg, tmp_path / "run", progress=False, log=lambda m: None)
    assert t.train(until=10) == "paused"
    t.release()
    return tmp_path / "run"


def test_meta_and_checkpoint_record_the_commit_of_this_checkout(tmp_path, tiny) -> None:
    from macph.provenance import code_revision

    code_revision.cache_clear()  # read once per process: a commit made since this process began is not in it
    head = _head()
    out = _paused(tmp_path, tiny)
    code = json.loads((out / "meta.json").read_text())["environment"]["code"]
    assert code["commit"] == head and code["version"] == macph.__version__ and isinstance(code["dirty"], bool)
    assert load_checkpoint(out / "checkpoint.pt")[0]["code"] == code
    rec = load_record(out)
    assert rec.code == code and rec.code_revisions == (head,)


def test_without_git_the_record_has_the_version_alone(monkeypatch) -> None:
    provenance.code_revision.cache_clear()
    try:
        monkeypatch.setenv("PATH", "")  # no git to run: never an error
        assert provenance.code_revision() == {"version": macph.__version__, "commit": None, "dirty": None}
        assert provenance.environment()["code"]["commit"] is None
        assert provenance.revision_id(provenance.code_revision()) == f"version {macph.__version__}"
    finally:
        provenance.code_revision.cache_clear()


def test_code_revision_runs_git_once_per_process(monkeypatch) -> None:
    provenance.code_revision.cache_clear()
    calls = []
    real = provenance._git
    monkeypatch.setattr(provenance, "_git", lambda *a: calls.append(a) or real(*a))
    try:
        first = provenance.code_revision()
        n = len(calls)
        assert provenance.code_revision() == first and len(calls) == n <= 3
    finally:
        provenance.code_revision.cache_clear()


def _other_code(monkeypatch, commit: str) -> dict:
    other = {"version": macph.__version__, "commit": commit, "dirty": False}
    for module in ("macph.provenance", "macph.training.run_dir", "macph.training.state"):
        monkeypatch.setattr(f"{module}.code_revision", lambda: dict(other))
    return other


def test_a_resume_under_another_commit_is_recorded(tmp_path, tiny, monkeypatch, capsys) -> None:
    head = _head()
    out = _paused(tmp_path, tiny)
    assert json.loads((out / "meta.json").read_text())["revisions"] == []
    new = "f" * 40
    _other_code(monkeypatch, new)
    assert run_training(resume=out, progress=False)[0] == "done"
    assert "under code revision " + new in capsys.readouterr().err
    meta = json.loads((out / "meta.json").read_text())
    assert meta["revisions"] == [{"episode": 10, "from": head, "to": new}]
    assert meta["environment"]["code"]["commit"] == new
    assert load_record(out).code_revisions == (head, new)


def test_a_resume_under_the_same_commit_records_none(tmp_path, tiny) -> None:
    _head()
    out = _paused(tmp_path, tiny)
    assert run_training(resume=out, progress=False)[0] == "done"
    assert json.loads((out / "meta.json").read_text())["revisions"] == []


def test_records_without_the_fields_read_as_unrecorded(tmp_path) -> None:
    d = write_record(
        tmp_path / "old", {"preset": "maddpg", "scenario": "navigation", "runs": 1, "episodes": 2}, [[0, 1]]
    )
    rec = load_record(d)
    assert rec.code is None and rec.code_revisions == ()


def _record(path: Path, offset: float, code: dict | None, revisions: list | None = None) -> Path:
    rng = np.random.default_rng(int(offset) + 100)
    cfg = {"preset": "maddpg", "scenario": "navigation", "runs": 5, "episodes": 400, "eval_every": 10}
    meta: dict = {} if code is None else {"environment": {"code": code}}
    if revisions is not None:
        meta["revisions"] = revisions
    write_record(path, cfg, rng.normal(offset, 1.0, size=(5, 400)), meta)
    return path


def _compare(a: Path, b: Path) -> list[str]:
    res = CliRunner().invoke(app, ["compare", str(a), str(b), "--reps", "500"])
    assert res.exit_code == 0, res.output
    return [line for line in res.output.splitlines() if line.startswith("note:")]


def test_compare_notes_runs_from_different_or_unrecorded_code(tmp_path) -> None:
    one = {"version": "0.1.0", "commit": "a" * 40, "dirty": False}
    two = {"version": "0.1.0", "commit": "b" * 40, "dirty": False}
    a, same = _record(tmp_path / "a", -50.0, one), _record(tmp_path / "same", -60.0, one)
    assert _compare(a, same) == []
    (note,) = _compare(a, _record(tmp_path / "b", -60.0, two))
    assert "different code revisions" in note and "aaaaaaaaaa" in note and "bbbbbbbbbb" in note
    (note,) = _compare(a, _record(tmp_path / "old", -60.0, None))
    assert str(tmp_path / "old") in note and "records the code revision" in note
    resumed = _record(tmp_path / "r", -60.0, two, [{"episode": 200, "from": "a" * 40, "to": "b" * 40}])
    (note,) = _compare(a, resumed)
    assert "aaaaaaaaaa then bbbbbbbbbb" in note
