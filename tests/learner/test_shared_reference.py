"""One shared-parameter update of every preset against an independent per-run reference.

Covers what the simpler reference in ``test_shared.py`` does not: the local critic (DDPG), twin
critics with target smoothing (MATD3), Huber loss, APSN's distance and σ step, random IS weights and
done flags, and the TD errors handed to the buffer. The reference re-implements the MLP, the per-head
(Gumbel-)softmax and the clipping from the documented rules; it draws the learner's noise from a
copy of its generator in the learner's order (target Gumbel, target smoothing, APSN, actor Gumbel).
"""

from __future__ import annotations

import pytest
import torch

from macph.buffers.batch import Batch
from macph.learner import Learner, make_preset
from macph.spec import EnvSpec

NAV = EnvSpec(n_agents=3, obs_dim=18, act_heads=(5,))
COMM = EnvSpec(n_agents=2, obs_dim=21, act_heads=(5, 10))
B = 12


def shared_batch(spec, R, seed):
    g = torch.Generator().manual_seed(seed)
    N, od = spec.n_agents, spec.obs_dim
    act = torch.cat([torch.softmax(torch.randn(R, 1, B, N, h, generator=g), -1) for h in spec.act_heads], -1)
    e = lambda x: x.expand(R, N, *x.shape[2:])
    return Batch(
        obs=e(torch.randn(R, 1, B, N, od, generator=g)),
        act=e(act),
        rew=torch.randn(R, N, B, generator=g),
        next_obs=e(torch.randn(R, 1, B, N, od, generator=g)),
        done=(torch.rand(R, N, B, generator=g) < 0.3).float(),
        weights=e(torch.rand(R, 1, B, generator=g) + 0.1),
        indices=e(torch.randint(0, 50, (R, 1, B), generator=g)),
    )


class _Fake:
    groups = 1

    def __init__(s, b):
        s.b, s.calls = b, []

    def sample(s, bs, beta):
        return s.b

    def update_priorities(s, i, t):
        s.calls.append((i.clone(), t.clone()))


def mlp(params, x, act):
    n = len(params) // 2
    f = torch.relu if act == "relu" else torch.tanh
    for l in range(n):
        x = x @ params[2 * l] + params[2 * l + 1][0]
        if l < n - 1:
            x = f(x)
    return x


def hsoft(x, heads, scale=None):
    out, o = [], 0
    for h in heads:
        p = x[..., o : o + h]
        if scale is not None:
            p = p - torch.log(scale[..., o : o + h])
        out.append(torch.softmax(p, -1))
        o += h
    return torch.cat(out, -1)


def gumbel(logits, heads, u):
    return hsoft(logits, heads, -torch.log(u))


def clipg(grads, c):
    return [g * c / max(float(g.norm()), c) for g in grads]


def _check(name, spec, R=2, seed=3, **over):
    N, od, ad, H = spec.n_agents, spec.obs_dim, spec.act_dim, spec.act_heads
    cfg = make_preset(name, batch_size=B, share_params=True, hidden=16, replay={"recent": 4}, **over)
    L = Learner(cfg, spec, R, seed=seed)
    assert L.L == 1
    C = cfg.n_critics
    batch = shared_batch(spec, R, seed + 1)
    c0 = [p.detach().clone() for p in L.critic]
    a0 = [p.detach().clone() for p in L.actor]
    at = [p.clone() for p in L.actor_target]
    ct = [p.clone() for p in L.critic_target]
    sigma0 = L.exploration.sigma.clone() if hasattr(L.exploration, "sigma") else None
    gen = torch.Generator()
    gen.set_state(L.gen.get_state())
    u_t = torch.rand((R, B * N, ad), generator=gen)
    noise = torch.randn((R, B * N, ad), generator=gen) if cfg.target_noise > 0 else None
    pert = [torch.randn(p.shape, generator=gen) for p in a0] if sigma0 is not None else None
    u_a = torch.rand((R, B * N, ad), generator=gen)
    buf = _Fake(batch)
    stats = L.update(buf, 0.4)
    central = cfg.critic == "central"

    def close(a, b, what):
        torch.testing.assert_close(a, b, rtol=1e-4, atol=1e-6, msg=lambda m: f"{what}: {m}")

    tds = []
    for r in range(R):
        o, a, o2 = batch.obs[r, 0], batch.act[r, 0], batch.next_obs[r, 0]  # [B, N, d]
        rew, done, w = batch.rew[r].T, batch.done[r].T, batch.weights[r, 0]  # [B, N], [B]

        def Q(params, c, oo, aa):  # -> [B, N]
            p = [x[c * R + r] for x in params]
            if central:
                return mlp(p, torch.cat([oo.reshape(B, N * od), aa.reshape(B, N * ad)], -1), cfg.activation)
            return mlp(p, torch.cat([oo, aa], -1), cfg.activation)[..., 0]  # [B, N]

        with torch.no_grad():
            a2 = gumbel(mlp([x[r] for x in at], o2.reshape(B * N, od), cfg.activation), H, u_t[r])
            if noise is not None:
                a2 = a2 + (noise[r] * cfg.target_noise).clamp(-cfg.target_noise_clip, cfg.target_noise_clip)
            a2 = a2.reshape(B, N, ad)
            q2 = torch.stack([Q(ct, c, o2, a2) for c in range(C)]).amin(0)
            y = rew + cfg.gamma * (1 - done) * q2
        td_r = []
        for c in range(C):
            crit = [x[c * R + r].clone().requires_grad_(True) for x in c0]
            p = crit
            if central:
                q = mlp(p, torch.cat([o.reshape(B, N * od), a.reshape(B, N * ad)], -1), cfg.activation)
            else:
                q = mlp(p, torch.cat([o, a], -1), cfg.activation)[..., 0]
            d = q - y
            if cfg.critic_loss == "mse":
                per = d * d
            else:
                ab = d.abs()
                dl = cfg.huber_delta
                per = torch.where(ab <= dl, 0.5 * d * d, dl * (ab - 0.5 * dl))
            loss = (w[:, None] * per).mean(0).mean()
            want = clipg(torch.autograd.grad(loss, crit), cfg.grad_clip)
            for k, (gx, wx) in enumerate(zip(L.critic, want)):
                close(gx.grad[c * R + r], wx, f"{name}/{spec.n_agents}: critic c{c} r{r} tensor{k}")
            td_r.append(d.detach().abs())
        tds.append(torch.stack(td_r).amax(0).transpose(0, 1))  # [N, B]
        # actor
        act = [x[r].clone().requires_grad_(True) for x in a0]
        logits = mlp(act, o.reshape(B * N, od), cfg.activation)
        pi = gumbel(logits, H, u_a[r]).reshape(B, N, ad)
        q_pi = Q([x.detach() for x in L.critic], 0, o, pi)
        la = -q_pi.mean() + cfg.actor_reg * logits.square().mean()
        want = clipg(torch.autograd.grad(la, act), cfg.grad_clip)
        for k, (gx, wx) in enumerate(zip(L.actor, want)):
            close(gx.grad[r], wx, f"{name}: actor r{r} tensor{k}")
        close(
            stats["actor_loss"][r],
            (-q_pi.mean(0) + cfg.actor_reg * logits.square().mean()).detach(),
            f"{name}: actor_loss stat r{r}",
        )
        if sigma0 is not None:
            with torch.no_grad():
                fresh = [x[r] + sigma0[r, 0] * pn[r] for x, pn in zip(a0, pert)]
                clean = logits.detach()
                dd = (
                    (hsoft(clean, H) - hsoft(mlp(fresh, o.reshape(B * N, od), cfg.activation), H))
                    .square()
                    .mean()
                    .sqrt()
                )
                close(stats["apsn_distance"][r, 0], dd, f"{name}: apsn distance r{r}")
                al = cfg.apsn.alpha
                close(
                    stats["sigma"][r, 0],
                    sigma0[r, 0] * (al if dd <= cfg.apsn.sigma_des else 1 / al),
                    f"{name}: sigma r{r}",
                )
    idx, td = buf.calls[-1]
    close(td, torch.stack(tds), f"{name}: td handed to buffer")
    assert torch.equal(idx, batch.indices)


@pytest.mark.parametrize("spec", [NAV, COMM], ids=["navigation", "communication"])
@pytest.mark.parametrize("name", ["ddpg", "maddpg", "matd3", "mah", "map", "macph", "macph-td3"])
def test_shared_update_matches_reference(name, spec):
    _check(name, spec)
