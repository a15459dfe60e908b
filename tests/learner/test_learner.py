"""The batched update: targets, critic inputs, run independence, clipping, checkpoints, all presets."""

from __future__ import annotations

import numpy as np
import pytest
import torch

from macph.learner import PRESETS, Learner, make_preset
from macph.learner.learner import clip_grad_norm_per_group_

from .conftest import COMM, NAV, FakeBuffer, random_batch

B = 16


def _learner(name, spec=NAV, R=2, seed=0, **kw):
    kw.setdefault("replay", {"recent": 8})  # composite presets need |T| < B
    return Learner(make_preset(name, batch_size=B, **kw), spec, R, seed)


def _params(L):
    return L.actor + L.critic + L.actor_target + L.critic_target


@pytest.mark.parametrize("name", sorted(PRESETS))
def test_smoke_update_every_preset(name, spec):
    R = 2
    L = _learner(name, spec, R)
    buf = FakeBuffer(random_batch(spec, R, B))
    before = [p.detach().clone() for p in L.actor + L.critic]
    for _ in range(2):
        stats = L.update(buf, 0.5)
    assert buf.sample_calls == [(B, 0.5)] * 2
    for key in ("critic_loss", "actor_loss", "q_mean", "td_abs_mean"):
        assert stats[key].shape == (R, spec.n_agents) and torch.isfinite(stats[key]).all()
    assert stats["finite"].shape == (R,) and stats["finite"].all()
    if make_preset(name).exploration == "param_noise":
        assert stats["sigma"].shape == (R, spec.n_agents)
    assert all(not torch.equal(p, q) for p, q in zip(L.actor + L.critic, before))
    idx, td = buf.priority_calls[-1]
    assert torch.equal(idx, buf.batch.indices) and td.shape == (R, spec.n_agents, B) and (td >= 0).all()
    a = L.act(np.zeros((R, spec.n_agents, spec.obs_dim), np.float32))
    assert a.shape == (R, spec.n_agents, spec.act_dim) and np.isfinite(a).all()


def _set_constant_target_critics(L, values):
    """Target critic c outputs the constant values[c] (zero output weights, bias = value)."""
    with torch.no_grad():
        G = L.R * L.N
        L.critic_target[-2].zero_()
        for c, v in enumerate(values):
            L.critic_target[-1][c * G : (c + 1) * G].fill_(v)


@pytest.mark.parametrize("values, expected", [((1.0, -2.0), -2.0), ((-3.0, 5.0), -3.0)])
def test_matd3_target_is_min_of_twin_targets(values, expected):
    L = _learner("matd3")
    _set_constant_target_critics(L, values)
    b = random_batch(NAV, 2, B)
    b = FakeBuffer(b).replace(done=(torch.arange(B) % 2).float().expand(2, 3, B)).batch
    y, q_next = L.td_target(b)
    assert q_next.shape == (2, 2, 3, B)
    assert torch.allclose(y, b.rew + 0.95 * (1 - b.done) * expected)


def test_matd3_target_min_with_real_networks():
    L = _learner("matd3", target_noise=0.0)
    b = random_batch(NAV, 2, B)
    state = L.gen.get_state()
    y, q_next = L.td_target(b)
    assert not torch.allclose(q_next[0], q_next[1])
    assert torch.equal(y, b.rew + 0.95 * torch.minimum(q_next[0], q_next[1]))
    L.gen.set_state(state)  # same Gumbel draws ⇒ same target
    assert torch.equal(L.td_target(b)[0], y)


def test_maddpg_target_hand_value():
    L = _learner("maddpg")
    _set_constant_target_critics(L, (0.5,))
    b = random_batch(NAV, 2, B)
    y, _ = L.td_target(b)
    assert torch.allclose(y, b.rew + 0.95 * 0.5)


def test_ddpg_critic_ignores_other_agents_maddpg_does_not():
    b = random_batch(NAV, 1, B)
    for name, other_grad_zero in (("ddpg", True), ("maddpg", False)):
        L = _learner(name, R=1)
        obs = b.obs.clone().requires_grad_(True)
        act = b.act.clone().requires_grad_(True)
        L.critic_values(obs, act)[0, 0, 0].sum().backward()  # agent 0's critic
        assert obs.grad[0, 0, :, 0].abs().sum() > 0 and act.grad[0, 0, :, 0].abs().sum() > 0
        others = obs.grad[0, 0, :, 1:].abs().sum() + act.grad[0, 0, :, 1:].abs().sum()
        assert (others == 0) == other_grad_zero
        # and agent 0's critic never looks at another learning agent's batch
        assert obs.grad[0, 1:].abs().sum() == 0


def test_actor_input_replaces_only_own_action():
    L = _learner("maddpg", R=1)
    b = random_batch(NAV, 1, B)
    own = torch.full((3, B, 5), 7.0)
    x = torch.cat(L.ci.actor_input(b.obs, b.act, own), -1).reshape(1, 3, B, -1)
    acts = x[..., 3 * 18 :].reshape(1, 3, B, 3, 5)
    for i in range(3):
        for j in range(3):
            expect = own.reshape(1, 3, B, 5)[:, i] if i == j else b.act[:, i, :, j]
            assert torch.equal(acts[:, i, :, j], expect)


def test_central_critic_input_is_all_obs_then_all_acts():
    L = _learner("maddpg", R=2)
    b = random_batch(NAV, 2, B)
    x = torch.cat(L.ci.critic_input(b.obs, b.act), -1).reshape(2, 3, B, -1)
    r, i, k = 1, 2, 5
    expect = torch.cat([b.obs[r, i, k, j] for j in range(3)] + [b.act[r, i, k, j] for j in range(3)])
    assert torch.equal(x[r, i, k], expect)
    local = _learner("ddpg", R=2)
    xl = torch.cat(local.ci.critic_input(b.obs, b.act), -1).reshape(2, 3, B, -1)
    assert torch.equal(xl[r, i, k], torch.cat([b.obs[r, i, k, i], b.act[r, i, k, i]]))


def test_target_input_uses_target_actor_j_on_agent_js_next_obs():
    L = _learner("maddpg", R=2)
    b = random_batch(NAV, 2, B)

    # a "policy" that tags each action with its group (r, j) and echoes the first obs feature
    def policy(x):
        G = x.shape[0]
        tag = torch.arange(G, dtype=torch.float32).reshape(G, 1, 1).expand(G, x.shape[1], 1)
        return torch.cat([tag, x[..., :1], torch.zeros(G, x.shape[1], 3)], -1)

    _, acts = L.ci.target_input(b.next_obs, policy)
    acts = acts.reshape(2, 3, B, 3, 5)
    for r in range(2):
        for i in range(3):
            for j in range(3):
                assert torch.all(acts[r, i, :, j, 0] == r * 3 + j)
                assert torch.equal(acts[r, i, :, j, 1], b.next_obs[r, i, :, j, 0])


@pytest.mark.parametrize("name", ["maddpg", "macph", "macph-td3", "ddpg"])
def test_update_moves_only_its_own_run(name):
    R = 3
    batch = random_batch(NAV, R, B)
    L1, L2 = _learner(name, R=R, seed=1), _learner(name, R=R, seed=1)
    # perturb run 1's data and its parameters in the second learner
    obs = batch.obs.clone()
    obs[1] += 5.0
    rew = batch.rew.clone()
    rew[1] = -100.0
    with torch.no_grad():
        for p in L2.critic:
            C = p.shape[0] // (R * 3)
            p.view(C, R, 3, *p.shape[1:])[:, 1].mul_(1.5)
    b2 = FakeBuffer(batch).replace(obs=obs, rew=rew)
    for _ in range(2):
        s1 = L1.update(FakeBuffer(batch), 0.4)
        s2 = L2.update(b2, 0.4)
    keep = [0, 2]
    for p1, p2 in zip(_params(L1), _params(L2)):
        C = p1.shape[0] // (R * 3)
        v1, v2 = p1.detach().view(C, R, 3, -1), p2.detach().view(C, R, 3, -1)
        assert torch.equal(v1[:, keep], v2[:, keep])
        assert not torch.equal(v1[:, 1], v2[:, 1])
    assert torch.equal(s1["critic_loss"][keep], s2["critic_loss"][keep])
    assert not torch.equal(s1["critic_loss"][1], s2["critic_loss"][1])


def test_non_finite_run_is_flagged_and_does_not_spread():
    R = 3
    batch = random_batch(NAV, R, B)
    rew = batch.rew.clone()
    rew[2] = float("nan")
    L = _learner("macph", R=R)
    s = L.update(FakeBuffer(batch).replace(rew=rew), 0.4)
    assert s["finite"].tolist() == [True, True, False]
    for p in L.actor + L.critic:
        C = p.shape[0] // (R * 3)
        v = p.detach().view(C, R, -1)
        assert torch.isfinite(v[:, :2]).all()


def test_per_group_clipping_is_independent():
    p = torch.zeros(3, 2, 2, requires_grad=True)
    g = torch.zeros(3, 2, 2)
    g[0, 0, 0], g[0, 1, 1] = 3.0, 4.0  # norm 5 -> 0.5
    g[1, 0, 1] = 0.1  # norm 0.1: unchanged
    g[2] = 1.0  # norm 2 -> 0.5
    p.grad = g.clone()
    clip_grad_norm_per_group_([p], 0.5)
    assert torch.allclose(p.grad[0, 0, 0], torch.tensor(0.3)) and torch.allclose(p.grad[0, 1, 1], torch.tensor(0.4))
    assert torch.equal(p.grad[1], g[1])
    assert torch.allclose(p.grad[2], torch.full((2, 2), 0.25))
    norms = torch.linalg.vector_norm(p.grad.reshape(3, -1), dim=1)
    assert torch.allclose(norms, torch.tensor([0.5, 0.1, 0.5]))


def test_gradients_are_clipped_in_the_update(monkeypatch):
    """Huge rewards: every group's every tensor moves by ≤ lr per element in Adam's first step."""
    L = _learner("maddpg", R=2)
    b = FakeBuffer(random_batch(NAV, 2, B)).replace(rew=torch.full((2, 3, B), 1e6))
    seen = []
    import macph.learner.learner as mod

    real = mod.clip_grad_norm_per_group_

    def spy(params, max_norm):
        real(params, max_norm)
        for p in params:
            seen.append(torch.linalg.vector_norm(p.grad.reshape(p.shape[0], -1), dim=1).max().item())

    monkeypatch.setattr(mod, "clip_grad_norm_per_group_", spy)
    L.update(b, 0.4)
    assert len(seen) == 12 and max(seen) <= 0.5 + 1e-5


def test_policy_delay_skips_actor_and_targets_on_off_steps():
    L = _learner("matd3", R=1)
    buf = FakeBuffer(random_batch(NAV, 1, B))
    s = L.update(buf, 0.4)  # update 0: actor + targets (k % 2 == 0, as MATD3's train_step % 200)
    assert s["actor_updated"].all()
    actor = [p.detach().clone() for p in L.actor + L.actor_target + L.critic_target]
    critic = [p.detach().clone() for p in L.critic]
    s = L.update(buf, 0.4)  # update 1: critic only
    assert not s["actor_updated"].any()
    assert all(torch.equal(p, q) for p, q in zip(L.actor + L.actor_target + L.critic_target, actor))
    assert all(not torch.equal(p, q) for p, q in zip(L.critic, critic))
    assert L.update(buf, 0.4)["actor_updated"].all()


def test_soft_target_update_tau():
    L = _learner("maddpg", R=1)
    t0 = [p.clone() for p in L.actor_target + L.critic_target]
    L.update(FakeBuffer(random_batch(NAV, 1, B)), 0.4)
    for t, old, p in zip(L.actor_target + L.critic_target, t0, L.actor + L.critic):
        assert torch.allclose(t, 0.99 * old + 0.01 * p.detach(), atol=1e-7)


def test_twin_priorities_are_max_abs_td():
    L = _learner("matd3", R=1)
    buf = FakeBuffer(random_batch(NAV, 1, B))
    b = buf.batch
    state = L.gen.get_state()
    y, _ = L.td_target(b)
    q = L.critic_values(b.obs, b.act).detach()
    L.gen.set_state(state)
    L.update(buf, 0.4)
    assert torch.allclose(buf.priority_calls[-1][1], (q - y).abs().amax(0))


@pytest.mark.parametrize("name", ["macph", "macph-td3", "maddpg"])
def test_state_dict_round_trip_continues_bit_identically(name, spec):
    R = 2
    buf = FakeBuffer(random_batch(spec, R, B))
    obs = np.random.default_rng(0).standard_normal((R, spec.n_agents, spec.obs_dim)).astype(np.float32)
    L = _learner(name, spec, R)
    L.update(buf, 0.4)
    L.reset_noise()
    sd = L.state_dict()
    M = _learner(name, spec, R, seed=99)
    M.load_state_dict(sd)

    def run(X):
        out = [X.act(obs)]
        out.append(X.update(buf, 0.4)["critic_loss"])
        X.reset_noise()
        out.append(X.act(obs))
        out.append(X.update(buf, 0.4)["actor_loss"])
        return out, [p.detach().clone() for p in _params(X)]

    (o1, p1), (o2, p2) = run(L), run(M)
    for a, b in zip(o1, o2):
        assert np.array_equal(np.asarray(a), np.asarray(b))
    assert all(torch.equal(a, b) for a, b in zip(p1, p2))
    # the checkpoint is a copy: continuing L did not change it
    assert not torch.equal(sd["actor"][0], L.actor[0].detach())


def test_load_state_dict_rejects_other_shapes():
    sd = _learner("maddpg", R=2).state_dict()
    with pytest.raises(ValueError, match="checkpoint is for"):
        _learner("maddpg", R=3).load_state_dict(sd)


def test_real_buffers():
    from macph.buffers.replay import make_buffer

    for name in ("maddpg", "macph"):
        cfg = make_preset(name, batch_size=32, replay={"capacity": 200, "recent": 8})
        L = Learner(cfg, COMM, 2, 0)
        buf = make_buffer(cfg.replay, 2, COMM.n_agents, COMM.obs_dim, COMM.act_dim, 0)
        rng = np.random.default_rng(0)
        o = rng.standard_normal((2, 2, 21)).astype(np.float32)
        for _ in range(64):
            a = L.act(o)
            o2 = rng.standard_normal((2, 2, 21)).astype(np.float32)
            buf.add(o, a, rng.standard_normal((2, 2)).astype(np.float32), o2, np.zeros((2, 2), np.float32))
            o = o2
        s = L.update(buf, 0.4)
        assert s["finite"].all()


@pytest.mark.parametrize("name, loss", [("maddpg", "mse"), ("mah", "huber"), ("matd3", "mse"), ("macph-td3", "huber")])
def test_critic_loss_switch_and_is_weights_in_the_update(name, loss):
    """Q ≡ 0 and Q' ≡ 0 by hand ⇒ δ = −r: the reported loss is mean(w·L(−r)) with the preset's L."""
    L = _learner(name, R=2)
    with torch.no_grad():
        L.critic[-2].zero_()
        L.critic[-1].zero_()
    _set_constant_target_critics(L, (0.0,) * L.C)
    rew = torch.linspace(-3, 3, B).expand(2, 3, B).contiguous()
    w = torch.linspace(0.1, 1.0, B).expand(2, 3, B).contiguous()
    buf = FakeBuffer(random_batch(NAV, 2, B, weights=w)).replace(rew=rew)
    s = L.update(buf, 0.4)
    per = (
        rew**2
        if loss == "mse"
        else torch.nn.functional.huber_loss(rew, torch.zeros_like(rew), reduction="none", delta=1.0)
    )
    assert torch.allclose(s["critic_loss"], (w * per).mean(-1), atol=1e-6)
    assert torch.allclose(buf.priority_calls[-1][1], rew.abs())


def test_apsn_sigma_adapts_once_per_update():
    L = _learner("map", R=2)
    s = L.update(FakeBuffer(random_batch(NAV, 2, B)), 0.4)
    up, down = 0.2 * 1.01, 0.2 / 1.01
    assert torch.all(torch.isclose(s["sigma"], torch.tensor(up)) | torch.isclose(s["sigma"], torch.tensor(down)))
    assert torch.equal(s["sigma"], L.exploration.sigma)
    grew = s["apsn_distance"] <= 0.1
    assert torch.equal(torch.isclose(s["sigma"], torch.tensor(up)), grew)
