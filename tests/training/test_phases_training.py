"""Short trainings under the new change kinds, end to end: records, summaries, evaluation per phase, resume.

* Built-in: ``macph train --scenario navigation-ns --set 'phases=[...]'`` through the CLI, phase 1 moving
  every landmark to (5, 5) (``landmark_range: 0``): the team return falls far below phase 0's at the
  change point.
* Third-party: the ``Bonus`` env of ``tests/envs/test_external_phases.py`` pays every agent
  ``bonus + action`` (Discrete(3)) per step for T = 4 steps, so a team return (mean over agents, summed
  over steps) lies in ``[4 bonus, 4 (bonus + 2)]``: [4, 12] in phase 0 (bonus 1), [40, 48] in phase 1
  (bonus 10), for every run and episode, whatever the policy.
"""

from __future__ import annotations

import json

import numpy as np
import pytest
import yaml
from typer.testing import CliRunner

from macph.cli import app
from macph.experiments.records import load_record
from macph.training import evaluate_run, render_run, run_training
from macph.training.config import build_config, load_config
from macph.training.loop import Trainer
from tests.cli._tiny import TINY

BONUS_ENV = "tests.envs.test_external_phases:Bonus"
PHASE_RANGE = {0: (4.0, 12.0), 1: (40.0, 48.0)}
"""Bounds of every team return of the Bonus env in each phase (bonus 1, then 10; T = 4)."""


def _in(x: np.ndarray, phase: int) -> bool:
    lo, hi = PHASE_RANGE[phase]
    return bool(np.all((x >= lo - 1e-4) & (x <= hi + 1e-4)))


def test_builtin_phases_from_the_command_line(tmp_path) -> None:
    out = tmp_path / "run"
    runner = CliRunner()
    res = runner.invoke(
        app,
        ["train", "--preset", "maddpg", "--scenario", "navigation-ns", "--episodes", "12", "--runs", "2"]
        + ["--set", "change_points=[6]", "--set", "phases=[{}, {landmark_range: 0.0, landmark_offset: [5, 5]}]"]
        + ["--out", str(out), *TINY],
    )
    assert res.exit_code == 0, res.output
    cfg = yaml.safe_load((out / "config.yaml").read_text())
    assert cfg["change_points"] == [6] and len(cfg["phases"]) == 2
    assert cfg["phases"][1]["landmark_offset"] == [5.0, 5.0] and cfg["phases"][1]["landmark_range"] == 0.0
    assert cfg["phases"][1]["damping"] == 0.25 and cfg["phases"][0]["n_obstacles"] == 0  # recorded in full
    returns = load_record(out).returns
    assert returns.shape == (2, 12) and np.isfinite(returns).all()
    assert returns[:, 6:].max() < returns[:, :6].min() - 500  # far landmarks: about -1,000 an episode
    assert "stage 2 (episodes 6-12)" in (out / "summary.md").read_text()
    greedy = {ph: evaluate_run(out, episodes=2, phase=ph)["mean"] for ph in (0, 1)}
    assert greedy[1] < greedy[0] - 500
    trainer = Trainer(load_config(out / "config.yaml"), out, resume=True, progress=False, readonly=True)
    assert trainer.env.phase.landmark_offset == (5.0, 5.0)  # the pickled world is in phase 1
    res = runner.invoke(app, ["fields"])
    assert "phases = None" in res.output and "disabled_agents" in res.output and "env_phases = None" in res.output


@pytest.mark.parametrize(
    "change",
    [
        {"env_phases": [{}, {"bonus": 10.0}]},
        {"env_change": "tests.envs.test_external_phases:set_bonus"},  # BONUS = (1, 10, 100)
    ],
    ids=["env_phases", "env_change"],
)
def test_external_phases_train_record_evaluate_render_and_resume(tmp_path, tiny, change) -> None:
    over = {**tiny, "runs": 2, "episodes": 12, "eval_every": 3, "checkpoint_every": 4, "env": BONUS_ENV}
    over.update(change_points=[6], save_buffers=True, learning_starts=32, **change)
    status, out = run_training("maddpg", overrides=over, out=tmp_path / "straight", progress=False)
    assert status == "done"
    returns = load_record(out).returns
    assert _in(returns[:, :6], 0) and _in(returns[:, 6:], 1)  # the rewards change exactly at the change point
    cfg = yaml.safe_load((out / "config.yaml").read_text())
    assert cfg["change_points"] == [6] and cfg["scenario"] == "external"
    assert {k: cfg[k] for k in change} == change
    meta = json.loads((out / "meta.json").read_text())
    assert meta["external_env"]["change_points"] == [6]
    assert "stage 2 (episodes 6-12)" in (out / "summary.md").read_text()
    for ph in (0, 1):
        result = evaluate_run(out, episodes=2, phase=ph)
        assert result["phase"] == ph and _in(result["per_run"] * 1.0, ph)
    paths = render_run(out, tmp_path / "gifs")
    assert [p.name for p in paths] == ["episode-phase0.gif", "episode-phase1.gif"]
    # resume lands in the phase of its episode: paused inside phase 1, then resumed, bit-identical
    cfg_obj = build_config("maddpg", overrides=over)
    part = Trainer(cfg_obj, tmp_path / "part", progress=False)
    assert part.train(until=8) == "paused"
    part.release()
    status, _ = run_training(resume=tmp_path / "part", progress=False)
    assert status == "done"
    np.testing.assert_array_equal(load_record(tmp_path / "part").returns, returns)


def test_per_agent_masses_are_checked_against_the_agents_and_recorded() -> None:
    from macph.training.config import ConfigError

    over = {"change_points": [6], "episodes": 12}
    with pytest.raises(ConfigError, match=r"phases\[1\]\.mass gives 2 per-agent values; navigation-ns has 3 agents"):
        build_config("maddpg", "navigation-ns", overrides={**over, "phases": [{}, {"mass": [1, 2]}]})
    cfg = build_config("maddpg", "navigation-ns", overrides={**over, "phases": [{}, {"mass": [1, 2, 4]}]})
    assert cfg.phases[1]["mass"] == [1.0, 2.0, 4.0] and cfg.phases[0]["mass"] == 1.0
