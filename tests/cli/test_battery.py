"""A battery of malformed inputs: each one is a single ``error:`` line, exit status 2, and nothing created.

Every case trains (or would train) into ``<tmp>/run``; after the refusal that path must not exist and
nothing else in ``<tmp>`` may have changed.
"""

from __future__ import annotations

import os
import subprocess
import sys
from pathlib import Path

import pytest
from typer.testing import CliRunner

from macph.cli import app

runner = CliRunner()
NS = ["--scenario", "navigation-ns"]


def S(text: str) -> list[str]:  # noqa: N802 - reads like the flag
    return ["--set", text]


BATTERY: list[tuple[list[str], str]] = [
    # the schedule
    (NS + S("change_scale=.inf"), "change_scale"),
    (NS + S("change_scale=.nan"), "change_scale"),
    (NS + S("change_scale=0"), "change_scale"),
    (NS + S("change_scale=-2"), "change_scale"),
    (NS + S("change_points=[0,5]"), "change_points"),
    (NS + S("change_points=[a]"), "change_points"),
    (NS + S("change_points=7"), "change_points"),
    # sizes that cannot fit in memory
    (["--episodes", "100000000000"], "memory"),
    (["--runs", "100000000"], "memory"),
    (S("learner.replay.capacity=1e12"), "capacity"),
    (S("n_agents=100000"), "memory"),
    # a preset label the learner contradicts
    (["--preset", "maddpg"] + S("learner.critic_loss=huber"), "is preset 'mah'"),
    (["--preset", "mac"] + S("learner.replay.kind=uniform"), "is preset 'maddpg'"),
    # devices and per-run values
    (S("device=gpu"), "device must be"),
    *([(S("device=cuda"), "not available")] if not __import__("torch").cuda.is_available() else []),
    (S("learner.apsn.sigma0=[0.1,0.2]"), "per-run values"),
    (S("learner.replay.recent=[]"), "non-empty"),
    (S("learner.hidden=1e7"), "memory"),
    # whole groups given the wrong shape
    (S("learner=[1,2]"), "learner"),
    (S("learner=3"), "learner"),
    (S("learner.replay=3"), "learner.replay"),
    (S("learner.apsn=[1]"), "learner.apsn"),
    # seeds
    (S("seed=-1"), "seed"),
    (["--seed", "-1"], "seed"),
    (S("seed=1.5"), "seed"),
    # replay
    (S("learner.replay.alpha=.inf"), "alpha"),
    (S("learner.replay.alpha=.nan"), "alpha"),
    (S("learner.replay.eps=0"), "eps"),
    (S("learner.replay.eps=-1"), "eps"),
    (S("learner.replay.beta0=-0.1"), "beta0"),
    (S("learner.replay.kind=per"), "kind"),
    (S("learner.replay.recent_weight=half"), "recent_weight"),
    (S("learner.replay.staging=maybe"), "staging"),
    (S("learner.replay.priority_clip=-1"), "priority_clip"),
    (S("learner.replay.priority_clip=.inf"), "priority_clip"),
    (S("learner.replay.new_priority=max"), "new_priority"),
    (S("learner.replay.weight_norm=global"), "weight_norm"),
    # APSN
    (S("learner.apsn.distance=kl"), "distance"),
    (S("learner.apsn.sample=3"), "sample"),
    (S("learner.apsn.layer_norm=2"), "layer_norm"),
    (S("learner.apsn.alpha=.inf"), "alpha"),
    # learner switches and numbers
    (S("learner.exploration=ucb"), "exploration"),
    (S("learner.critic=global"), "critic"),
    (S("learner.critic_loss=l1"), "critic_loss"),
    (S("learner.activation=gelu"), "activation"),
    (S("learner.policy_delay=0"), "policy_delay"),
    (S("learner.tau=0"), "tau"),
    (S("learner.tau=2"), "tau"),
    (S("learner.grad_clip=0"), "grad_clip"),
    (S("learner.actor_reg=-1"), "actor_reg"),
    (S("learner.target_noise=-0.1"), "target_noise"),
    (S("learner.n_layers=0"), "n_layers"),
    (S("learner.hidden=0"), "hidden"),
    (S("learner.update_threads=-1"), "update_threads"),
    # the loop
    (S("threads=0"), "threads"),
    (S("eval_every=0"), "eval_every"),
    (S("checkpoint_every=0"), "checkpoint_every"),
    (S("update_every=0"), "update_every"),
    (S("updates_per_round=0"), "updates_per_round"),
    (S("envs_per_run=0"), "envs_per_run"),
    (S("greedy_eval_episodes=-1"), "greedy_eval_episodes"),
    (S("learning_starts=-5"), "learning_starts"),
    (S("learning_starts=10"), "learning_starts"),
    (S("convention=gym"), "convention"),
    (S("episodes=ten"), "episodes"),
    (["--preset", ""], "preset"),
    (S("learner.replay.recent=2048"), "recent"),
]


def _snapshot(root: Path) -> dict[str, bytes]:
    return {str(p.relative_to(root)): (p.read_bytes() if p.is_file() else b"<dir>") for p in root.rglob("*")}


def _assert_refused(result, tmp: Path, before: dict[str, bytes], needle: str) -> None:  # noqa: ANN001
    assert result.exit_code == 2, result.output
    lines = [line for line in result.output.splitlines() if line.strip()]
    assert len(lines) == 1 and lines[0].startswith("error:"), result.output
    assert needle in lines[0], lines[0]
    assert "Traceback" not in result.output
    assert not (tmp / "run").exists()
    assert _snapshot(tmp) == before


@pytest.mark.parametrize("args, needle", BATTERY, ids=[" ".join(a) for a, _ in BATTERY])
def test_malformed_train_input(tmp_path: Path, args: list[str], needle: str) -> None:
    before = _snapshot(tmp_path)
    result = runner.invoke(app, ["train", "--episodes", "4", "--no-progress", "--out", str(tmp_path / "run"), *args])
    _assert_refused(result, tmp_path, before, needle)


def _config_file(tmp: Path, name: str, content: bytes) -> Path:
    path = tmp / name
    path.write_bytes(content)
    return path


CONFIGS: list[tuple[str, bytes | None, str]] = [
    ("dir", None, "is a directory"),
    ("missing.yaml", b"", "does not exist"),
    ("latin1.yaml", "runs: 2\nscenario: 'navigation'  # caf\xe9\n".encode("latin-1"), "not UTF-8"),
    ("dup.yaml", b"runs: 2\nepisodes: 4\nruns: 3\n", "appears twice"),
    ("list.yaml", b"- 1\n- 2\n", "mapping"),
    ("unknown.yaml", b"runz: 2\n", "runz"),
    ("broken.yaml", b"runs: [1, 2\n", "not valid YAML"),
    ("nested-dup.yaml", b"learner:\n  lr: 0.1\n  lr: 0.2\n", "appears twice"),
]


@pytest.mark.parametrize("name, content, needle", CONFIGS, ids=[c[0] for c in CONFIGS])
def test_malformed_config_file(tmp_path: Path, name: str, content: bytes | None, needle: str) -> None:
    if name == "dir":
        path = tmp_path / "cfgdir"
        path.mkdir()
    elif name == "missing.yaml":
        path = tmp_path / name
    else:
        path = _config_file(tmp_path, name, content)
    before = _snapshot(tmp_path)
    result = runner.invoke(app, ["train", "--config", str(path), "--no-progress", "--out", str(tmp_path / "run")])
    _assert_refused(result, tmp_path, before, needle)


def test_out_is_a_file_or_under_one_or_unwritable(tmp_path: Path) -> None:
    f = tmp_path / "afile"
    f.write_text("keep me")
    for out, needle in ((f, "is a file"), (f / "sub", "which is a file")):
        before = _snapshot(tmp_path)
        result = runner.invoke(app, ["train", "--episodes", "4", "--no-progress", "--out", str(out)])
        assert result.exit_code == 2 and result.output.startswith("error:") and needle in result.output, result.output
        assert _snapshot(tmp_path) == before
    # a location nobody can write (root included): /proc refuses new directories
    result = runner.invoke(app, ["train", "--episodes", "4", "--no-progress", "--out", "/proc/macph-run"])
    assert result.exit_code == 2 and result.output.startswith("error:") and "cannot create" in result.output
    assert len(result.output.strip().splitlines()) == 1


def test_battery_size() -> None:
    assert len(BATTERY) + len(CONFIGS) + 3 >= 60


@pytest.mark.parametrize(
    "argv, needle",
    [
        (["train", "--runs", "abc"], "--runs"),
        (["train", "--bogus"], "No such option"),
        (["nonsense"], "No such command"),
    ],
)
def test_usage_errors_are_one_line_through_the_real_entry_point(tmp_path: Path, argv: list[str], needle: str) -> None:
    env = {**os.environ, "PYTHONPATH": str(Path(__file__).resolve().parents[2])}
    res = subprocess.run(
        [sys.executable, "-m", "macph.cli", *argv], capture_output=True, text=True, cwd=tmp_path, env=env, timeout=120
    )
    assert res.returncode == 2, res.stderr
    lines = [line for line in res.stderr.splitlines() if line.strip()]
    assert len(lines) == 1 and lines[0].startswith("error:") and needle in lines[0], res.stderr
    assert list(tmp_path.iterdir()) == []
