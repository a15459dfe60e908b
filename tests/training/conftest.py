import pytest
import torch

TINY = {
    "learner.batch_size": 32,
    "learner.replay.capacity": 2000,
    "learner.replay.recent": 8,
    "learner.hidden": 16,
    "learning_starts": 64,
    "update_every": 10,
    "eval_every": 5,
    "checkpoint_every": 10,
    "tensorboard": False,
}
"""Overrides that make a training take well under a second per few dozen episodes."""


@pytest.fixture
def tiny():
    return dict(TINY)


@pytest.fixture(autouse=True)
def _one_thread():
    old = torch.get_num_threads()
    yield
    torch.set_num_threads(old)
