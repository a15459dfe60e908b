"""LearnerConfig's speed-related options: the tanh activation (BenchMARL-shaped MLPs) and update_threads."""

from __future__ import annotations

import pytest
import torch

from macph.learner import Learner, make_preset
from macph.learner.networks import init_mlp, layer_sizes, mlp_forward, run_generators

from .conftest import NAV, FakeBuffer, random_batch


@pytest.mark.parametrize("activation, fn", [("relu", torch.relu), ("tanh", torch.tanh)])
def test_forward_applies_the_configured_activation(activation, fn):
    params = init_mlp(layer_sizes(7, 3, hidden=16, n_layers=2), (1, 2, 3), run_generators(0, 2, 0))
    for p in params[1::2]:
        p.normal_()  # non-zero biases so that relu and tanh differ visibly
    x = torch.randn(6, 5, 7)
    h = x
    for l in range(3):
        h = torch.bmm(h, params[2 * l]) + params[2 * l + 1]
        if l < 2:
            h = fn(h)
    assert torch.allclose(mlp_forward(params, x, activation), h, atol=1e-5)
    assert torch.allclose(mlp_forward(params, x), mlp_forward(params, x, "relu"))


def test_activation_is_validated():
    with pytest.raises(ValueError, match=r"LearnerConfig\.activation"):
        make_preset("maddpg", activation="gelu")
    assert make_preset("maddpg").activation == "relu"


@pytest.mark.parametrize("preset", ["maddpg", "map"])
def test_tanh_learner_acts_and_updates(preset):
    cfg = make_preset(preset, activation="tanh", hidden=32, batch_size=16)
    relu = Learner(make_preset(preset, hidden=32, batch_size=16), NAV, 2, seed=3)
    tanh = Learner(cfg, NAV, 2, seed=3)
    obs = torch.randn(2, NAV.n_agents, NAV.obs_dim).numpy()
    a = tanh.act(obs, explore=False)
    assert a.shape == (2, NAV.n_agents, NAV.act_dim)
    assert not torch.allclose(torch.from_numpy(a), torch.from_numpy(relu.act(obs, explore=False)))
    stats = tanh.update(FakeBuffer(random_batch(NAV, 2, 16)), 0.4)
    assert bool(stats["finite"].all())


def test_update_threads_is_validated():
    with pytest.raises(ValueError, match=r"LearnerConfig\.update_threads"):
        make_preset("maddpg", update_threads=-1)


def test_update_threads_changes_threads_only_inside_update_and_not_the_result():
    before = torch.get_num_threads()
    seen: list[int] = []

    class Spy(FakeBuffer):
        def sample(self, batch_size, beta):
            seen.append(torch.get_num_threads())
            return super().sample(batch_size, beta)

    batch = random_batch(NAV, 2, 32)
    a = Learner(make_preset("map", batch_size=32), NAV, 2, seed=1)
    b = Learner(make_preset("map", batch_size=32, update_threads=before + 1), NAV, 2, seed=1)
    for _ in range(3):
        sa = a.update(FakeBuffer(batch), 0.5)
        sb = b.update(Spy(batch), 0.5)
        assert torch.get_num_threads() == before
    assert seen == [before + 1] * 3
    for k in sa:
        assert torch.allclose(sa[k].float(), sb[k].float(), rtol=1e-5, atol=1e-6), k
    for p, q in zip(a.actor + a.critic, b.actor + b.critic):
        assert torch.allclose(p, q, rtol=1e-5, atol=1e-6)
