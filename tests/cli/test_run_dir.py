"""Run directories: no stuck state, resume checks what it resumes, eval never writes, divergence fails."""

from __future__ import annotations

import shutil
from pathlib import Path

import pytest
import yaml
from typer.testing import CliRunner

from macph.cli import app

from ._tiny import TINY

runner = CliRunner()


def _train(out: Path, *extra: str, episodes: int = 20):  # noqa: ANN202
    return runner.invoke(
        app,
        [
            "train",
            "--preset",
            "macph",
            "--scenario",
            "navigation",
            "--runs",
            "2",
            "--episodes",
            str(episodes),
            "--out",
            str(out),
            *TINY,
            *extra,
        ],
    )


@pytest.fixture(scope="module")
def done_run(tmp_path_factory) -> Path:
    out = tmp_path_factory.mktemp("rd") / "run"
    res = _train(out)
    assert res.exit_code == 0, res.output
    return out


def _copy(src: Path, dst: Path) -> Path:
    shutil.copytree(src, dst)
    return dst


@pytest.mark.parametrize(
    "flags",
    [
        ["--preset", "maddpg"],
        ["--runs", "7"],
        ["--set", "learner.lr=0.5"],
        ["--overwrite"],
        ["--out", "elsewhere"],
        ["--seed", "3"],
    ],
)
def test_resume_refuses_flags_that_would_change_the_run(done_run: Path, flags: list[str]) -> None:
    res = runner.invoke(app, ["train", "--resume", str(done_run), *flags, "--no-progress"])
    assert res.exit_code == 2 and res.output.startswith("error:") and flags[0] in res.output
    assert len(res.output.strip().splitlines()) == 1


def test_resume_refuses_an_edited_config(done_run: Path, tmp_path: Path) -> None:
    run = _copy(done_run, tmp_path / "run")
    cfg = yaml.safe_load((run / "config.yaml").read_text())
    cfg["learner"]["hidden"] = 32
    cfg["learner"]["lr"] = 0.02
    (run / "config.yaml").write_text(yaml.safe_dump(cfg, sort_keys=False))
    res = runner.invoke(app, ["train", "--resume", str(run), "--episodes", "30", "--no-progress"])
    assert res.exit_code == 2 and res.output.startswith("error:"), res.output
    assert "learner.hidden" in res.output and "learner.lr" in res.output
    cfg["preset"] = "maddpg"  # a label the learner contradicts (its switches are MACPH's)
    (run / "config.yaml").write_text(yaml.safe_dump(cfg, sort_keys=False))
    res = runner.invoke(app, ["train", "--resume", str(run), "--episodes", "30", "--no-progress"])
    assert res.exit_code == 2 and "is preset 'macph'" in res.output, res.output


def test_resume_refuses_a_checkpoint_of_another_run(done_run: Path, tmp_path: Path) -> None:
    other = tmp_path / "other"
    assert _train(other, "--seed", "5").exit_code == 0
    run = _copy(done_run, tmp_path / "run")
    shutil.copy(other / "checkpoint.pt", run / "checkpoint.pt")
    res = runner.invoke(app, ["train", "--resume", str(run), "--episodes", "30", "--no-progress"])
    assert res.exit_code == 2 and "seed" in res.output and "not the run" in res.output


def test_eval_writes_nothing_and_uses_prev_with_a_warning(done_run: Path, tmp_path: Path) -> None:
    run = _copy(done_run, tmp_path / "run")
    before = {p.name: p.read_bytes() for p in run.iterdir() if p.is_file()}
    res = runner.invoke(app, ["eval", str(run), "--episodes", "2"])
    assert res.exit_code == 0, res.output
    assert {p.name: p.read_bytes() for p in run.iterdir() if p.is_file()} == before
    shutil.copy(run / "checkpoint.pt", run / "checkpoint.pt.prev")
    (run / "checkpoint.pt").unlink()
    res = runner.invoke(app, ["eval", str(run), "--episodes", "2"])
    assert res.exit_code == 0 and "warning" in res.output and ".prev" in res.output, res.output


def test_a_directory_without_a_checkpoint_restarts(tmp_path: Path) -> None:
    run = tmp_path / "run"
    assert _train(run, episodes=8).exit_code == 0
    for name in ("checkpoint.pt", "checkpoint.pt.prev", "returns.npy", "meta.json", "evals.csv"):
        (run / name).unlink(missing_ok=True)  # as if killed before the first checkpoint
    (run / ".checkpoint.pt.tmp12345").write_bytes(b"half a checkpoint")
    res = _train(run, episodes=8)  # the same run again: starts from scratch
    assert res.exit_code == 0 and "from scratch" in res.output, res.output
    assert not (run / ".checkpoint.pt.tmp12345").exists()
    (run / "checkpoint.pt").unlink()
    (run / "checkpoint.pt.prev").unlink(missing_ok=True)
    res = runner.invoke(app, ["train", "--resume", str(run), "--no-progress"])
    assert res.exit_code == 0 and "from scratch" in res.output, res.output
    assert (run / "checkpoint.pt").exists()


def test_every_run_diverging_is_a_failure_not_an_interruption(tmp_path: Path) -> None:
    run = tmp_path / "run"
    res = _train(run, "--set", "learner.lr=1e38", episodes=12)  # finite, but the first update overflows
    assert res.exit_code == 3, res.output
    assert "interrupted" not in res.output and "every run stopped" in res.output
    assert "last-good" not in res.output or (run / "checkpoint.run0-last-good.pt").exists()
    assert '"status": "failed"' in (run / "meta.json").read_text()


@pytest.mark.parametrize("command", ["render", "report"])
def test_an_unwritable_output_location_is_one_error_line(done_run: Path, command: str) -> None:
    args = [command, str(done_run), "--out", "/proc/macph-out"]  # /proc refuses new entries, root included
    res = runner.invoke(app, args)
    assert res.exit_code == 2 and res.output.startswith("error:") and len(res.output.strip().splitlines()) == 1
