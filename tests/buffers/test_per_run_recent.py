"""Composite replay with one |T| per run (Figure 4's grid points as the runs of one job).

Each run's batch is its own k_r newest transitions followed by B - k_r stratified draws from D; the
cases below are small enough to check by hand.
"""

from __future__ import annotations

import numpy as np
import pytest
import torch

from macph.buffers import ReplayConfig, make_buffer

OD, AD = 2, 1


def _buffer(R: int, n: int, **cfg):  # noqa: ANN003, ANN202
    buf = make_buffer(ReplayConfig(kind="composite", **cfg), R, 1, OD, AD, seed=0)
    for t in range(n):
        z = np.zeros((R, 1))
        buf.add(np.full((R, 1, OD), t), np.zeros((R, 1, AD)), z, np.zeros((R, 1, OD)), z)
    return buf


def test_each_run_gets_its_own_newest_transitions_first() -> None:
    buf = _buffer(2, 10, capacity=16, recent=(2, 3), alpha=0.0)
    b = buf.sample(6, 0.4)
    idx = b.indices.numpy()
    assert idx.shape == (2, 1, 6)
    assert list(idx[0, 0, :2]) == [8, 9]  # run 0: |T| = 2, oldest to newest
    assert list(idx[1, 0, :3]) == [7, 8, 9]  # run 1: |T| = 3
    assert (idx >= 0).all() and (idx < 10).all()
    # alpha = 0: P = 1/len, so every raw IS weight is (len / len)^-beta = 1
    np.testing.assert_allclose(b.weights.numpy(), 1.0)


def test_each_run_stratifies_its_own_number_of_main_draws() -> None:
    # alpha = 0, 10 stored: run 0 draws 4 from D (segments of 2.5 slots), run 1 draws 3 (10/3 slots)
    buf = _buffer(2, 10, capacity=16, recent=(2, 3), alpha=0.0)
    seen0 = [set() for _ in range(4)]
    seen1 = [set() for _ in range(3)]
    for _ in range(300):
        idx = buf.sample(6, 0.4).indices.numpy()
        for j in range(4):
            seen0[j].add(int(idx[0, 0, 2 + j]))
        for j in range(3):
            seen1[j].add(int(idx[1, 0, 3 + j]))
    assert seen0 == [{0, 1, 2}, {2, 3, 4}, {5, 6, 7}, {7, 8, 9}]
    assert seen1 == [{0, 1, 2, 3}, {3, 4, 5, 6}, {6, 7, 8, 9}]


def test_joint_weights_are_normalised_per_run_over_its_own_main_draws() -> None:
    # capacity 4, alpha 1, eps ~ 0, priorities 1, 2, 4, 8 at slots 0..3 in both runs: raw IS weight at
    # beta = 1 is (4 P_i)^-1 = 15 / (4 p_i); the recent part's raw weight is 1
    buf = _buffer(2, 4, capacity=4, recent=(1, 2), alpha=1.0, eps=1e-12)
    # the recent positions (run 0: the first entry, run 1: the first two) are ignored by the updates
    buf.update_priorities(
        torch.tensor([[[0, 0, 1, 2]], [[0, 0, 0, 1]]]), torch.tensor([[[0.0, 1, 2, 4]], [[0.0, 0, 1, 2]]])
    )
    buf.update_priorities(
        torch.tensor([[[0, 3, 3, 3]], [[0, 0, 2, 3]]]), torch.tensor([[[0.0, 8, 8, 8]], [[0.0, 0, 4, 8]]])
    )
    leaves = buf.tree.get(np.array([[0, 1, 2, 3], [0, 1, 2, 3]]))
    np.testing.assert_allclose(leaves, [[1, 2, 4, 8], [1, 2, 4, 8]], rtol=1e-9)
    b = buf.sample(4, 1.0)
    idx, w = b.indices.numpy()[:, 0], b.weights.double().numpy()[:, 0]
    for r, k in ((0, 1), (1, 2)):
        d = 15.0 / (4.0 * 2.0 ** idx[r, k:])
        norm = max(d.max(), 1.0)
        np.testing.assert_allclose(w[r, :k], 1.0 / norm, rtol=1e-6)
        np.testing.assert_allclose(w[r, k:], d / norm, rtol=1e-6)


def test_priorities_update_only_each_runs_main_part() -> None:
    buf = _buffer(2, 8, capacity=8, recent=(1, 3), alpha=1.0, eps=1e-12)
    idx = torch.tensor([[[7, 0, 1, 2]], [[5, 6, 7, 3]]])
    td = torch.tensor([[[100.0, 1, 2, 3]], [[200.0, 300, 400, 5]]])
    buf.update_priorities(idx, td)
    leaves = buf.tree.get(np.array([[0, 1, 2, 7], [3, 5, 6, 7]]))
    # run 0: slots 0, 1, 2 <- 1, 2, 3, its recent slot 7 keeps the new-entry priority 1;
    # run 1: slot 3 <- 5, its recent slots 5, 6, 7 keep 1
    np.testing.assert_allclose(leaves, [[1, 2, 3, 1], [5, 1, 1, 1]], rtol=1e-9)
    np.testing.assert_allclose(buf.max_priority[:, 0], [3.0, 5.0], rtol=1e-9)


def test_equal_per_run_values_train_exactly_as_one_value() -> None:
    a = _buffer(2, 50, capacity=64, recent=8, alpha=0.6)
    b = _buffer(2, 50, capacity=64, recent=(8, 8), alpha=0.6)
    for _ in range(3):
        ba, bb = a.sample(20, 0.5), b.sample(20, 0.5)
        assert torch.equal(ba.indices, bb.indices) and torch.equal(ba.weights, bb.weights)
        td = torch.rand(2, 1, 20, generator=torch.Generator().manual_seed(1))
        a.update_priorities(ba.indices, td)
        b.update_priorities(bb.indices, td)


def test_state_round_trips_and_refuses_another_recent() -> None:
    a = _buffer(2, 20, capacity=32, recent=(2, 5), alpha=0.6)
    state = a.state_dict()
    b = _buffer(2, 0, capacity=32, recent=(2, 5), alpha=0.6)
    b.load_state_dict(state)
    assert torch.equal(a.sample(8, 0.5).indices, b.sample(8, 0.5).indices)
    c = _buffer(2, 0, capacity=32, recent=(5, 2), alpha=0.6)
    with pytest.raises(ValueError, match="recent mismatch"):
        c.load_state_dict(state)


def test_bad_per_run_recent_is_refused() -> None:
    from macph.buffers.replay import CompositeReplay

    with pytest.raises(ValueError, match="3 per-run values for 2 runs"):
        make_buffer(ReplayConfig(kind="composite", capacity=32, recent=(2, 3, 4)), 2, 1, OD, AD, 0)
    with pytest.raises(ValueError, match="3 per-run values for 2 runs"):
        CompositeReplay(ReplayConfig(kind="composite", capacity=32, recent=(2, 3, 4)), 2, 1, OD, AD, 0)
    with pytest.raises(ValueError, match="must be > 0"):
        ReplayConfig(kind="composite", recent=(2, 0))


def test_config_refuses_staging_with_per_run_recent_and_empty_lists() -> None:
    with pytest.raises(ValueError, match="staging takes one"):
        ReplayConfig(kind="composite", recent=(2, 3), staging=True)
    with pytest.raises(ValueError, match="non-empty"):
        ReplayConfig(kind="composite", recent=())
    assert ReplayConfig(kind="composite", recent=(2, 3)).recent_max == 3
