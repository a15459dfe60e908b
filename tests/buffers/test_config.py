"""ReplayConfig defaults, validation messages, and make_buffer's dispatch."""

from __future__ import annotations

import dataclasses
import os

import numpy as np
import pytest

from macph.buffers import CompositeReplay, PrioritisedReplay, ReplayConfig, UniformReplay, make_buffer


def test_defaults_are_per_and_maddpg() -> None:
    cfg = ReplayConfig()
    assert (cfg.kind, cfg.capacity, cfg.recent) == ("uniform", 1_000_000, 128)
    assert (cfg.alpha, cfg.beta0, cfg.eps) == (0.6, 0.4, 1e-6)
    with pytest.raises(dataclasses.FrozenInstanceError):
        cfg.alpha = 0.5  # type: ignore[misc]


@pytest.mark.parametrize(
    ("kwargs", "message"),
    [
        ({"capacity": 0}, "replay.capacity must be > 0, got 0"),
        ({"capacity": -5}, "replay.capacity must be > 0, got -5"),
        ({"capacity": 1.5}, "replay.capacity must be an int, got 1.5"),
        ({"recent": 0}, "replay.recent must be > 0, got 0"),
        ({"alpha": -0.1}, r"replay.alpha must be a number in \[0, 1\] \(PER's range\), got -0.1"),
        ({"alpha": float("nan")}, r"replay.alpha must be a number in \[0, 1\] \(PER's range\), got nan"),
        ({"alpha": 1e30}, r"replay.alpha must be a number in \[0, 1\] \(PER's range\), got 1e\+30"),
        ({"beta0": 1.5}, r"replay.beta0 must be in \[0, 1\], got 1.5"),
        ({"beta0": -0.1}, r"replay.beta0 must be in \[0, 1\], got -0.1"),
        ({"eps": 0.0}, "replay.eps must be > 0, got 0.0"),
        ({"kind": "per"}, "replay.kind must be one of uniform, prioritised, composite, got 'per'"),
        ({"kind": "composite", "capacity": 100, "recent": 100}, "replay.recent must be < replay.capacity"),
    ],
)
def test_validation_messages(kwargs: dict, message: str) -> None:
    with pytest.raises(ValueError, match=message):
        ReplayConfig(**kwargs)


def test_recent_may_exceed_capacity_when_unused() -> None:
    assert ReplayConfig(kind="uniform", capacity=10).recent == 128


def test_beta_schedule() -> None:
    cfg = ReplayConfig(beta0=0.4)
    assert cfg.beta_at(0.0) == 0.4 and cfg.beta_at(1.0) == 1.0 and cfg.beta_at(2.0) == 1.0
    assert cfg.beta_at(0.5) == pytest.approx(0.7)


def test_make_buffer_dispatch() -> None:
    u = make_buffer(ReplayConfig(capacity=10), 2, 3, 4, 5, seed=0)
    p = make_buffer(ReplayConfig(kind="prioritised", capacity=10, alpha=0.7, eps=0.01), 2, 3, 4, 5, seed=0)
    c = make_buffer(ReplayConfig(kind="composite", capacity=10, recent=4), 2, 3, 4, 5, seed=0)
    assert type(u) is UniformReplay and type(p) is PrioritisedReplay and type(c) is CompositeReplay
    assert (p.alpha, p.eps, p.capacity) == (0.7, 0.01, 10)
    assert c.recent == 4 and c.tree.num_trees == 6
    assert (u.num_runs, u.n_agents, u.obs_dim, u.act_dim) == (2, 3, 4, 5)


def test_bytes_per_transition_navigation() -> None:
    """Navigation (N=3, obs 18, act 5): 129 float32 per joint transition, plus 3 float64 trees."""
    u = make_buffer(ReplayConfig(capacity=1_000_000), 5, 3, 18, 5, seed=0)
    c = make_buffer(ReplayConfig(kind="composite", capacity=1_000_000), 5, 3, 18, 5, seed=0)
    assert u.bytes_per_transition == 3 * (18 + 5 + 18 + 1 + 1) * 4 == 516
    assert c.bytes_per_transition == 516 + 50  # 3 trees * 2 nodes * 8 B * 2^20 / 1e6
    assert c.nbytes < 3.0e9  # 5 runs at capacity 1e6 fit the 4 GB target


@pytest.mark.skipif(not os.path.exists("/proc/self/statm"), reason="needs Linux /proc")
def test_paper_scale_allocation_is_lazy() -> None:
    """Building 5 runs at capacity 1e6 (2.8 GB reserved) maps pages only as they fill."""

    def rss() -> int:
        with open("/proc/self/statm") as f:
            return int(f.read().split()[1]) * os.sysconf("SC_PAGE_SIZE")

    before = rss()
    buf = make_buffer(ReplayConfig(kind="composite"), 5, 3, 18, 5, seed=0)
    for t in range(300):
        x = np.full((5, 3, 18), t, np.float32)
        buf.add(x, np.zeros((5, 3, 5)), np.zeros((5, 3)), x, np.zeros((5, 3)))
    buf.sample(256, 0.4)
    assert rss() - before < 200e6
