"""Resources bounded before use (threads by the machine's logical cores, memory by every size field) and the
messages that used to mislead: each one line, naming the file or field and the real cause."""

from __future__ import annotations

import os
import shutil
from pathlib import Path

import pytest
from typer.testing import CliRunner

from macph.cli import app

from ._tiny import TINY

runner = CliRunner()
CORES = os.cpu_count() or 1


def _snapshot(root: Path) -> dict[str, bytes]:
    return {str(p.relative_to(root)): (p.read_bytes() if p.is_file() else b"<dir>") for p in root.rglob("*")}


def _one_error(res, *needles: str) -> str:  # noqa: ANN001
    assert res.exit_code == 2, res.output
    lines = [line for line in res.output.splitlines() if line.strip()]
    assert len(lines) == 1 and lines[0].startswith("error:"), res.output
    for needle in needles:
        assert needle in lines[0], lines[0]
    return lines[0]


@pytest.mark.parametrize("field", ["threads", "learner.update_threads"])
@pytest.mark.parametrize("value", [CORES + 1, 100_000])
def test_threads_above_the_logical_cores_are_refused_with_the_number(tmp_path, field, value):
    before = _snapshot(tmp_path)
    res = runner.invoke(
        app, ["train", "--episodes", "4", "--out", str(tmp_path / "run"), *TINY, f"--set={field}={value}"]
    )
    _one_error(res, f"{field}={value}", f"{CORES} logical cores")
    assert _snapshot(tmp_path) == before  # no .lock, config.yaml or meta.json left


def test_threads_up_to_the_cores_train(tmp_path):
    res = runner.invoke(
        app,
        ["train", "--episodes", "4", "--out", str(tmp_path / "run"), *TINY]
        + [f"--set=threads={CORES}", f"--set=learner.update_threads={CORES}"],
    )
    assert res.exit_code == 0, res.output


@pytest.mark.parametrize(
    "sets, needle",
    [
        (["n_agents=100000"], "n_agents=100000"),
        (["learner.hidden=10000000"], "learner.hidden=10000000"),
        (["envs_per_run=1000000000"], "envs_per_run=1000000000"),
        (["learner.n_layers=100000000"], "learner.n_layers=100000000"),
        (
            ["--scenario=navigation-ns", "change_points=[1,2]", "phases=[{}, {n_obstacles: 100000000000}, {}]"],
            "n_obstacles",
        ),
        (["n_agents=3000", "learner.replay.capacity=100"], "n_agents=3000"),  # not the (small) replay
    ],
)
def test_the_memory_check_names_the_fields_that_need_the_memory(tmp_path, sets, needle):
    args = [a if a.startswith("--scenario") else f"--set={a}" for a in sets]
    res = runner.invoke(
        app,
        ["train", "--episodes", "100000000", "--out", str(tmp_path / "run"), "--no-progress"]
        + ["--set=learner.batch_size=32", "--set=learning_starts=64", "--set=learner.replay.recent=8"]
        + ["--set=tensorboard=false", *args],
    )
    _one_error(res, needle, "memory")


def test_replay_reserve_message_names_n_agents(tmp_path):
    res = runner.invoke(app, ["train", "--episodes", "4", "--out", str(tmp_path / "run"), "--set=n_agents=100000"])
    _one_error(res, "n_agents=100000")


# ------------------------------------------------------------------ item 6: messages


@pytest.fixture(scope="module")
def done_run(tmp_path_factory) -> Path:
    out = tmp_path_factory.mktemp("msg") / "run"
    res = runner.invoke(app, ["train", "--preset", "mac", "--episodes", "20", "--out", str(out), *TINY])
    assert res.exit_code == 0, res.output
    return out


def test_a_non_utf8_evals_csv_on_resume_names_the_file(done_run, tmp_path):
    run = tmp_path / "run"
    shutil.copytree(done_run, run)
    (run / "evals.csv").write_bytes(b"\xff\xfe not text")
    before = _snapshot(run)
    res = runner.invoke(app, ["train", "--resume", str(run), "--episodes", "30", "--no-progress"])
    line = _one_error(res, "evals.csv", "not UTF-8", "0xff")
    assert "codec" not in line
    assert _snapshot(run) == before


def test_compare_with_a_missing_run_names_it(done_run, tmp_path):
    missing = tmp_path / "nope"
    line = _one_error(runner.invoke(app, ["compare", str(done_run), str(missing)]), str(missing), "does not exist")
    assert "window" not in line


def test_compare_with_a_short_run_names_it_and_the_window(done_run):
    line = _one_error(runner.invoke(app, ["compare", str(done_run), str(done_run)]), str(done_run), "window M = 40")
    assert "--window" in line


@pytest.mark.parametrize("window", ["0", "-3"])
def test_compare_refuses_a_window_below_one(done_run, window):
    line = _one_error(runner.invoke(app, ["compare", str(done_run), str(done_run), "--window", window]), "--window")
    assert "runs per group" not in line
