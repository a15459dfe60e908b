"""PER / CERB edge cases against hand-computed values (baselines' PER, the paper's Eqs. 6-8).

Two of these began as demonstrations of defects, since fixed; they now guard against their return.
"""

from __future__ import annotations

import numpy as np
import pytest

from macph.buffers import CompositeReplay, PrioritisedReplay, ReplayConfig

from ._helpers import ACT, OBS, fill

EPS = 1e-6


def _per(R=1, N=1, capacity=4, alpha=0.5, **kw):
    return PrioritisedReplay(
        ReplayConfig(kind="prioritised", capacity=capacity, alpha=alpha, eps=EPS, **kw), R, N, OBS, ACT, seed=0
    )


def test_is_weights_hand_computed():
    """P_j = p_j^α / Σ p^α, w_j = (|D|·P_j)^−β / max over the batch (the paper's normalisation)."""
    buf = _per()
    fill(buf, 4)
    td = np.array([0.0, 1.0, 3.0, 8.0])
    buf.update_priorities(np.arange(4).reshape(1, 1, 4), td.reshape(1, 1, 4))
    p = (td + EPS) ** 0.5
    P = p / p.sum()
    np.testing.assert_allclose(buf.tree.get(np.arange(4)[None]), p[None], rtol=1e-12)
    seen = set()
    for beta in (0.4, 1.0):
        for _ in range(20):
            b = buf.sample(4, beta)
            idx = b.indices.numpy()[0, 0]
            seen |= set(idx.tolist())
            w_raw = (4 * P[idx]) ** (-beta)
            np.testing.assert_allclose(b.weights.numpy()[0, 0], w_raw / w_raw.max(), rtol=1e-5)
            assert b.weights.max() == 1.0
    assert seen == {1, 2, 3}  # slot 0 has p = ε: (practically) never drawn


def test_new_entries_get_running_max_priority_not_current_max_leaf():
    """baselines: ``_max_priority`` is the largest p ever set (before α), starting at 1.0."""
    buf = _per()
    fill(buf, 4)
    buf.flush()
    np.testing.assert_allclose(buf.tree.leaves(4), np.ones((1, 4)))  # max priority starts at 1.0
    buf.update_priorities(np.array([[[2]]]), np.array([[[8.0]]]))
    buf.update_priorities(np.array([[[2]]]), np.array([[[0.5]]]))  # the max leaf goes away again
    fill(buf, 1, start=4)  # overwrites slot 0
    buf.flush()
    np.testing.assert_allclose(buf.tree.get(np.array([[0]])), [[(8.0 + EPS) ** 0.5]], rtol=1e-12)
    np.testing.assert_allclose(buf.tree.get(np.array([[2]])), [[(0.5 + EPS) ** 0.5]], rtol=1e-12)


def test_sum_tree_total_matches_leaves_after_many_updates():
    buf = _per(R=2, N=3, capacity=37, alpha=0.6)
    rng = np.random.default_rng(1)
    fill(buf, 50)
    for _ in range(30):
        b = buf.sample(16, 0.4)
        buf.update_priorities(b.indices, rng.exponential(size=b.indices.shape))
        fill(buf, 3, start=50)
    buf.flush()
    np.testing.assert_allclose(buf.tree.total(), buf.tree.leaves(37).sum(axis=1), rtol=1e-12)


def test_cerb_batch_is_all_recent_then_prioritised_and_recent_priorities_untouched():
    R, N, cap, k, Bsz = 2, 3, 20, 5, 12
    buf = CompositeReplay(
        ReplayConfig(kind="composite", capacity=cap, recent=k, alpha=0.6, eps=EPS), R, N, OBS, ACT, seed=0
    )
    fill(buf, 27)  # wraps: slots 0..6 hold steps 20..26, the newest 5 are slots 2..6
    b = buf.sample(Bsz, 0.4)
    idx, w = b.indices.numpy(), b.weights.numpy()
    np.testing.assert_array_equal(idx[..., :k], np.broadcast_to(np.arange(2, 7), (R, N, k)))
    np.testing.assert_array_equal(b.obs.numpy()[:, :, :k, 0, 0], np.broadcast_to(np.arange(22, 27), (R, N, k)))
    assert np.all(w[..., :k] == 1.0)
    assert np.all(w[..., k:] <= 1.0) and np.all(w[..., k:].max(axis=-1) == 1.0)
    before = buf.tree.leaves(cap).copy()
    td = np.full((R, N, Bsz), 3.0)
    buf.update_priorities(b.indices, td)
    after = buf.tree.leaves(cap).reshape(R, N, cap)
    d_slots = [set(idx[r, i, k:].tolist()) for r in range(R) for i in range(N)]
    for t, (r, i) in enumerate((r, i) for r in range(R) for i in range(N)):
        for s in range(cap):
            if s in d_slots[t]:
                assert after[r, i, s] == pytest.approx((3.0 + EPS) ** 0.6)
            else:
                assert after[r, i, s] == before.reshape(R, N, cap)[r, i, s]


def test_beta_schedule_hand_values():
    cfg = ReplayConfig()
    assert cfg.beta_at(0.0) == pytest.approx(0.4)
    assert cfg.beta_at(0.5) == pytest.approx(0.7)
    assert cfg.beta_at(1.0) == pytest.approx(1.0) and cfg.beta_at(3.0) == pytest.approx(1.0)


def test_trainconfig_refuses_capacity_below_learning_start():
    """The loop updates only when ``len(buffer) >= learning_start_transitions``; ``len`` saturates at
    ``replay.capacity``. A capacity below the start (default 1024·25 = 25,600) would silently never
    learn (``len(buffer)`` ≤ 10,000 < 25,600 forever), so the config refuses it."""
    from macph.configs import ConfigError
    from macph.training.config import build_config

    with pytest.raises(ConfigError):
        build_config("maddpg", overrides={"learner.replay.capacity": 10_000, "episodes": 2000})
