"""Per-agent returns (``agent_returns.npy``) and per-team tables in the summary and the report.

mpe2 simple_tag (three ``adversary_*`` against one ``agent_0``, each learning from its own reward) is the
mixed case: two teams. A built-in scenario writes the file too, every agent holding the team return.
"""

from __future__ import annotations

import csv
import json

import numpy as np
import pytest
from typer.testing import CliRunner

from macph.cli import app
from macph.experiments.records import load_record, split_per_run, write_record
from macph.experiments.report import group_records, render_markdown, team_rows
from macph.training import run_training
from macph.training.checkpoint import load_checkpoint, save_checkpoint
from macph.training.config import build_config
from macph.training.loop import Trainer

pytest.importorskip("mpe2")

TAG = "mpe2.simple_tag_v4:parallel_env"
TAG_AGENTS = ["adversary_0", "adversary_1", "adversary_2", "agent_0"]


def _tag(tiny: dict, **more) -> dict:
    # 40 evaluation points of one episode: the report's default final window (M = 40) fits
    return {**tiny, "runs": 2, "episodes": 40, "eval_every": 1, "checkpoint_every": 20, **more}


def test_a_mixed_env_records_per_agent_returns_and_reports_each_team(tmp_path, tiny) -> None:
    cfg = build_config("maddpg", overrides={**_tag(tiny, save_buffers=True), "env": TAG})
    Trainer(cfg, tmp_path / "straight", progress=False).train()
    rec = load_record(tmp_path / "straight")
    assert rec.agent_returns is not None and rec.agent_returns.shape == (2, 40, 4)
    assert rec.agent_returns.dtype == np.float32 and np.isfinite(rec.agent_returns).all()
    assert rec.agent_names == tuple(TAG_AGENTS)
    assert json.loads((rec.path / "meta.json").read_text())["agent_names"] == TAG_AGENTS
    # returns.npy is the mean over agents of their episode returns
    np.testing.assert_allclose(rec.agent_returns.mean(axis=2), rec.returns, rtol=1e-5, atol=1e-4)
    # the teams compete: the adversaries' and the agent's returns differ
    assert not np.allclose(rec.agent_returns[..., :3].mean(axis=2), rec.agent_returns[..., 3])

    # resume (buffers saved): the same per-agent returns as the straight training
    part = Trainer(cfg, tmp_path / "part", progress=False)
    assert part.train(until=20) == "paused"
    part.release()
    assert np.load(tmp_path / "part" / "agent_returns.npy").shape == (2, 20, 4)
    status, _ = run_training(resume=tmp_path / "part", progress=False)
    assert status == "done"
    resumed = load_record(tmp_path / "part")
    np.testing.assert_array_equal(resumed.agent_returns, rec.agent_returns)
    np.testing.assert_array_equal(resumed.returns, rec.returns)

    # evals.csv ends with one column per team: the mean over runs and the team's agents (1-episode blocks)
    for run in ("straight", "part"):
        with open(tmp_path / run / "evals.csv", newline="") as fh:
            rows_ = list(csv.DictReader(fh))
        assert list(rows_[0])[-2:] == ["team_adversary", "team_agent"] and len(rows_) == 40
        for ep, row in enumerate(rows_):
            assert float(row["team_adversary"]) == pytest.approx(float(rec.agent_returns[:, ep, :3].mean()), rel=1e-5)
            assert float(row["team_agent"]) == pytest.approx(float(rec.agent_returns[:, ep, 3].mean()), rel=1e-5)

    summary = (rec.path / "summary.md").read_text()
    assert "Per team" in summary and "| adversary | adversary_0, adversary_1, adversary_2 |" in summary
    assert "| agent | agent_0 |" in summary

    res = CliRunner().invoke(app, ["report", str(rec.path), "--out", str(tmp_path / "rep")])
    assert res.exit_code == 0, res.output
    report = (tmp_path / "rep" / "report.md").read_text()
    assert "### Teams" in report
    groups = group_records([rec])
    rows = team_rows(groups, groups[0].scenario)
    assert [r.team for r in rows] == ["adversary", "agent"] and all(r.ci is not None for r in rows)
    adv = rec.agent_returns[..., :3].mean(axis=2).mean(axis=1)  # 40 points of 1 episode: the whole run
    assert rows[0].mean == pytest.approx(float(adv.mean()), rel=1e-5)
    assert f"| MADDPG | adversary | adversary_0, adversary_1, adversary_2 | {rows[0].mean:.2f} |" in report
    assert f"| MADDPG | agent | agent_0 | {rows[1].mean:.2f} |" in report


def test_resuming_a_checkpoint_without_per_agent_returns_fills_nan(tmp_path, tiny) -> None:
    over = {**_tag(tiny, episodes=6, checkpoint_every=3), "env": TAG}
    cfg = build_config("maddpg", overrides=over)
    part = Trainer(cfg, tmp_path / "r", progress=False)
    assert part.train(until=3) == "paused"
    part.release()
    state, _ = load_checkpoint(tmp_path / "r" / "checkpoint.pt")
    assert state["agent_returns"].shape == (2, 3, 4)
    del state["agent_returns"]  # a checkpoint written before per-agent returns were
    save_checkpoint(tmp_path / "r" / "checkpoint.pt", state)
    status, _ = run_training(resume=tmp_path / "r", progress=False)
    assert status == "done"
    rec = load_record(tmp_path / "r")
    assert np.isnan(rec.agent_returns[:, :3]).all() and np.isfinite(rec.agent_returns[:, 3:]).all()
    assert np.isfinite(rec.returns).all()
    np.testing.assert_allclose(rec.agent_returns[:, 3:].mean(axis=2), rec.returns[:, 3:], rtol=1e-5, atol=1e-4)


def test_a_built_in_scenario_gives_every_agent_the_team_return(tmp_path, tiny) -> None:
    over = {**tiny, "runs": 2, "episodes": 4, "eval_every": 2, "checkpoint_every": 4, "envs_per_run": 2}
    status, out = run_training("maddpg", "navigation", overrides=over, out=tmp_path / "nav", progress=False)
    assert status == "done"
    rec = load_record(out)
    assert rec.agent_returns.shape == (2, 4, 3) and rec.agent_names == ("agent_0", "agent_1", "agent_2")
    np.testing.assert_allclose(rec.agent_returns, np.repeat(rec.returns[:, :, None], 3, axis=2), rtol=1e-5)
    assert "Per team" not in (out / "summary.md").read_text()  # one team: nothing new
    assert "team_" not in (out / "evals.csv").read_text().splitlines()[0]
    assert team_rows(group_records([rec]), "navigation") == []
    assert "### Teams" not in render_markdown(group_records([rec]))


def test_records_without_per_agent_returns_and_split_runs(tmp_path) -> None:
    cfg = {"preset": "maddpg", "scenario": "external", "runs": 2, "episodes": 4, "eval_every": 1, "window": 2}
    old = load_record(write_record(tmp_path / "old", cfg, np.zeros((2, 4))))
    assert old.agent_returns is None and old.agent_names is None  # a record written before the file existed
    assert team_rows(group_records([old]), "external") == []
    per_agent = np.arange(2 * 5 * 2, dtype=np.float32).reshape(2, 5, 2)  # one episode more than returns
    meta = {"agent_names": ["red_0", "blue_0"]}
    rec = load_record(write_record(tmp_path / "new", cfg, per_agent[:, :4].mean(axis=2), meta, per_agent))
    assert rec.agent_returns.shape == (2, 4, 2) and rec.agent_names == ("red_0", "blue_0")
    rows = team_rows(group_records([rec]), "external")
    assert [(r.team, r.mean) for r in rows] == [("red", pytest.approx(per_agent[:, 2:4, 0].mean()))] + [
        ("blue", pytest.approx(per_agent[:, 2:4, 1].mean()))
    ]
    grid = load_record(
        write_record(
            tmp_path / "grid", {**cfg, "learner": {"apsn": {"sigma0": [0.1, 0.2]}}}, np.zeros((2, 4)), meta, per_agent
        )
    )
    parts = split_per_run(grid)
    assert [p.agent_returns.shape for p in parts] == [(1, 4, 2), (1, 4, 2)]
    np.testing.assert_array_equal(parts[1].agent_returns[0], per_agent[1, :4])
    with pytest.raises(ValueError, match="agents"):
        write_record(tmp_path / "bad", cfg, np.zeros((2, 4)), meta, np.zeros((2, 4)))
    with pytest.raises(ValueError, match="names 2"):
        write_record(tmp_path / "bad2", cfg, np.zeros((2, 4)), meta, np.zeros((2, 4, 3)))
        load_record(tmp_path / "bad2")
