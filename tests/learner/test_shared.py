"""Parameter sharing (``share_params``): one actor and one critic per run, on one joint batch per run.

The update is checked against a plain per-run reference written from the documented semantics: the
central critic reads each joint transition once and outputs one Q per agent, agent j's Q regresses on
agent j's reward, the actor loss replaces every agent's action by a fresh sample of the shared
policy, and each shared network's loss is the mean of its agents' losses.
"""

from __future__ import annotations

import dataclasses

import numpy as np
import pytest
import torch

from macph.buffers import make_buffer
from macph.learner import Learner, make_preset
from macph.learner.losses import gumbel_softmax

from .conftest import COMM, NAV, FakeBuffer, random_batch

B = 8


def _shared_batch(spec, R, seed=0):
    """A random joint batch broadcast over the learning-agent axis, as a ``groups=1`` buffer returns."""
    full = random_batch(spec, R, B, seed)
    N = spec.n_agents

    def bc(x):
        return x[:, :1].expand(x.shape[0], N, *x.shape[2:])

    return dataclasses.replace(
        full,
        obs=bc(full.obs),
        act=bc(full.act),
        next_obs=bc(full.next_obs),
        weights=bc(full.weights),
        indices=bc(full.indices),
    )


class SharedFake(FakeBuffer):
    groups = 1


def _mlp(params, g, x, act=torch.relu):
    n = len(params) // 2
    for l in range(n):
        x = x @ params[2 * l][g] + params[2 * l + 1][g][0]
        if l < n - 1:
            x = act(x)
    return x


def _clipped_grads(loss, params, clip=0.5):
    grads = torch.autograd.grad(loss, params)
    return [g * clip / max(float(g.norm()), clip) for g in grads]


def test_agent_groups_and_config():
    assert make_preset("maddpg").agent_groups(3) == 3
    assert make_preset("maddpg", share_params=True).agent_groups(3) == 1
    with pytest.raises(ValueError, match="share_params"):
        make_preset("maddpg", share_params="yes")


@pytest.mark.parametrize("spec", [NAV, COMM], ids=["navigation", "communication"])
def test_shared_networks_have_one_group_per_run_and_act_alike(spec):
    R, N = 2, spec.n_agents
    L = Learner(make_preset("maddpg", batch_size=B, share_params=True), spec, R, seed=0)
    assert L.actor[0].shape == (R, spec.obs_dim, 64)
    assert L.critic[0].shape == (R, N * (spec.obs_dim + spec.act_dim), 64) and L.critic[-1].shape == (R, 1, N)
    # the same observation for every agent (and every world) gives every agent the same greedy action
    obs = np.random.default_rng(0).standard_normal((R, spec.obs_dim)).astype(np.float32)
    for shape in ((R, N, spec.obs_dim), (R, 4, N, spec.obs_dim)):
        x = obs.reshape(R, *(1,) * (len(shape) - 2), spec.obs_dim)
        a = L.act(np.broadcast_to(x, shape).copy(), explore=False)
        assert np.allclose(a, a[..., :1, :], atol=1e-6)
        assert not np.allclose(a[0], a[1])  # runs keep their own networks


def test_shared_update_matches_a_per_run_reference():
    spec, R, N = NAV, 2, NAV.n_agents
    od, ad = spec.obs_dim, spec.act_dim
    cfg = make_preset("maddpg", batch_size=B, share_params=True, hidden=16)
    L = Learner(cfg, spec, R, seed=3)
    batch = _shared_batch(spec, R, seed=1)
    batch = dataclasses.replace(batch, done=(torch.arange(R * N * B).reshape(R, N, B) % 5 == 0).float())
    critic0 = [p.detach().clone() for p in L.critic]
    actor0 = [p.detach().clone() for p in L.actor]
    actor_t, critic_t = [p.clone() for p in L.actor_target], [p.clone() for p in L.critic_target]
    gen = torch.Generator()
    gen.set_state(L.gen.get_state())
    u_target = torch.rand((R, B * N, ad), generator=gen)
    u_actor = torch.rand((R, B * N, ad), generator=gen)

    buf = SharedFake(batch)
    L.update(buf, 0.4)

    for r in range(R):
        o, a, o2 = batch.obs[r, 0], batch.act[r, 0], batch.next_obs[r, 0]  # [B, N, d]
        rew, done = batch.rew[r].T, batch.done[r].T  # [B, N]: agent j's own reward and done
        with torch.no_grad():
            a2 = gumbel_softmax(_mlp(actor_t, r, o2.reshape(B * N, od)), spec.act_heads, u_target[r])
            q2 = _mlp(critic_t, r, torch.cat([o2.reshape(B, N * od), a2.reshape(B, N * ad)], -1))  # [B, N]
            y = rew + cfg.gamma * (1 - done) * q2
        crit = [p[r].clone().requires_grad_(True) for p in critic0]
        q = _mlp([c.unsqueeze(0) for c in crit], 0, torch.cat([o.reshape(B, N * od), a.reshape(B, N * ad)], -1))
        loss_c = (q - y).square().mean(dim=0).mean()  # each agent's MSE, then the mean over agents
        for got, want in zip(L.critic, _clipped_grads(loss_c, crit)):
            torch.testing.assert_close(got.grad[r], want, rtol=1e-4, atol=1e-6)
        # actor loss against the *updated* critic, every agent's action from the shared policy
        act = [p[r].clone().requires_grad_(True) for p in actor0]
        logits = _mlp([p.unsqueeze(0) for p in act], 0, o.reshape(B * N, od))
        pi = gumbel_softmax(logits, spec.act_heads, u_actor[r])
        crit1 = [p.detach()[r : r + 1] for p in L.critic]
        q_pi = _mlp(crit1, 0, torch.cat([o.reshape(B, N * od), pi.reshape(B, N * ad)], -1))
        loss_a = -q_pi.mean() + cfg.actor_reg * logits.square().mean()
        for got, want in zip(L.actor, _clipped_grads(loss_a, act)):
            torch.testing.assert_close(got.grad[r], want, rtol=1e-4, atol=1e-6)

    idx, td = buf.priority_calls[-1]
    assert td.shape == (R, N, B) and torch.equal(idx, batch.indices)


def test_shared_update_refuses_a_per_agent_buffer():
    L = Learner(make_preset("maddpg", batch_size=B, share_params=True), NAV, 2, seed=0)
    with pytest.raises(ValueError, match="agent group"):
        L.update(FakeBuffer(random_batch(NAV, 2, B)), 0.4)  # FakeBuffer: one batch per agent


@pytest.mark.parametrize("name", ["ddpg", "maddpg", "matd3", "macph"])
def test_every_preset_updates_with_shared_params_on_a_real_buffer(name):
    spec, R, N = COMM, 2, COMM.n_agents
    cfg = make_preset(name, batch_size=B, share_params=True, replay={"recent": 4})
    L = Learner(cfg, spec, R, seed=0)
    buf = make_buffer(cfg.replay, R, N, spec.obs_dim, spec.act_dim, seed=0, groups=cfg.agent_groups(N))
    rng = np.random.default_rng(0)
    for _ in range(3 * B):
        o = rng.standard_normal((R, N, spec.obs_dim)).astype(np.float32)
        buf.add(o, L.act(o), rng.standard_normal((R, N)), o, np.zeros((R, N)))
    before = [p.detach().clone() for p in L.actor + L.critic]
    for _ in range(2):
        stats = L.update(buf, 0.5)
    assert stats["critic_loss"].shape == (R, N) and torch.isfinite(stats["critic_loss"]).all()
    assert stats["finite"].all()
    if cfg.exploration == "param_noise":
        assert stats["sigma"].shape == (R, 1)
    assert all(not torch.equal(p, q) for p, q in zip(L.actor + L.critic, before))


def test_learner_checkpoint_refuses_the_other_sharing_mode():
    shared = Learner(make_preset("maddpg", batch_size=B, share_params=True), NAV, 2, seed=0)
    own = Learner(make_preset("maddpg", batch_size=B), NAV, 2, seed=0)
    with pytest.raises(ValueError, match="agent_groups"):
        own.load_state_dict(shared.state_dict())
    sd = own.state_dict()
    del sd["meta"]["agent_groups"]  # a checkpoint written before parameter sharing existed
    own.load_state_dict(sd)


@pytest.mark.parametrize("spec", [NAV, COMM], ids=["navigation", "communication"])
def test_shared_act_maps_every_agent_and_world_through_its_runs_actor(spec):
    R, N, E = 2, spec.n_agents, 4
    L = Learner(make_preset("maddpg", batch_size=B, share_params=True, hidden=16), spec, R, seed=1)
    obs = np.random.default_rng(1).standard_normal((R, E, N, spec.obs_dim)).astype(np.float32)
    got = L.act(obs, explore=False)
    assert got.shape == (R, E, N, spec.act_dim)
    for r in range(R):
        logits = _mlp(L.actor, r, torch.from_numpy(obs[r]))  # [E, N, act_dim]
        off, want = 0, []
        for h in spec.act_heads:
            want.append(torch.softmax(logits[..., off : off + h], -1))
            off += h
        np.testing.assert_allclose(got[r], torch.cat(want, -1).detach().numpy(), rtol=1e-5, atol=1e-6)
    # one world per run takes the other path through act()
    np.testing.assert_allclose(L.act(obs[:, 0], explore=False), got[:, 0], rtol=1e-5, atol=1e-6)


def test_a_per_agent_learner_refuses_a_shared_buffer():
    L = Learner(make_preset("maddpg", batch_size=B), NAV, 2, seed=0)
    with pytest.raises(ValueError, match="agent group"):
        L.update(SharedFake(_shared_batch(NAV, 2)), 0.4)


def test_huge_but_finite_parameters_are_not_reported_non_finite():
    L = Learner(make_preset("maddpg", batch_size=B), NAV, 2, seed=0)
    with torch.no_grad():
        L.critic[0][1].fill_(3e38)  # run 0, agent 1: every element finite, their sum overflows
        assert not torch.isfinite(L.critic[0][1].sum())
        assert L._finite_per_run().tolist() == [True, True]
        L.critic[0][4, 0, 0] = float("nan")  # run 1, agent 1
        assert L._finite_per_run().tolist() == [True, False]
