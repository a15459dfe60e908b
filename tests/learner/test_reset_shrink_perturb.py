"""Periodic resets (``learner.reset``) and shrink-and-perturb (``learner.shrink_perturb``).

A reset after update K leaves exactly the networks a fresh learner draws from each run's generator for
that event (``derived_seed(seed, r, 1, K)``), a fresh Adam and σ_0, and leaves the buffer alone; a
shrink-perturb leaves λθ + σθ_fresh. A twin learner with the mechanism off gives θ, the parameters the
update itself produced.
"""

from __future__ import annotations

import numpy as np
import pytest
import torch

from macph.buffers import make_buffer
from macph.learner import Learner, make_preset
from macph.learner.adaptation import STREAM_RESET, STREAM_SHRINK_PERTURB
from macph.learner.networks import derived_seed, init_mlp, layer_sizes

from .conftest import NAV, FakeBuffer, random_batch

B, H = 16, 8


def _learner(name: str = "maddpg", R: int = 2, seed: int = 0, **kw) -> Learner:
    return Learner(make_preset(name, batch_size=B, hidden=H, **kw), NAV, R, seed)


def _nets(L: Learner) -> list[list[torch.Tensor]]:
    return [[p.detach().clone() for p in net] for net in (L.actor, L.critic, L.actor_target, L.critic_target)]


def _expected_fresh(L: Learner, stream: int, n: int) -> list[list[torch.Tensor]]:
    """What a fresh learner draws from run r's generator seeded with derived_seed(seed, r, stream, n):
    actors, critics, target actors, target critics, in that order (Glorot uniform weights, zero biases)."""
    gens = [torch.Generator().manual_seed(derived_seed(L.seed, r, stream, n)) for r in range(L.R)]
    a = layer_sizes(NAV.obs_dim, NAV.act_dim, H, 2)
    c = layer_sizes(NAV.n_agents * (NAV.obs_dim + NAV.act_dim), 1, H, 2)
    lead_a, lead_c = (1, L.R, L.L), (L.C, L.R, L.L)
    return [init_mlp(a, lead_a, gens), init_mlp(c, lead_c, gens), init_mlp(a, lead_a, gens), init_mlp(c, lead_c, gens)]


def _assert_equal_nets(got: list[list[torch.Tensor]], want: list[list[torch.Tensor]]) -> None:
    for g_net, w_net in zip(got, want, strict=True):
        for g, w in zip(g_net, w_net, strict=True):
            assert torch.equal(g, w)


@pytest.mark.parametrize("name", ["maddpg", "matd3", "map"])
def test_a_reset_after_update_k_is_a_fresh_draw_from_the_runs_generator(name):
    L = _learner(name, **{"reset.enabled": True, "reset.every": 3})
    buf = FakeBuffer(random_batch(NAV, 2, B))
    for _ in range(2):
        L.update(buf)
    before = _nets(L)
    assert all(torch.equal(a, b) for a, b in zip(before[0], [p.detach() for p in L.actor]))
    L.update(buf)  # update 3: the reset follows it
    _assert_equal_nets(_nets(L), _expected_fresh(L, STREAM_RESET, 3))
    assert not torch.equal(_nets(L)[0][0], before[0][0])
    for opt in (L.opt_actor, L.opt_critic):  # a fresh Adam: zero moments and step count
        for state in opt.state.values():
            assert all(not v.any() for v in state.values())


def test_between_resets_nothing_is_reinitialised():
    L = _learner(**{"reset.enabled": True, "reset.every": 3})
    M = _learner()
    buf = FakeBuffer(random_batch(NAV, 2, B))
    for _ in range(2):
        L.update(buf)
        M.update(buf)
    _assert_equal_nets(_nets(L), _nets(M))


def test_after_a_reset_the_next_update_is_a_fresh_learners_first_update():
    """Zeroed Adam state is a fresh Adam: a new learner given the reset networks and the same noise stream
    makes the same next update, bit for bit."""
    L = _learner(**{"reset.enabled": True, "reset.every": 2})
    buf = FakeBuffer(random_batch(NAV, 2, B))
    L.update(buf)
    L.update(buf)  # reset after this one
    M = _learner()
    with torch.no_grad():
        for mine, theirs in zip(_nets(L), (M.actor, M.critic, M.actor_target, M.critic_target)):
            for a, p in zip(mine, theirs):
                p.copy_(a)
    M.gen.set_state(L.gen.get_state())
    L.update(buf)
    M.update(buf)
    _assert_equal_nets(_nets(L), _nets(M))


def test_a_reset_sets_apsn_sigma_back_to_sigma0():
    L = _learner("map", **{"reset.enabled": True, "reset.every": 2})
    buf = FakeBuffer(random_batch(NAV, 2, B))
    L.update(buf)
    assert not torch.allclose(L.exploration.sigma, torch.full((2, 3), 0.2))  # σ moved by one step
    L.update(buf)
    assert torch.equal(L.exploration.sigma, torch.full((2, 3), 0.2))


def test_a_reset_leaves_the_replay_buffer_alone():
    cfg = make_preset("maddpg", batch_size=B, hidden=H, **{"reset.enabled": True, "reset.every": 1})
    buf = make_buffer(cfg.replay, 2, 3, NAV.obs_dim, NAV.act_dim, seed=0)
    rng = np.random.default_rng(0)
    for _ in range(40):
        buf.add(
            rng.standard_normal((2, 3, NAV.obs_dim)),
            rng.random((2, 3, NAV.act_dim)),
            rng.standard_normal((2, 3)),
            rng.standard_normal((2, 3, NAV.obs_dim)),
            np.zeros((2, 3)),
        )
    data, size, ptr = buf._np.copy(), len(buf), buf._ptr
    L = Learner(cfg, NAV, 2, 0)
    L.update(buf)
    assert np.array_equal(buf._np, data) and len(buf) == size and buf._ptr == ptr


def _run_slice(t: torch.Tensor, C: int, R: int, r: int) -> torch.Tensor:
    """Run r's groups of a stacked tensor (groups row-major [C, R, L])."""
    return t.reshape(C, R, -1, *t.shape[1:])[:, r]


@pytest.mark.parametrize("name", ["maddpg", "matd3"])
def test_run_zeros_reset_does_not_depend_on_the_other_runs(name):
    """Run 0's fresh networks are a function of (seed, run 0, the event): the same with 1 or 3 runs, though the
    runs' networks before the reset differ (the update noise is drawn over the run axis)."""
    one, three = (_learner(name, R=R, **{"reset.enabled": True, "reset.every": 2}) for R in (1, 3))
    before = []
    for L in (one, three):
        buf = FakeBuffer(random_batch(NAV, L.R, B, seed=L.R))  # other data in every run
        L.update(buf)
        before.append(_run_slice(L.critic[0].detach().clone(), L.C, L.R, 0))
        L.update(buf)
    assert not torch.equal(*before)
    for a_net, b_net, C in zip(_nets(one), _nets(three), (1, one.C, 1, one.C)):
        for a, b in zip(a_net, b_net):
            assert torch.equal(_run_slice(a, C, 1, 0), _run_slice(b, C, 3, 0))


@pytest.mark.parametrize("name", ["maddpg", "matd3"])
def test_shrink_perturb_is_lambda_theta_plus_sigma_theta_fresh(name):
    L = _learner(name, **{"shrink_perturb.enabled": True, "shrink_perturb.every": 2})
    M = _learner(name)  # the same updates without the mechanism: θ
    buf = FakeBuffer(random_batch(NAV, 2, B))
    for X in (L, M):
        X.update(buf)
        X.update(buf)
    theta, fresh = _nets(M), _expected_fresh(L, STREAM_SHRINK_PERTURB, 2)
    for got_net, t_net, f_net in zip(_nets(L), theta, fresh):
        for got, t, f in zip(got_net, t_net, f_net):
            torch.testing.assert_close(got, 0.4 * t + 0.1 * f, rtol=1e-6, atol=1e-7)
    for opt in (L.opt_actor, L.opt_critic):  # the source builds a new optimiser after each shrink-perturb
        assert all(not v.any() for state in opt.state.values() for v in state.values())


def test_shrink_perturb_with_own_factors_and_sigma_kept():
    sp = {"enabled": True, "every": 1, "shrink": 0.5, "perturb": 0.25}
    L = _learner("map", shrink_perturb=sp)
    M = _learner("map")
    buf = FakeBuffer(random_batch(NAV, 2, B))
    L.update(buf)
    M.update(buf)
    fresh = _expected_fresh(L, STREAM_SHRINK_PERTURB, 1)
    torch.testing.assert_close(L.actor[0].detach(), 0.5 * M.actor[0].detach() + 0.25 * fresh[0][0])
    assert torch.equal(L.exploration.sigma, M.exploration.sigma)  # APSN's σ is not part of shrink-perturb
