"""Sampling frequencies against the exact distribution P(i) = p_i^alpha / sum_k p_k^alpha.

Chi-square goodness of fit at the 1e-4 level. Each test also shows it has power: the same counts
judged against the distribution an off-by-one descent would give (every slot's probability moved
to its neighbour) fail by a wide margin.
"""

from __future__ import annotations

import numpy as np

from macph.buffers import CompositeReplay, PrioritisedReplay, ReplayConfig, SumTree

from ._helpers import ACT, OBS, chi2_critical, chi_square, fill


def shifted(p: np.ndarray) -> np.ndarray:
    """What an off-by-one tree would sample: slot i gets P(i - 1) (cyclically)."""
    return np.roll(p, 1)


def test_sumtree_unstratified_frequencies() -> None:
    rng = np.random.default_rng(0)
    T, C = 3, 12  # 16 leaves: the 4 empty ones must never be hit
    leaves = rng.integers(1, 20, (T, C)).astype(np.float64)
    tree = SumTree(T, C)
    tree.update(np.tile(np.arange(C), (T, 1)), leaves)
    mass = rng.random((T, 30_000)) * tree.total()[:, None]
    slots = tree.find_prefixsum(mass)
    assert slots.max() < C
    crit = chi2_critical(C - 1)
    for t in range(T):
        counts = np.bincount(slots[t], minlength=C)
        p = leaves[t] / leaves[t].sum()
        assert chi_square(counts, p) < crit
        assert chi_square(counts, shifted(p)) > 10 * crit


def test_prioritised_replay_frequencies_match_p_alpha() -> None:
    R, N, C, alpha = 2, 2, 12, 0.7
    buf = PrioritisedReplay(ReplayConfig(kind="prioritised", capacity=C, alpha=alpha, eps=1e-6), R, N, OBS, ACT, seed=1)
    fill(buf, C)
    rng = np.random.default_rng(5)
    td = rng.uniform(0.0, 3.0, (R, N, C))  # a different distribution for every (run, agent)
    buf.update_priorities(np.broadcast_to(np.arange(C), (R, N, C)).copy(), td)
    p = (td + 1e-6) ** alpha
    p /= p.sum(axis=-1, keepdims=True)
    counts = np.zeros((R, N, C))
    B = C  # B <= len(buffer)
    for _ in range(2000):
        idx = buf.sample(B, beta=0.4).indices.numpy()
        counts += (idx[..., None] == np.arange(C)).sum(axis=2)
    crit = chi2_critical(C - 1)
    for r in range(R):
        for i in range(N):
            assert chi_square(counts[r, i], p[r, i]) < crit
            assert chi_square(counts[r, i], shifted(p[r, i])) > 10 * crit


def test_composite_d_part_frequencies() -> None:
    R, N, C, k, alpha = 1, 2, 16, 4, 0.6
    buf = CompositeReplay(
        ReplayConfig(kind="composite", capacity=C, recent=k, alpha=alpha, eps=1e-6), R, N, OBS, ACT, seed=2
    )
    fill(buf, C)
    td = np.stack([np.linspace(0.1, 2.0, C), np.linspace(2.0, 0.1, C)])[None]  # [1, 2, C]
    idx = np.broadcast_to(np.arange(C), (R, N, C)).copy()
    # a batch-shaped row: the first k entries are the recent part, skipped by update_priorities
    buf.update_priorities(np.concatenate([idx[..., :k], idx], -1), np.concatenate([td[..., :k], td], -1))
    p = (td + 1e-6) ** alpha
    p /= p.sum(axis=-1, keepdims=True)
    counts = np.zeros((R, N, C))
    for _ in range(1500):
        d = buf.sample(C, beta=0.4).indices.numpy()[..., k:]
        counts += (d[..., None] == np.arange(C)).sum(axis=2)
    crit = chi2_critical(C - 1)
    for i in range(N):
        assert chi_square(counts[0, i], p[0, i]) < crit
        assert chi_square(counts[0, i], shifted(p[0, i])) > 10 * crit
