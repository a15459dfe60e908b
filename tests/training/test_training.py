"""End to end: train -> records -> report; resume; reproducibility; failing runs."""

import csv
import json

import numpy as np
import pytest
import torch

from macph.experiments.records import load_record
from macph.rundir import RunDirError
from macph.training import run_training
from macph.training.api import load_trainer
from macph.training.config import build_config
from macph.training.loop import Trainer


def _train(tmp_path, name, tiny, preset="macph", scenario="navigation-ns", **over):
    overrides = {**tiny, "runs": 2, "episodes": 30, **over}
    if scenario.endswith("-ns") and "change_points" not in overrides:
        overrides["change_points"] = [10, 20]
    status, out = run_training(preset, scenario, overrides=overrides, out=tmp_path / name, progress=False)
    return status, out


def test_train_writes_a_complete_run_record(tmp_path, tiny):
    status, out = _train(tmp_path, "r", tiny)
    assert status == "done"
    for name in ("config.yaml", "meta.json", "returns.npy", "evals.csv", "checkpoint.pt", "summary.md"):
        assert (out / name).exists(), name
    from macph.experiments.plots import draw_run_curve  # the callers above training draw the curve

    assert draw_run_curve(out) == out / "curve.png" and (out / "curve.png").stat().st_size > 0
    rec = load_record(out)
    assert rec.returns.shape == (2, 30) and np.isfinite(rec.returns).all()
    assert rec.change_points == (10, 20)
    meta = json.loads((out / "meta.json").read_text())
    assert meta["status"] == "done" and meta["base_seed"] == 0 and "base_seed" in meta["seed_derivation"]
    assert set(meta["versions"]) >= {"macph", "torch", "numpy"}
    rows = list(csv.DictReader(open(out / "evals.csv")))
    assert [int(r["episode"]) for r in rows] == [5, 10, 15, 20, 25, 30]
    # an evaluation point is the mean team return of the episodes since the last point
    assert float(rows[0]["run1"]) == pytest.approx(rec.returns[1, :5].mean(), rel=1e-5)
    trainer = load_trainer(out)
    assert trainer.state.episode == 30 and trainer.state.updates > 0


def test_same_seeds_give_bit_identical_curves(tmp_path, tiny):
    _, a = _train(tmp_path, "a", tiny)
    _, b = _train(tmp_path, "b", tiny)
    np.testing.assert_array_equal(load_record(a).returns, load_record(b).returns)
    _, c = _train(tmp_path, "c", tiny, seed=1)
    assert not np.array_equal(load_record(a).returns, load_record(c).returns)


@pytest.mark.parametrize("preset", ["maddpg", "macph", "matd3", "macph-shared"])
def test_resume_with_buffers_equals_straight_training(tmp_path, tiny, preset):
    """N episodes, stop, resume for N more == 2N straight (replay buffers saved)."""
    over = {**tiny, "runs": 2, "episodes": 40, "save_buffers": True, "change_points": [5, 25]}
    if preset.endswith("-shared"):
        preset, over["learner.share_params"] = preset.removesuffix("-shared"), True
    cfg = build_config(preset, "navigation-ns", overrides=over)
    assert Trainer(cfg, tmp_path / "straight", progress=False).train() == "done"
    assert Trainer(cfg, tmp_path / "part", progress=False).train(until=20) == "paused"
    assert load_record(tmp_path / "part").returns.shape == (2, 20)
    status, _ = run_training(resume=tmp_path / "part", progress=False)
    assert status == "done"
    np.testing.assert_array_equal(load_record(tmp_path / "straight").returns, load_record(tmp_path / "part").returns)


def test_resume_without_buffers_continues_the_record(tmp_path, tiny):
    cfg = build_config("mac", "navigation", overrides={**tiny, "runs": 2, "episodes": 30})
    Trainer(cfg, tmp_path / "r", progress=False).train(until=10)
    first = load_record(tmp_path / "r").returns.copy()
    trainer = Trainer(cfg, tmp_path / "r", resume=True, progress=False)
    assert trainer.state.episode == 10 and len(trainer.buffer) == 0
    assert trainer.train() == "done"
    rec = load_record(tmp_path / "r")
    assert rec.returns.shape == (2, 30)
    np.testing.assert_array_equal(rec.returns[:, :10], first)
    rows = list(csv.DictReader(open(tmp_path / "r" / "evals.csv")))
    assert [int(r["episode"]) for r in rows] == [5, 10, 15, 20, 25, 30]


def test_refuses_a_directory_holding_another_run(tmp_path, tiny):
    _, out = _train(tmp_path, "r", tiny)
    before = (out / "returns.npy").read_bytes()
    with pytest.raises(RunDirError, match="different run"):
        _train(tmp_path, "r", tiny, seed=5)
    assert (out / "returns.npy").read_bytes() == before


def test_overwrite_replaces(tmp_path, tiny):
    _train(tmp_path, "r", tiny)
    status, out = run_training(
        "macph",
        "navigation-ns",
        overrides={**tiny, "runs": 1, "episodes": 10, "change_points": [3, 6]},
        out=tmp_path / "r",
        overwrite=True,
        progress=False,
    )
    assert status == "done" and load_record(out).returns.shape == (1, 10)


def test_non_finite_run_is_stopped_and_others_go_on(tmp_path, tiny):
    cfg = build_config("maddpg", "navigation", overrides={**tiny, "runs": 3, "episodes": 40})
    Trainer(cfg, tmp_path / "r", progress=False).train(until=20)
    trainer = Trainer(cfg, tmp_path / "r", resume=True, progress=False)
    messages = []
    trainer.log = messages.append
    with torch.no_grad():  # poison run 1's critics: its losses go non-finite at the next update
        for p in trainer.learner.critic:  # stacked [C*R*N, ...], groups row-major (critic, run, agent)
            p.view(3, -1, *p.shape[1:])[1].fill_(float("nan"))
    assert trainer.train() == "done"
    assert set(trainer.failed) == {1}
    assert any("run 1 stopped" in m and "step" in m and "critic_loss" in m for m in messages), messages
    good = tmp_path / "r" / "checkpoint.run1-last-good.pt"
    from macph.training.checkpoint import load_checkpoint

    state, _ = load_checkpoint(good, fallback=False)
    assert state["loop"]["episode"] == 20 and not state["failed"]
    rec = load_record(tmp_path / "r")
    first_bad = int(trainer.failed[1].split("episode ")[1].split(",")[0])
    assert np.isnan(rec.returns[1, first_bad:]).all()
    assert np.isfinite(rec.returns[[0, 2]]).all()
    meta = json.loads((tmp_path / "r" / "meta.json").read_text())
    assert meta["status"] == "done-with-failed-runs" and "1" in meta["failed_runs"]


def test_non_finite_actions_stop_the_run(tmp_path, tiny):
    cfg = build_config("maddpg", "navigation", overrides={**tiny, "runs": 2, "episodes": 10})
    trainer = Trainer(cfg, tmp_path / "r", progress=False)
    trainer.log = lambda m: None
    with torch.no_grad():
        for p in trainer.learner.actor:
            p.view(2, -1, *p.shape[1:])[0].fill_(float("nan"))
    trainer.train()
    assert set(trainer.failed) == {0} and "actions" in trainer.failed[0]
    assert np.isnan(load_record(tmp_path / "r").returns[0]).all()


def test_tensorboard_logs_losses_sigma_priorities_returns(tmp_path, tiny):
    from tensorboard.backend.event_processing.event_accumulator import EventAccumulator

    _, out = _train(tmp_path, "r", {**tiny, "tensorboard": True}, preset="macph", scenario="navigation")
    ea = EventAccumulator(str(out / "tb"))
    ea.Reload()
    tags = set(ea.Tags()["scalars"])
    assert {
        "train/return",
        "train/critic_loss",
        "train/actor_loss",
        "train/sigma",
        "replay/max_priority",
        "replay/mean_leaf_priority",
        "apsn/sigma_run1_agent2",
    } <= tags
    returns = [e.value for e in ea.Scalars("train/return")]
    assert len(returns) == 6 and np.allclose(returns[-1], load_record(out).returns[:, -5:].mean(), rtol=1e-5)


def test_a_run_directory_in_use_is_refused(tmp_path, tiny):
    cfg = build_config("maddpg", "navigation", overrides={**tiny, "runs": 1, "episodes": 20})
    first = Trainer(cfg, tmp_path / "r", progress=False)
    first.train(until=10)
    with pytest.raises(RunDirError, match="in use by another training"):
        Trainer(cfg, tmp_path / "r", resume=True, progress=False)
    load_trainer(tmp_path / "r")  # reading (eval, render) needs no lock
    first.release()
    assert Trainer(cfg, tmp_path / "r", resume=True, progress=False).train() == "done"
