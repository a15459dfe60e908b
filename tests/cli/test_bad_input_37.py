"""The last bad inputs: each one line ``error: ...``, a non-zero exit, nothing written or lost.

The regret command (``python -m macph.experiments.regret``) on what is not a run of its scenario, ERE whose
smallest window is the whole buffer, an episode too long to stop or checkpoint, a second stop signal before
any checkpoint, and ``macph adaptation`` on a folder without the study's runs."""

from __future__ import annotations

import json
import signal
from pathlib import Path

import pytest
from typer.testing import CliRunner

from macph.cli import app
from macph.configs import ConfigError
from macph.experiments import regret
from macph.training.config import build_config
from macph.training.state import stopped_again_message

from ._tiny import TINY

runner = CliRunner()


def _one_error(text: str, *parts: str) -> str:
    lines = [line for line in text.strip().splitlines() if line]
    assert len(lines) == 1 and lines[0].startswith("error:"), text
    assert "Traceback" not in text
    for part in parts:
        assert part in lines[0], lines[0]
    return lines[0]


def _snapshot(root: Path) -> dict[str, bytes]:
    return {str(p.relative_to(root)): p.read_bytes() for p in sorted(root.rglob("*")) if p.is_file()}


# ------------------------------------------------------------------ python -m macph.experiments.regret
@pytest.fixture(scope="module")
def communication_run(tmp_path_factory) -> Path:
    out = tmp_path_factory.mktemp("regret") / "comm"
    res = runner.invoke(
        app,
        ["train", "--preset", "maddpg", "--scenario", "communication", "--episodes", "10", "--out", str(out), *TINY],
    )
    assert res.exit_code == 0, res.output
    return out


def _regret(capsys, *args: str) -> tuple[int, str, str]:
    rc = regret.main(list(args))
    got = capsys.readouterr()
    return rc, got.out, got.err


@pytest.mark.parametrize("where", ["empty", "no-run", "missing", "file"])
def test_regret_refuses_what_is_not_a_run(tmp_path, capsys, where) -> None:
    path = tmp_path / where
    if where == "empty":
        path.mkdir()
    elif where == "no-run":
        path.mkdir()
        (path / "notes.txt").write_text("mine")
    elif where == "file":
        path.write_text("a file")
    out = tmp_path / "rho.json"
    before = _snapshot(tmp_path)
    rc, stdout, err = _regret(capsys, "--navigation", str(path), "--json", str(out))
    assert rc == 2 and stdout == ""
    _one_error(err, "--navigation", str(path))
    assert _snapshot(tmp_path) == before


def test_regret_refuses_no_run_and_no_episodes(tmp_path, capsys, communication_run) -> None:
    out = tmp_path / "rho.json"
    rc, stdout, err = _regret(capsys, "--json", str(out))
    assert rc == 2 and stdout == "" and not out.exists()
    _one_error(err, "--navigation", "--communication")
    for bad in ("0", "-3"):
        rc, stdout, err = _regret(
            capsys, "--communication", str(communication_run), "--episodes", bad, "--json", str(out)
        )
        assert rc == 2 and stdout == "" and not out.exists()
        _one_error(err, "--episodes", bad)


def test_regret_refuses_a_run_of_the_other_scenario_before_any_rho(tmp_path, capsys, communication_run) -> None:
    out = tmp_path / "rho.json"
    before = _snapshot(communication_run)
    rc, stdout, err = _regret(capsys, "--navigation", str(communication_run), "--episodes", "2", "--json", str(out))
    assert rc == 2 and stdout == "" and "rho" not in err and not out.exists()
    _one_error(err, "communication run", "not a navigation")
    # also when it comes second: the first scenario's ρ is not printed either
    rc, stdout, err = _regret(
        capsys,
        "--navigation",
        str(communication_run),
        "--communication",
        str(communication_run),
        "--episodes",
        "2",
        "--json",
        str(out),
    )
    assert rc == 2 and stdout == "" and not out.exists()
    assert _snapshot(communication_run) == before


def test_regret_refuses_a_run_without_a_checkpoint(tmp_path, capsys) -> None:
    from macph.training.config import dump_config

    run = tmp_path / "run"
    run.mkdir()
    (run / "config.yaml").write_text(dump_config(build_config("maddpg", "communication")))
    rc, stdout, err = _regret(capsys, "--communication", str(run), "--json", str(tmp_path / "rho.json"))
    assert rc == 2 and stdout == ""
    _one_error(err, "no checkpoint")


# ------------------------------------------------------------------ ERE whose smallest window is the buffer
@pytest.mark.parametrize("capacity", ["5000", "3000"])
def test_ere_with_c_min_not_below_the_capacity_is_refused(tmp_path, capacity) -> None:
    out = tmp_path / "run"
    args = ["--preset", "maddpg", "--set", "learner.ere.enabled=true", "--set", f"learner.replay.capacity={capacity}"]
    res = runner.invoke(app, ["train", *args, "--episodes", "4", "--no-progress", "--out", str(out)])
    assert res.exit_code == 2
    _one_error(res.output, "c_min", "replay.capacity", "uniform replay")
    assert not out.exists()


def test_ere_with_c_min_below_the_capacity_is_accepted() -> None:
    cfg = build_config(
        "maddpg", overrides={"learner.ere.enabled": True, "learner.replay.capacity": 5001, "learning_starts": 1024}
    )
    assert cfg.learner.ere.enabled
    off = build_config(
        "maddpg", overrides={"learner.replay.capacity": 2000, "learning_starts": 1024}
    )  # ERE off: c_min is not read
    assert not off.learner.ere.enabled


# ------------------------------------------------------------------ episodes too long to stop or checkpoint
def test_an_episode_length_above_the_limit_is_refused(tmp_path) -> None:
    out = tmp_path / "run"
    res = runner.invoke(app, ["train", "--set", "episode_length=100001", "--episodes", "2", "--out", str(out)])
    assert res.exit_code == 2
    _one_error(res.output, "episode_length=100,001", "100,000", "SIGTERM")
    assert not out.exists()
    assert (
        build_config("maddpg", overrides={"episode_length": 100_000, "learning_starts": 1024}).episode_length == 100_000
    )


@pytest.mark.parametrize(
    "env, key",
    [("vmas:balance", "max_steps"), ("mpe2.simple_spread_v4:parallel_env", "max_cycles")],
    ids=["vmas", "pettingzoo"],
)
def test_a_third_party_env_limit_above_it_is_refused_before_the_env_is_built(tmp_path, monkeypatch, env, key) -> None:
    pytest.importorskip(env.split(":")[0].split(".")[0])

    def no_build(*a, **k):  # noqa: ANN002, ANN003, ANN202
        raise AssertionError("the env was built")

    monkeypatch.setattr("macph.envs.external.probe", no_build)
    out = tmp_path / "run"
    res = runner.invoke(
        app, ["train", "--env", env, "--set", f"env_kwargs.{key}=1000000000000", "--no-progress", "--out", str(out)]
    )
    assert res.exit_code == 2
    _one_error(res.output, f"env_kwargs.{key}=1,000,000,000,000", "100,000")
    assert not out.exists()
    with pytest.raises(ConfigError, match="episode_length=1,000,000,000"):  # given as episode_length: the same
        build_config("maddpg", overrides={"env": env, "episode_length": 1_000_000_000})


# ------------------------------------------------------------------ a second stop signal
def test_a_second_signal_before_any_checkpoint_says_there_is_none(tmp_path) -> None:
    msg = stopped_again_message(signal.SIGTERM, tmp_path)
    assert "SIGTERM" in msg and "keeping the last complete checkpoint" not in msg
    assert "none to resume" in msg and "from scratch" in msg
    (tmp_path / "checkpoint.pt").write_bytes(b"x")
    msg = stopped_again_message(signal.SIGINT, tmp_path)
    assert "SIGINT" in msg and "keeping the last complete checkpoint" in msg and f"--resume {tmp_path}" in msg


# ------------------------------------------------------------------ macph adaptation without the study's runs
@pytest.mark.parametrize("content", ["empty", "other protocols", "foreign files"])
def test_adaptation_refuses_a_folder_without_study_runs(tmp_path, content) -> None:
    results = tmp_path / "results"
    results.mkdir()
    if content == "other protocols":
        (results / "table2" / "some-job").mkdir(parents=True)
        (results / "table2" / "some-job" / "config.yaml").write_text("preset: maddpg\n")
    elif content == "foreign files":
        (results / "suite-navigation").mkdir()
        (results / "suite-navigation" / "draft.txt").write_text("mine")
    report = tmp_path / "ADAPTATION.md"
    before = _snapshot(tmp_path)
    res = runner.invoke(app, ["adaptation", str(results), "--out", str(report)])
    assert res.exit_code == 2
    _one_error(res.output, str(results), "no runs of the adaptation study", "macph reproduce suite-navigation")
    assert not report.exists() and _snapshot(tmp_path) == before


def test_adaptation_keeps_an_existing_report_when_it_refuses(tmp_path) -> None:
    from macph.experiments.adaptation_claims import MARKER

    report = tmp_path / "ADAPTATION.md"
    report.write_text("my findings\n" + MARKER + "\nold tables\n")
    (tmp_path / "results").mkdir()
    res = runner.invoke(app, ["adaptation", str(tmp_path / "results"), "--out", str(report)])
    assert res.exit_code == 2 and report.read_text() == "my findings\n" + MARKER + "\nold tables\n"
    assert json.dumps(sorted(p.name for p in tmp_path.iterdir())) == json.dumps(["ADAPTATION.md", "results"])
