"""The batched learner against a plain, loop-based reference of the original code.

The reference (``_reference_update``) re-implements one MADDPG/DDPG/MATD3 update the way the original
TF1 code reads, one (critic, run, agent) network at a time, with explicit concatenated critic inputs
``[o_0..o_{N-1}, a_0..a_{N-1}]``, ``softmax(logits − log(−log u))`` Gumbel samples of the *target*
actors at the next observations, TF's per-variable ``clip_by_norm(0.5)``, a separate Adam per
tensor, τ = 0.01 soft updates. It replays the learner's random draws by restoring its generator, so
the two must agree to float rounding. Two of these began as demonstrations of defects, since fixed; they now guard against their return.
"""

from __future__ import annotations

import math

import numpy as np
import pytest
import torch
import torch.nn.functional as F

from macph.learner import Learner, make_preset
from macph.learner.losses import gumbel_softmax, head_softmax

from .conftest import COMM, NAV, FakeBuffer, random_batch

B = 12


def _learner(name, spec=NAV, R=2, seed=0, **kw):
    kw.setdefault("replay", {"recent": 4})
    return Learner(make_preset(name, batch_size=B, **kw), spec, R, seed)


# ---------------------------------------------------------------------------------------------
# reference implementation (one network at a time)


def _mlp(ps, x):
    n = len(ps) // 2
    h = x
    for l in range(n):
        h = h @ ps[2 * l] + ps[2 * l + 1][0]
        if l < n - 1:
            h = torch.relu(h)
    return h


def _gumbel_ref(logits, u, heads):
    out, off = [], 0
    for h in heads:
        lg, uu = logits[..., off : off + h], u[..., off : off + h]
        out.append(torch.softmax(lg - torch.log(-torch.log(uu)), dim=-1))
        off += h
    return torch.cat(out, dim=-1)


def _tf_clip_(tensors, clip):
    for t in tensors:
        n = t.grad.norm()
        t.grad.mul_(clip / torch.maximum(n, torch.tensor(clip)))


def _split(params, G):
    """[[tensor of group g for each layer] for g in range(G)] as fresh leaf tensors."""
    return [[p.detach()[g].clone().requires_grad_(True) for p in params] for g in range(G)]


class _Reference:
    """The original update, one network at a time, with its own parameters and Adams (copied from L)."""

    def __init__(self, L):
        self.L, self.cfg, self.spec = L, L.cfg, L.spec
        G, C = L.R * L.N, L.C
        self.actor = _split(L.actor, G)
        self.critic = _split(L.critic, C * G)
        self.actor_t = [[p.detach()[g].clone() for p in L.actor_target] for g in range(G)]
        self.critic_t = [[p.detach()[g].clone() for p in L.critic_target] for g in range(C * G)]
        adam = dict(lr=self.cfg.lr, betas=(0.9, 0.999), eps=1e-8)
        self.a_opt = torch.optim.Adam([t for net in self.actor for t in net], **adam)
        self.c_opt = torch.optim.Adam([t for net in self.critic for t in net], **adam)
        self.n_updates = 0

    def update(self, batch, gen_state):
        cfg, spec, L = self.cfg, self.spec, self.L
        R, N, C = L.R, L.N, L.C
        od, ad, heads = spec.obs_dim, spec.act_dim, spec.act_heads
        local = cfg.critic == "local"
        G = R * N
        actor, critic, actor_t, critic_t = self.actor, self.critic, self.actor_t, self.critic_t
        gen = torch.Generator()
        gen.set_state(gen_state)
        Bsz = batch.rew.shape[-1]
        # --- draws in the learner's order
        rows = Bsz if local else N * Bsz
        u_t = torch.rand((G, rows, ad), generator=gen)
        n_t = torch.randn((G, rows, ad), generator=gen) if cfg.target_noise > 0 else None
        do_actor = self.n_updates % cfg.policy_delay == 0
        u_a = torch.rand((G, Bsz, ad), generator=gen) if do_actor else None

        def critic_in(i, obs, acts):
            # obs [B, N, od], acts [B, N, ad] of learning agent i's batch
            if local:
                return torch.cat([obs[:, i], acts[:, i]], dim=-1)
            return torch.cat([obs.reshape(Bsz, N * od), acts.reshape(Bsz, N * ad)], dim=-1)

        # --- critic
        losses = []
        tds = torch.zeros(C, R, N, Bsz)
        for r in range(R):
            for i in range(N):
                nxt = batch.next_obs[r, i]  # [B, N, od]
                a_next = torch.zeros(Bsz, N, ad)
                with torch.no_grad():
                    for j in range(N):
                        if local and j != i:
                            continue
                        lg = _mlp(actor_t[r * N + j], nxt[:, j])
                        if local:
                            u = u_t[r * N + i]
                            nz = None if n_t is None else n_t[r * N + i]
                        else:
                            u = u_t[r * N + j, i * Bsz : (i + 1) * Bsz]
                            nz = None if n_t is None else n_t[r * N + j, i * Bsz : (i + 1) * Bsz]
                        a = _gumbel_ref(lg, u, heads)
                        if nz is not None:
                            a = a + (nz * cfg.target_noise).clamp(-cfg.target_noise_clip, cfg.target_noise_clip)
                        a_next[:, j] = a
                    qn = torch.stack(
                        [_mlp(critic_t[c * G + r * N + i], critic_in(i, nxt, a_next))[:, 0] for c in range(C)]
                    )
                    y = batch.rew[r, i] + cfg.gamma * (1 - batch.done[r, i]) * qn.min(dim=0).values
                for c in range(C):
                    q = _mlp(critic[c * G + r * N + i], critic_in(i, batch.obs[r, i], batch.act[r, i]))[:, 0]
                    td = q - y
                    tds[c, r, i] = td.detach()
                    if cfg.critic_loss == "mse":
                        per = td**2
                    else:
                        per = F.huber_loss(td, torch.zeros_like(td), reduction="none", delta=cfg.huber_delta)
                    losses.append((batch.weights[r, i] * per).mean())
        self.c_opt.zero_grad()
        torch.stack(losses).sum().backward()
        for net in critic:
            _tf_clip_(net, cfg.grad_clip)
        self.c_opt.step()

        # --- actor, then all targets
        if do_actor:
            la = []
            for r in range(R):
                for i in range(N):
                    obs = batch.obs[r, i]
                    logits = _mlp(actor[r * N + i], obs[:, i])
                    a_new = _gumbel_ref(logits, u_a[r * N + i], heads)
                    acts = batch.act[r, i]
                    acts = torch.cat([acts[:, :i], a_new[:, None], acts[:, i + 1 :]], dim=1)
                    crit1 = [t.detach() for t in critic[r * N + i]]
                    q = _mlp(crit1, critic_in(i, obs, acts))[:, 0]
                    la.append(-q.mean() + cfg.actor_reg * (logits**2).mean())
            self.a_opt.zero_grad()
            torch.stack(la).sum().backward()
            for net in actor:
                _tf_clip_(net, cfg.grad_clip)
            self.a_opt.step()
            with torch.no_grad():
                for tgt, src in ((actor_t, actor), (critic_t, critic)):
                    for tn, sn in zip(tgt, src):
                        for t, s_ in zip(tn, sn):
                            t.mul_(1 - cfg.tau).add_(cfg.tau * s_.detach())
        self.n_updates += 1
        return tds

    def stacked(self, key):
        nets = {
            "actor": self.actor,
            "critic": self.critic,
            "actor_target": self.actor_t,
            "critic_target": self.critic_t,
        }[key]
        return [torch.stack([net[k].detach() for net in nets]) for k in range(len(nets[0]))]


@pytest.mark.parametrize("name", ["maddpg", "mah", "ddpg", "matd3", "mac"])
@pytest.mark.parametrize("spec", [NAV, COMM], ids=["navigation", "communication"])
def test_update_matches_loop_reference_of_the_original(name, spec, Bsz=B, R=2, updates=3):
    L = Learner(make_preset(name, batch_size=Bsz, replay={"recent": 4}), spec, R, 3)
    g = torch.Generator().manual_seed(5)
    w = torch.rand(R, spec.n_agents, Bsz, generator=g) * 0.9 + 0.1
    buf = FakeBuffer(random_batch(spec, R, Bsz, seed=7, weights=w))
    ref = _Reference(L)
    # Three updates: Adam's later steps and, for MATD3, the policy-delay off-step and the next on-step.
    for _ in range(updates):
        td = ref.update(buf.batch, L.gen.get_state())
        L.update(buf, 0.4)
        for key in ("actor", "critic", "actor_target", "critic_target"):
            for k, (p, q) in enumerate(zip(getattr(L, key), ref.stacked(key))):
                # A real difference moves many weights by ~lr (0.01). Float rounding only matters where a
                # gradient is ~1e-8 (Adam's ε regime amplifies its relative error): a handful of elements.
                d = (p.detach() - q).abs()
                assert d.max() < 1e-3 and (d > 1e-5).float().mean() < 1e-3, (key, k, d.max(), (d > 1e-5).sum())
        assert torch.allclose(buf.priority_calls[-1][1], td.abs().amax(0), atol=1e-4)


@pytest.mark.parametrize("name", ["maddpg", "matd3"])
def test_update_matches_loop_reference_at_production_batch_size(name):
    """B = 1000 takes the large-input code paths (bmm + in-place bias, hand-written softmax).

    One update only: with 1000 rows, the first update's float-rounding differences (~1e-6) flip a
    few ReLU kinks, and Adam's normalisation turns that into visible (chaotic, not systematic)
    differences of small-gradient weights from the second update on."""
    test_update_matches_loop_reference_of_the_original(name, COMM, Bsz=1000, R=1, updates=1)


# ---------------------------------------------------------------------------------------------
# hand-computed pieces


def test_gumbel_softmax_per_head_hand_value():
    logits = torch.tensor([[[0.0, 1.0, 2.0, 0.5, -1.0, 0.0, 0.0, 0.0, 0.0, 0.0, 0.0, 0.0, 0.0, 0.0, 3.0]]])
    u = torch.full_like(logits, math.exp(-1.0))  # −log(−log u) = 0: the sample is the plain softmax
    u[0, 0, 1] = math.exp(-math.exp(-2.0))  # adds +2 to logit 1 of head 1
    a = gumbel_softmax(logits, (5, 10), u)
    l1 = torch.tensor([0.0, 3.0, 2.0, 0.5, -1.0])
    assert torch.allclose(a[0, 0, :5], torch.softmax(l1, 0), atol=1e-6)
    assert torch.allclose(a[0, 0, 5:], torch.softmax(logits[0, 0, 5:], 0), atol=1e-6)
    assert torch.allclose(a[..., :5].sum(-1), torch.ones(1, 1)) and torch.allclose(a[..., 5:].sum(-1), torch.ones(1, 1))


def test_gumbel_softmax_u_zero_gives_zero_weight_not_nan_both_paths():
    for rows in (1, 2000):  # small (torch.softmax) and large (hand-written) paths
        logits = torch.zeros(1, rows, 5, requires_grad=True)
        u = torch.full((1, rows, 5), 0.5)
        u[..., 2] = 0.0
        a = gumbel_softmax(logits, (5,), u)
        assert torch.isfinite(a).all() and torch.all(a[..., 2] == 0)
        assert torch.allclose(a[..., [0, 1, 3, 4]], torch.full((1, rows, 4), 0.25))
        a[..., 0].sum().backward()
        assert torch.isfinite(logits.grad).all()


def test_actor_loss_hand_value_with_constant_critic_is_only_the_regulariser():
    """Q ≡ 5 and Q' ≡ 2 (zero output weights) and r = 5 − 0.95·2: δ = 0, so the critic step changes
    nothing, and the actor loss is −5 + 1e-3·mean(logits²) over B and all 15 logits of both heads."""
    L = _learner("maddpg", COMM, R=1)
    with torch.no_grad():
        L.critic[-2].zero_()
        L.critic[-1].fill_(5.0)
        L.critic_target[-2].zero_()
        L.critic_target[-1].fill_(2.0)
    b = random_batch(COMM, 1, B, seed=1)
    b = FakeBuffer(b).replace(rew=torch.full((1, 2, B), 5.0 - 0.95 * 2.0)).batch
    own = torch.stack([b.obs[0, i, :, i] for i in range(2)])  # [N, B, od]
    logits = torch.stack([_mlp([p.detach()[i] for p in L.actor], own[i]) for i in range(2)])
    s = L.update(FakeBuffer(b), 0.4)
    assert torch.allclose(s["critic_loss"], torch.zeros(1, 2), atol=1e-10)
    expected = -5.0 + 1e-3 * (logits**2).mean(dim=(1, 2))
    assert torch.allclose(s["actor_loss"][0], expected, atol=1e-6)


def test_apsn_sigma_moves_up_when_distance_below_desired_and_down_above():
    L = _learner("map", NAV, R=1)
    ex = L.exploration
    obs = torch.randn(3, B, NAV.obs_dim)
    with torch.no_grad():
        ex.sigma[:] = torch.tensor([[1e-6, 0.2, 50.0]])
    d = ex.distance(L.actor, obs)
    assert d[0, 0] < 0.1 < d[0, 2]
    ex.sigma[:] = torch.tensor([[1e-6, 0.2, 50.0]])
    ex.adapt(L.actor, obs)
    assert torch.isclose(ex.sigma[0, 0], torch.tensor(1e-6 * 1.01))
    assert torch.isclose(ex.sigma[0, 2], torch.tensor(50.0 / 1.01))


def test_apsn_distance_is_rms_of_per_head_softmax_difference():
    L = _learner("macph", COMM, R=1)
    ex = L.exploration
    obs = torch.randn(2, B, COMM.obs_dim)
    state = L.gen.get_state()
    d = ex.distance(L.actor, obs)
    L.gen.set_state(state)
    fresh = []
    for p in L.actor:
        n = torch.randn(p.shape, generator=L.gen)
        fresh.append(p.detach() + n * ex.sigma.reshape(-1, 1, 1))
    for i in range(2):
        clean = head_softmax(_mlp([p.detach()[i] for p in L.actor], obs[i]), (5, 10))
        pert = head_softmax(_mlp([p[i] for p in fresh], obs[i]), (5, 10))
        assert torch.isclose(d[0, i], ((clean - pert) ** 2).mean().sqrt(), atol=1e-6)


def test_apsn_acting_is_deterministic_softmax_of_perturbed_actor_within_episode():
    L = _learner("macph", COMM, R=2, apsn={"sample": False})  # the first reading
    obs = np.random.default_rng(0).standard_normal((2, 2, COMM.obs_dim)).astype(np.float32)
    L.reset_noise()
    a1, a2 = L.act(obs), L.act(obs)
    assert np.array_equal(a1, a2)
    pert = L.exploration.perturbed
    x = torch.from_numpy(obs).reshape(4, 1, -1)
    exp = torch.stack([head_softmax(_mlp([p[g] for p in pert], x[g]), (5, 10)) for g in range(4)]).reshape(2, 2, -1)
    assert np.allclose(a1, exp.numpy(), atol=1e-6)
    L.reset_noise()
    assert not np.array_equal(L.act(obs), a1)


def test_targets_are_not_copies_of_online_networks_at_init():
    L = _learner("matd3", NAV, R=2)
    for p, t in zip(L.actor + L.critic, L.actor_target + L.critic_target):
        if p.dim() == 3 and p.shape[1] > 1:  # weights (biases start at zero in both)
            assert not torch.equal(p.detach(), t)


def test_run_init_does_not_depend_on_number_of_runs():
    a, b = _learner("maddpg", NAV, R=1, seed=4), _learner("maddpg", NAV, R=3, seed=4)
    for p, q in zip(a.actor + a.critic_target, b.actor + b.critic_target):
        assert torch.equal(p.detach()[:3], q.detach()[:3])


# ---------------------------------------------------------------------------------------------
# defects


@pytest.mark.parametrize("name", ["mac", "macph", "macph-td3"])
def test_one_diverged_run_does_not_stop_the_others_with_prioritised_buffers(name):
    """A run whose parameters went non-finite must be flagged (``finite`` False) while the other runs
    go on (the loop's failed-run design, and ``test_non_finite_run_is_flagged_and_does_not_spread``
    with a FakeBuffer). With the real composite buffer its NaN |δ| reaches ``update_priorities``,
    which raises ``ValueError('td_abs must be finite')``, so the whole R-run training stops."""
    from macph.buffers import make_buffer

    R = 3
    cfg = make_preset(name, batch_size=B, replay={"capacity": 100, "recent": 4})
    L = Learner(cfg, NAV, R, 0)
    buf = make_buffer(cfg.replay, R, 3, NAV.obs_dim, NAV.act_dim, 0)
    rng = np.random.default_rng(0)
    o = rng.standard_normal((R, 3, NAV.obs_dim)).astype(np.float32)
    for _ in range(40):
        o2 = rng.standard_normal((R, 3, NAV.obs_dim)).astype(np.float32)
        buf.add(o, L.act(o), rng.standard_normal((R, 3)).astype(np.float32), o2, np.zeros((R, 3), np.float32))
        o = o2
    with torch.no_grad():  # run 1 diverged in an earlier update
        for p in L.critic:
            p.view(L.C, R, -1)[:, 1] = float("nan")
    s = L.update(buf, 0.4)  # raises today
    assert s["finite"].tolist() == [True, False, True]
    s = L.update(buf, 0.4)
    assert s["finite"].tolist() == [True, False, True]


# ---------------------------------------------------------------------------------------------
# the training loop feeds the learner what the original does


def test_loop_stores_aligned_transitions_with_zero_done_and_soft_actions(tmp_path):
    """obs/next_obs chain within an episode and break at its end (the last next_obs is the final
    state, not the reset); done ≡ 0 (time limits are ignored, as the original); the stored actions
    are the per-head soft vectors that were acted with; the stored reward is the shared team reward
    and sums to the logged episode return; the message in o'_i is the partner's soft 'say'."""
    from macph.training.config import build_config
    from macph.training.loop import Trainer

    over = {
        "episodes": 4,
        "runs": 2,
        "learner.batch_size": 32,
        "learning_starts": 40,
        "update_every": 10,
        "tensorboard": False,
        "learner.replay.capacity": 1000,
        "learner.replay.recent": 8,
        "eval_every": 2,
        "checkpoint_every": 4,
    }
    t = Trainer(build_config("macph", "communication", overrides=over), tmp_path / "run", progress=False)
    t.train()
    assert t.state.updates == 7  # steps 40, 50, ..., 100
    n, N, od, ad = len(t.buffer), 2, COMM.obs_dim, COMM.act_dim
    assert n == 100
    data = t.buffer.state_dict()["data"].numpy()  # [n, R, F]
    c = np.cumsum([0, N * od, N * ad, N * od, N, N])
    obs, act, nxt, rew, done = (data[:, :, c[k] : c[k + 1]] for k in range(5))
    chained = np.all(nxt[:-1] == obs[1:], axis=(1, 2))
    assert np.flatnonzero(~chained).tolist() == [24, 49, 74]
    assert np.all(done == 0)
    a = act.reshape(n, 2, N, ad)
    assert np.allclose(a[..., :5].sum(-1), 1, atol=1e-5) and np.allclose(a[..., 5:].sum(-1), 1, atol=1e-5)
    assert np.allclose(rew[..., 0], rew[..., 1])
    np.testing.assert_allclose(rew[..., 0].reshape(4, 25, 2).sum(1).T, t.returns, rtol=1e-5)
    o2 = nxt.reshape(n, 2, N, od)
    assert np.allclose(o2[:, :, 0, -10:], a[:, :, 1, 5:], atol=1e-6)
    assert np.allclose(o2[:, :, 1, -10:], a[:, :, 0, 5:], atol=1e-6)


@pytest.mark.parametrize("name", ["macph", "macph-td3"])
def test_runs_independent_through_real_composite_buffer(name):
    """Learner + CompositeReplay: changing run 1's data leaves run 0's parameters, priorities and
    batches bit-identical (nothing leaks along the run axis, e.g. via a mean over runs)."""
    from macph.buffers import make_buffer

    R = 2
    cfg = make_preset(name, batch_size=B, replay={"capacity": 100, "recent": 4})
    out = []
    for bump in (0.0, 3.0):
        L = Learner(cfg, NAV, R, 0)
        buf = make_buffer(cfg.replay, R, 3, NAV.obs_dim, NAV.act_dim, 0)
        rng = np.random.default_rng(0)
        o = rng.standard_normal((R, 3, NAV.obs_dim)).astype(np.float32)
        for step in range(60):
            o2 = rng.standard_normal((R, 3, NAV.obs_dim)).astype(np.float32)
            r = rng.standard_normal((R, 3)).astype(np.float32)
            r[1] += bump
            L.reset_noise() if step % 25 == 0 else None
            buf.add(o, L.act(o), r, o2, np.zeros((R, 3), np.float32))
            o = o2
            if step >= 20 and step % 10 == 0:
                L.update(buf, 0.5)
        buf.flush()
        out.append((L, buf.tree.leaves(100).reshape(R, 3, 100)))
    (L1, t1), (L2, t2) = out
    assert np.array_equal(t1[0], t2[0]) and not np.array_equal(t1[1], t2[1])
    for p, q in zip(L1.actor + L1.critic + L1.critic_target, L2.actor + L2.critic + L2.critic_target):
        C = p.shape[0] // (R * 3)
        assert torch.equal(p.detach().view(C, R, -1)[:, 0], q.detach().view(C, R, -1)[:, 0])
    assert torch.equal(L1.exploration.sigma[0], L2.exploration.sigma[0])
