"""Batched MLPs: initialisation, forward equivalence with per-group networks, run independence."""

from __future__ import annotations

import math

import torch

from macph.learner import Learner, make_preset
from macph.learner.networks import init_mlp, layer_sizes, mlp_forward, run_generators

from .conftest import NAV


def test_init_is_glorot_uniform_with_zero_biases():
    p = init_mlp(layer_sizes(18, 5), (2, 3, 4), run_generators(0, 3, 0))
    assert [tuple(t.shape) for t in p] == [
        (24, 18, 64),
        (24, 1, 64),
        (24, 64, 64),
        (24, 1, 64),
        (24, 64, 5),
        (24, 1, 5),
    ]
    for w, (fi, fo) in zip(p[0::2], [(18, 64), (64, 64), (64, 5)]):
        lim = math.sqrt(6 / (fi + fo))
        assert w.abs().max() <= lim and w.abs().max() > 0.9 * lim
        assert abs(w.std().item() - lim / math.sqrt(3)) < 0.1 * lim  # std of U(±lim)
    assert all((b == 0).all() for b in p[1::2])


def test_forward_equals_per_group_mlp():
    g = torch.Generator().manual_seed(3)
    p = init_mlp(layer_sizes(7, 3, hidden=8), (1, 2, 3), run_generators(1, 2, 0))
    p = [t + 0.1 * torch.randn(t.shape, generator=g) for t in p]  # non-zero biases too
    x = torch.randn(6, 11, 7, generator=g)
    out = mlp_forward(p, x)
    for k in range(6):
        h = torch.relu(x[k] @ p[0][k] + p[1][k])
        h = torch.relu(h @ p[2][k] + p[3][k])
        assert torch.allclose(out[k], h @ p[4][k] + p[5][k], atol=1e-6)


def test_targets_are_initialised_independently_and_runs_do_not_depend_on_R():
    cfg = make_preset("maddpg")
    one = Learner(cfg, NAV, num_runs=1, seed=5)
    three = Learner(cfg, NAV, num_runs=3, seed=5)
    for a, t in zip(one.actor, one.actor_target):
        if a.dim() == 3 and a.shape[1] > 1:  # weights (biases are all zero)
            assert not torch.equal(a, t)
    # run 0 of a 3-run learner starts exactly as a 1-run learner with the same seed; run 1 differs
    for a1, a3 in zip(one.actor + one.critic, three.actor + three.critic):
        assert torch.equal(a1, a3[: a1.shape[0]])
    assert not torch.equal(three.actor[0][:3], three.actor[0][3:6])


def test_forward_on_input_parts_equals_concatenated_input():
    g = torch.Generator().manual_seed(4)
    p = init_mlp(layer_sizes(9, 1, hidden=16), (1, 2, 2), run_generators(2, 2, 0))
    p = [t + 0.1 * torch.randn(t.shape, generator=g) for t in p]
    a, b = torch.randn(4, 100, 6, generator=g), torch.randn(4, 100, 3, generator=g)
    assert torch.allclose(mlp_forward(p, (a, b)), mlp_forward(p, torch.cat([a, b], -1)), atol=1e-5)
    assert torch.allclose(mlp_forward(p, (a[:, :5], b[:, :5])), mlp_forward(p, torch.cat([a, b], -1)[:, :5]), atol=1e-5)
