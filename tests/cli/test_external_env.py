"""``macph train --env module:callable``: a third-party PettingZoo env end to end, and its refusals.

Every refusal is one ``error:`` line, exit status 2, and nothing created (as ``test_battery.py``).
"""

from __future__ import annotations

from pathlib import Path

import pytest
from typer.testing import CliRunner

from macph.cli import app

from ._tiny import TINY
from .test_battery import _assert_refused, _snapshot

pytest.importorskip("mpe2")

runner = CliRunner()
SPEAKER = "mpe2.simple_speaker_listener_v4:parallel_env"
TAG = "mpe2.simple_tag_v4:parallel_env"


@pytest.fixture(scope="module")
def run_dir(tmp_path_factory) -> Path:
    out = tmp_path_factory.mktemp("ext") / "run"
    res = runner.invoke(
        app,
        ["train", "--preset", "maddpg", "--env", TAG, "--set", "env_kwargs.num_good=1"]
        + ["--episodes", "10", "--runs", "2", "--out", str(out), *TINY],
    )
    assert res.exit_code == 0, res.output
    assert f"maddpg on {TAG}" in res.output  # the summary is printed
    assert (out / "curve.png").exists() and (out / "returns.npy").exists()
    return out


def test_eval_and_render_a_run_on_a_third_party_env(run_dir: Path, tmp_path: Path) -> None:
    res = runner.invoke(app, ["eval", str(run_dir), "--episodes", "2"])
    assert res.exit_code == 0, res.output
    assert "phase 0" in res.output and "run 1" in res.output and "mean" in res.output
    res = runner.invoke(app, ["render", str(run_dir), "--out", str(tmp_path), "--run-index", "1"])
    assert res.exit_code == 0, res.output
    assert (tmp_path / "episode-phase0.gif").read_bytes()[:3] == b"GIF"


def test_resume_and_extend(run_dir: Path) -> None:
    res = runner.invoke(app, ["train", "--resume", str(run_dir), "--episodes", "12", "--no-progress"])
    assert res.exit_code == 0, res.output
    assert "2 run(s) x 12 episodes" in res.output


def test_resume_refuses_env(run_dir: Path) -> None:
    res = runner.invoke(app, ["train", "--resume", str(run_dir), "--env", SPEAKER])
    assert res.exit_code == 2 and res.output.startswith("error:") and "--env" in res.output


REFUSED: list[tuple[list[str], str]] = [
    (["--env", "no_such_module_abc:parallel_env"], "cannot import module 'no_such_module_abc'"),
    (["--env", "mpe2.simple_spread_v4:nope"], "has no attribute 'nope'"),
    (["--env", "mpe2.simple_spread_v4"], "module:callable"),
    (["--env", ""], "--env must name an env"),
    (["--env", "tests.envs.test_external:NOT_CALLABLE"], "not a callable"),
    (["--env", "tests.envs.test_external:not_an_env"], "not a PettingZoo ParallelEnv"),
    (["--env", "mpe2.simple_spread_v4:env"], "AEC env"),
    (["--env", "tests.envs.test_external:multidiscrete_factory"], "agent 'c': action space MultiDiscrete"),
    (["--env", SPEAKER, "--set", "env_kwargs.bogus=1"], "bogus"),
    (["--env", SPEAKER, "--set", "learner.share_params=true"], "share_params"),
    (["--env", SPEAKER, "--scenario", "navigation"], "exclude each other"),
    (["--env", "tests.envs.test_external:Tiny", "--set", "env_kwargs.max_cycles=null"], "episode_length"),
    (["--set", "reward=team"], "needs env"),
    (["--set", "env_kwargs.num_good=1"], "env_kwargs needs env"),
    (["--scenario", "external"], "set env"),
    (["--env", SPEAKER, "--set", "reward=mine"], "reward"),
]


@pytest.mark.parametrize("args, needle", REFUSED, ids=[" ".join(a) for a, _ in REFUSED])
def test_bad_env_input_is_one_error_line_and_creates_nothing(tmp_path: Path, args: list[str], needle: str) -> None:
    before = _snapshot(tmp_path)
    result = runner.invoke(app, ["train", "--episodes", "4", "--no-progress", "--out", str(tmp_path / "run"), *args])
    _assert_refused(result, tmp_path, before, needle)
