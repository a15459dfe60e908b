"""Checkpoints hold a built-in world as plain arrays (VecEnv.get_state); older ones, a pickled world, still resume."""

from __future__ import annotations

import pickle

import numpy as np

from macph.rundir import CHECKPOINT
from macph.training.checkpoint import load_checkpoint
from macph.training.config import build_config
from macph.training.loop import Trainer
from tests.training.test_checkpoint import write_format1


def _resumed_returns(tmp_path, tiny, name: str, old_format: bool) -> np.ndarray:  # noqa: ANN001
    cfg = build_config("maddpg", "navigation-ns", overrides={**tiny, "runs": 2, "episodes": 20, "change_points": [8]})
    first = Trainer(cfg, tmp_path / name, progress=False)
    first.train(until=10)
    if old_format:  # what checkpoints held before: the pickled world object
        path = tmp_path / name / CHECKPOINT
        state, _ = load_checkpoint(path)
        assert set(state["env"]) == {"world"} and isinstance(state["env"]["world"]["positions"], np.ndarray)
        state["env"] = pickle.dumps(first.env)
        write_format1(path, state)  # as it was written then
    first.release()
    del first
    second = Trainer(cfg, tmp_path / name, resume=True, progress=False)
    assert second.env.phase_index == 1  # episode 10 lies past the change point at 8
    assert second.train() == "done"
    return second.returns


def test_a_resume_from_arrays_equals_one_from_a_pickled_world(tmp_path, tiny) -> None:
    new = _resumed_returns(tmp_path, tiny, "new", old_format=False)
    old = _resumed_returns(tmp_path, tiny, "old", old_format=True)
    np.testing.assert_array_equal(new, old)
