"""Shared fixtures: the two scenario shapes and a tiny fake replay buffer returning fixed Batches."""

from __future__ import annotations

import dataclasses

import pytest
import torch

from macph.buffers.batch import Batch
from macph.spec import EnvSpec

NAV = EnvSpec(n_agents=3, obs_dim=18, act_heads=(5,))
COMM = EnvSpec(n_agents=2, obs_dim=21, act_heads=(5, 10))


def random_batch(spec: EnvSpec, R: int, B: int, seed: int = 0, weights: torch.Tensor | None = None) -> Batch:
    """A random Batch of the documented shapes (soft actions: per-agent probability vectors per head)."""
    g = torch.Generator().manual_seed(seed)
    N, od = spec.n_agents, spec.obs_dim
    act = torch.cat([torch.softmax(torch.randn(R, N, B, N, h, generator=g), -1) for h in spec.act_heads], -1)
    return Batch(
        obs=torch.randn(R, N, B, N, od, generator=g),
        act=act,
        rew=torch.randn(R, N, B, generator=g),
        next_obs=torch.randn(R, N, B, N, od, generator=g),
        done=torch.zeros(R, N, B),
        weights=torch.ones(R, N, B) if weights is None else weights,
        indices=torch.arange(R * N * B, dtype=torch.int64).reshape(R, N, B) % 97,
    )


class FakeBuffer:
    """Returns the same Batch every time and records the priority updates it is handed."""

    def __init__(self, batch: Batch) -> None:
        self.batch = batch
        self.priority_calls: list[tuple[torch.Tensor, torch.Tensor]] = []
        self.sample_calls: list[tuple[int, float]] = []

    def sample(self, batch_size: int, beta: float) -> Batch:
        self.sample_calls.append((batch_size, beta))
        assert batch_size == self.batch.rew.shape[-1]
        return self.batch

    def update_priorities(self, indices, td_abs) -> None:
        self.priority_calls.append((torch.as_tensor(indices).clone(), torch.as_tensor(td_abs).clone()))

    def replace(self, **kw) -> FakeBuffer:
        return FakeBuffer(dataclasses.replace(self.batch, **kw))


@pytest.fixture(params=["navigation", "communication"])
def spec(request) -> EnvSpec:
    return NAV if request.param == "navigation" else COMM


@pytest.fixture(autouse=True)
def _one_thread():
    """Tiny test tensors gain nothing from intra-op threads, and on a shared 2-core machine spinning
    OpenMP threads make every op slow; restore the setting afterwards (it is process-wide)."""
    old = torch.get_num_threads()
    torch.set_num_threads(1)
    yield
    torch.set_num_threads(old)
