"""``UniformReplay.sample_recent``: ERE's uniform draw from the newest ``window`` transitions of each run."""

from __future__ import annotations

import numpy as np
import pytest

from macph.buffers import ReplayConfig, UniformReplay

from ._helpers import ACT, OBS, chi2_critical, chi_square, fill, transition


def _buffer(capacity: int = 50, R: int = 2, N: int = 3, groups: int | None = None) -> UniformReplay:
    return UniformReplay(ReplayConfig(capacity=capacity), R, N, OBS, ACT, seed=0, groups=groups)


def _steps(batch) -> np.ndarray:
    """The step each drawn transition was added at (obs[..., 0] encodes it), ``[R, N, B]``."""
    return batch.obs[:, :, :, 0, 0].numpy()


def _draws(buf: UniformReplay, window: int, times: int, batch: int = 25) -> tuple[np.ndarray, np.ndarray]:
    """Steps and slots of ``times`` batches of ``batch``, concatenated along the batch axis."""
    got = [buf.sample_recent(batch, window) for _ in range(times)]
    return np.concatenate([_steps(b) for b in got], -1), np.concatenate([b.indices.numpy() for b in got], -1)


def test_draws_only_from_the_newest_window_and_reach_both_ends() -> None:
    buf = _buffer()
    fill(buf, 30)  # steps 0..29
    steps, _ = _draws(buf, 10, 40)
    assert steps.min() == 20 and steps.max() == 29  # exactly the 10 newest, both ends drawn


def test_the_window_follows_the_ring_when_it_wraps() -> None:
    buf = _buffer(capacity=50)
    fill(buf, 73)  # the ring holds steps 23..72; the newest 10 are 63..72, stored in slots 13..22
    steps, slots = _draws(buf, 10, 40)
    assert steps.min() == 63 and steps.max() == 72
    assert set(np.unique(slots)) == set(range(13, 23))
    wrap = _buffer(capacity=50)
    fill(wrap, 55)  # newest 10 = steps 45..54 in slots 45..49 and 0..4 (across the wrap)
    assert set(np.unique(_draws(wrap, 10, 40)[1])) == {*range(45, 50), *range(5)}


def test_a_window_larger_than_the_stored_part_is_the_whole_buffer() -> None:
    buf = _buffer(capacity=100)
    fill(buf, 30)
    steps, _ = _draws(buf, 10_000, 40)
    assert steps.min() == 0 and steps.max() == 29


def test_uniform_within_the_window() -> None:
    buf = _buffer(capacity=50, R=1, N=1)
    fill(buf, 40)
    steps = _draws(buf, 8, 500, batch=40)[0].reshape(-1).astype(int)
    counts = np.bincount(steps - 32, minlength=8)
    assert chi_square(counts, np.full(8, 1 / 8)) < chi2_critical(7)


def test_runs_and_shared_groups() -> None:
    """Run r's draws depend only on the call sequence and its own data; a shared buffer (groups=1) draws one
    set per run, broadcast over the agents."""
    a, b = _buffer(), _buffer()
    fill(a, 30)
    for t in range(30):
        obs, act, rew, nxt, done = transition(t, 2, 3)
        obs[1] += 100.0  # run 1's data differ in b
        b.add(obs, act, rew, nxt, done)
    ia, ib = a.sample_recent(25, 10).indices, b.sample_recent(25, 10).indices
    assert np.array_equal(ia.numpy(), ib.numpy())
    shared = _buffer(groups=1)
    fill(shared, 30)
    idx = shared.sample_recent(25, 10).indices.numpy()
    assert (idx == idx[:, :1]).all() and idx.min() >= 20


def test_validation() -> None:
    buf = _buffer()
    fill(buf, 5)
    with pytest.raises(ValueError, match=r"window must be a positive int, got 0"):
        buf.sample_recent(2, 0)
    with pytest.raises(ValueError, match=r"cannot sample a batch of 8: the buffer holds 5"):
        buf.sample_recent(8, 10)
    with pytest.raises(ValueError, match=r"batch_size must be a positive int"):
        buf.sample_recent(0, 10)


def test_progress_is_the_inverse_of_the_beta_schedule() -> None:
    cfg = ReplayConfig(beta0=0.4)
    assert cfg.progress_at(0.7) == pytest.approx(0.5) and cfg.progress_at(0.4) == 0.0 and cfg.progress_at(1.0) == 1.0
    assert cfg.progress_at(cfg.beta_at(0.3)) == pytest.approx(0.3)
    assert cfg.progress_at(0.1) == 0.0 and ReplayConfig(beta0=1.0).progress_at(1.0) == 0.0
