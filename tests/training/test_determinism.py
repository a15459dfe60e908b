"""Determinism snapshot: three updates of every preset on both scenarios, through the real loop, must
give the parameters recorded in ``tests/data/determinism.npz``.

A refactoring that keeps results must keep this passing. To record a deliberate change of results:
``MACPH_REGEN_SNAPSHOT=1 python -m pytest tests/training/test_determinism.py`` (and say why in the commit).
The comparison allows float32 rounding (rtol 1e-4, atol 2e-5): other CPUs round the same sums differently
(the snapshot was recorded on an Intel AVX-512 host; an AMD AVX2 host differs by up to 8e-5 relative on one
parameter in 8,392), and so does a kernel that computes the same product in another order (the oriented
narrow matmuls of ``macph.learner.kernels``). ``test_the_snapshot_detects_a_one_percent_change`` shows that
this tolerance still catches a change of results.
"""

from __future__ import annotations

import os
from pathlib import Path

import numpy as np
import pytest
import torch

from macph.learner import PRESETS
from macph.training.config import build_config
from macph.training.loop import Trainer

SNAPSHOT = Path(__file__).resolve().parents[1] / "data" / "determinism.npz"
CASES = [(p, s) for p in sorted(PRESETS) for s in ("navigation", "communication-ns")]
TINY = {
    "runs": 2,
    "episodes": 6,
    "learning_starts": 32,
    "update_every": 25,
    "eval_every": 3,
    "checkpoint_every": 6,
    "tensorboard": False,
    "change_points": [2, 4],
    "learner.batch_size": 32,
    "learner.hidden": 8,
    "learner.replay.capacity": 500,
    "learner.replay.recent": 8,
}


RTOL, ATOL = 1e-4, 2e-5


def _trace(preset: str, scenario: str, tmp: Path, **extra: object) -> np.ndarray:
    over = {**TINY, **extra}
    if not scenario.endswith("-ns"):
        over.pop("change_points")
    cfg = build_config(preset, scenario, overrides=over)
    trainer = Trainer(cfg, tmp / f"{preset}-{scenario}", progress=False, log=lambda m: None)
    assert trainer.train(until=4) == "paused" and trainer.state.updates >= 3
    L = trainer.learner
    parts = [p.detach().reshape(-1) for p in L.actor + L.critic + L.actor_target + L.critic_target]
    return np.concatenate([torch.cat(parts).numpy(), trainer.returns[:, :4].reshape(-1)])


def test_results_match_the_snapshot(tmp_path: Path) -> None:
    traces = {f"{p}/{s}": _trace(p, s, tmp_path) for p, s in CASES}
    if os.environ.get("MACPH_REGEN_SNAPSHOT"):
        SNAPSHOT.parent.mkdir(parents=True, exist_ok=True)
        np.savez_compressed(SNAPSHOT, **traces)
        pytest.skip(f"snapshot rewritten: {SNAPSHOT}")
    saved = np.load(SNAPSHOT)
    assert sorted(saved.files) == sorted(traces)
    for key, trace in traces.items():
        np.testing.assert_allclose(trace, saved[key], rtol=RTOL, atol=ATOL, err_msg=key)


def test_the_snapshot_detects_a_one_percent_change(tmp_path: Path) -> None:
    """The tolerance is not so loose that a real change passes: a 1 % larger learning rate, three updates in,
    is far outside it."""
    trace = _trace("macph", "navigation", tmp_path, **{"learner.lr": 0.0101})
    saved = np.load(SNAPSHOT)["macph/navigation"]
    assert not np.allclose(trace, saved, rtol=RTOL, atol=ATOL)
