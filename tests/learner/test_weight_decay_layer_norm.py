"""Lyle et al.'s plasticity control: weight decay (``learner.weight_decay``) and the critic's LayerNorm
(``learner.critic_layer_norm``; the actor's is ``learner.apsn.layer_norm``)."""

from __future__ import annotations

import pytest
import torch

from macph.learner import Learner, make_preset

from .conftest import NAV, FakeBuffer, random_batch

B = 16


def _learner(**kw) -> Learner:
    return Learner(make_preset("maddpg", batch_size=B, hidden=8, **kw), NAV, 2, 0)


def _zero_gradient_step(L: Learner) -> tuple[list[torch.Tensor], list[torch.Tensor]]:
    before = [p.detach().clone() for p in L.actor]
    for p in L.actor:
        p.grad = torch.zeros_like(p)
    L.opt_actor.step()
    return before, [p.detach().clone() for p in L.actor]


def test_decoupled_decay_shrinks_a_weight_by_lr_wd_theta_on_a_zero_gradient_step():
    L = _learner(weight_decay={"enabled": True, "coef": 0.1})
    assert isinstance(L.opt_actor, torch.optim.AdamW) and isinstance(L.opt_critic, torch.optim.AdamW)
    before, after = _zero_gradient_step(L)
    lr, wd = 0.01, 0.1
    for w0, w1 in zip(before[0::2], after[0::2]):  # weights: θ − lr·wd·θ (Adam's own step is 0 at zero moments)
        torch.testing.assert_close(w0 - w1, lr * wd * w0, rtol=1e-4, atol=1e-9)
        assert torch.equal(w1, w0 * (1 - lr * wd))
    for b0, b1 in zip(before[1::2], after[1::2]):  # biases are not decayed
        assert torch.equal(b0, b1)


def test_l2_decay_is_added_to_the_gradient_before_adam():
    L = _learner(weight_decay={"enabled": True, "coef": 0.1, "kind": "l2"})
    assert type(L.opt_actor) is torch.optim.Adam
    before, after = _zero_gradient_step(L)
    # g = wd·θ, so Adam's first step is lr·g/(|g| + ε) = lr·sign(θ) (where |g| ≫ ε)
    w0, w1 = before[0], after[0]
    big = (0.1 * w0).abs() > 1e-5
    torch.testing.assert_close((w0 - w1)[big], 0.01 * torch.sign(w0)[big], rtol=1e-3, atol=1e-6)
    assert torch.equal(before[1], after[1])


def test_off_is_plain_adam_over_all_parameters():
    L = _learner()
    assert type(L.opt_actor) is torch.optim.Adam and len(L.opt_actor.param_groups) == 1
    assert L.opt_actor.param_groups[0]["weight_decay"] == 0


def test_decay_trains_and_resumes():
    L = _learner(weight_decay={"enabled": True}, critic_layer_norm=True)
    buf = FakeBuffer(random_batch(NAV, 2, B))
    L.update(buf)
    M = _learner(weight_decay={"enabled": True}, critic_layer_norm=True)
    M.load_state_dict(L.state_dict())
    for X in (L, M):
        X.update(buf)
    assert all(torch.equal(p, q) for p, q in zip(L.actor + L.critic, M.actor + M.critic))


def _by_hand(params: list[torch.Tensor], x: torch.Tensor) -> torch.Tensor:
    """act(LN(x W0 + b0)) -> act(LN(h W1 + b1)) -> h W2 + b2, LayerNorm without gain or bias."""
    h = x
    for l in range(3):
        h = torch.bmm(h, params[2 * l]) + params[2 * l + 1]
        if l < 2:
            mu, var = h.mean(-1, keepdim=True), h.var(-1, unbiased=False, keepdim=True)
            h = torch.relu((h - mu) / torch.sqrt(var + 1e-5))
    return h


@pytest.mark.parametrize("target", [False, True])
def test_the_critics_layer_norm_is_applied_before_every_hidden_activation(target):
    L = _learner(critic_layer_norm=True)
    b = random_batch(NAV, 2, B)
    q = L.critic_values(b.obs, b.act, target=target)  # [C, R, N, B]
    params = [p.detach() for p in (L.critic_target if target else L.critic)]
    x = torch.cat([b.obs.reshape(6, B, -1), b.act.reshape(6, B, -1)], -1)
    torch.testing.assert_close(q, _by_hand(params, x).reshape(1, 2, 3, B), rtol=1e-5, atol=1e-5)
    plain = _learner()
    assert not torch.allclose(q, plain.critic_values(b.obs, b.act, target=target))
