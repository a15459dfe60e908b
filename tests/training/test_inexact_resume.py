"""A resume from a checkpoint without replay buffers is recorded (meta.json ``inexact_resumes``), recognised in
records (also old ones, by their update count), kept apart in reports and left out of claims; ``macph reproduce``
starts such a job again instead of resuming it."""

from __future__ import annotations

import json

import numpy as np

from macph.experiments.records import load_record, write_record
from macph.experiments.report import group_records
from macph.experiments.runner import JobSpec, run_job
from macph.training import run_training
from macph.training.config import build_config
from macph.training.loop import Trainer


def _paused(tmp_path, tiny, save_buffers: bool):  # noqa: ANN001
    cfg = build_config(
        "maddpg", "navigation", overrides={**tiny, "runs": 2, "episodes": 20, "save_buffers": save_buffers}
    )
    t = Trainer(cfg, tmp_path / "run", progress=False)
    assert t.train(until=10) == "paused"
    t.release()
    return tmp_path / "run"


def test_a_resume_without_buffers_is_recorded_and_recognised(tmp_path, tiny) -> None:
    out = _paused(tmp_path, tiny, save_buffers=False)
    status, _ = run_training(resume=out, progress=False)
    assert status == "done"
    meta = json.loads((out / "meta.json").read_text())
    assert meta["inexact_resumes"] == [10]
    rec = load_record(out)
    assert rec.resumed_without_buffers
    [group] = group_records([rec])
    assert "resumed without buffers" in group.algorithm


def test_a_resume_with_buffers_is_exact_and_not_flagged(tmp_path, tiny) -> None:
    out = _paused(tmp_path, tiny, save_buffers=True)
    assert run_training(resume=out, progress=False)[0] == "done"
    assert json.loads((out / "meta.json").read_text())["inexact_resumes"] == []
    assert not load_record(out).resumed_without_buffers


def test_old_records_are_recognised_by_their_update_count(tmp_path) -> None:
    cfg = {
        "preset": "maddpg",
        "scenario": "communication",
        "runs": 1,
        "episodes": 30_000,
        "update_every": 100,
        "learning_starts": None,
        "learner": {"batch_size": 1024},
        "episode_length": 25,
    }
    ret = np.zeros((1, 30_000), np.float32)
    # 750,000 steps, learning from 25,600 transitions on: updates at steps 25,600 ... 750,000 = 7,245
    for updates, resumed in ((7245, False), (6990, True)):
        d = write_record(tmp_path / str(updates), cfg, ret)
        (d / "meta.json").write_text(json.dumps({"status": "done", "steps": 750_000, "updates": updates}))
        assert load_record(d).resumed_without_buffers is resumed


def test_reproduce_starts_an_interrupted_job_without_buffers_again(tmp_path, tiny, capsys) -> None:
    out = _paused(tmp_path, tiny, save_buffers=False)
    over = {**tiny, "runs": 2, "episodes": 20, "save_buffers": False}
    run_dir, status = run_job(JobSpec(str(out), "maddpg", "navigation", over, False))
    assert status == "done" and "starting it again from episode 0" in capsys.readouterr().err
    meta = json.loads((out / "meta.json").read_text())
    assert meta["inexact_resumes"] == [] and meta["episode"] == 20
    # the same as a training never interrupted
    fresh = tmp_path / "fresh"
    run_training("maddpg", "navigation", overrides=over, out=fresh, progress=False)
    np.testing.assert_array_equal(load_record(out).returns, load_record(fresh).returns)
