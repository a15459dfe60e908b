"""Every kind of bad input: one line `error: ...` naming the field, exit status 2, nothing written."""

import pytest
from typer.testing import CliRunner

from macph.cli import app

runner = CliRunner()

TINY = ["--episodes", "4", "--runs", "1", "--no-progress"]

CASES = [
    (["--preset", "nope"], "preset"),
    (["--scenario", "maze"], "scenario"),
    (["--set", "learner.bogus=1"], "learner.bogus"),
    (["--set", "bogus=1"], "bogus"),
    (["--set", "runs=two"], "runs"),
    (["--set", "learner.lr=fast"], "learner.lr"),
    (["--set", "episodes=0"], "episodes"),
    (["--set", "runs=-1"], "runs"),
    (["--set", "learner.batch_size=0"], "batch_size"),
    (["--set", "learner.replay.capacity=0"], "capacity"),
    (["--set", "learner.replay.recent=0"], "recent"),
    (["--set", "learner.replay.recent=1024"], "recent"),
    (["--set", "learner.replay.capacity=512"], "capacity"),
    (["--set", "episode_length=0"], "episode_length"),
    (["--set", "learner.gamma=1.0"], "gamma"),
    (["--set", "learner.gamma=-0.1"], "gamma"),
    (["--set", "learner.lr=0"], "lr"),
    (["--set", "learner.apsn.sigma0=0"], "sigma0"),
    (["--set", "learner.apsn.sigma_des=-1"], "sigma_des"),
    (["--set", "learner.apsn.alpha=1.0"], "alpha"),
    (["--set", "learner.huber_delta=0"], "huber_delta"),
    (["--set", "learner.replay.alpha=-0.5"], "alpha"),
    (["--set", "learner.replay.beta0=1.5"], "beta0"),
    (["--scenario", "navigation-ns", "--set", "change_points=[3,2]"], "change_points"),
    (["--scenario", "navigation-ns", "--set", "change_points=[2,10]"], "change_points"),
    (["--scenario", "navigation", "--set", "change_points=[2]"], "change_points"),
    (["--set", "oops"], "KEY=VALUE"),
]


@pytest.mark.parametrize("args, field", CASES, ids=[" ".join(a) for a, _ in CASES])
def test_bad_train_input(tmp_path, args, field):
    out = tmp_path / "run"
    result = runner.invoke(app, ["train", *TINY, "--out", str(out), *args])
    assert result.exit_code == 2, result.output
    lines = [l for l in result.output.strip().splitlines() if l]
    assert len(lines) == 1 and lines[0].startswith("error:"), result.output
    assert field in lines[0]
    assert "Traceback" not in result.output
    assert not out.exists()


def test_malformed_yaml(tmp_path):
    bad = tmp_path / "c.yaml"
    bad.write_text("runs: [1, 2\nepisodes: 3\n")
    result = runner.invoke(app, ["train", "--config", str(bad), "--out", str(tmp_path / "r"), "--no-progress"])
    assert result.exit_code == 2 and result.output.startswith("error:") and "YAML" in result.output


def test_resume_on_directory_without_run(tmp_path):
    result = runner.invoke(app, ["train", "--resume", str(tmp_path), "--no-progress"])
    assert result.exit_code == 2 and "holds no run" in result.output


def test_unknown_reproduce_target(tmp_path):
    result = runner.invoke(app, ["reproduce", "table9", "--out", str(tmp_path)])
    assert result.exit_code == 2 and "table9" in result.output
