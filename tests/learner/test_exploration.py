"""APSN: adaptation direction, fixed perturbation within an episode, learning networks untouched."""

from __future__ import annotations

import numpy as np
import pytest
import torch

from macph.learner import Learner, make_preset
from macph.learner.networks import mlp_forward

from .conftest import NAV, FakeBuffer, random_batch


def _obs(spec, R, seed=0, E=()):
    return np.random.default_rng(seed).standard_normal((R, *E, spec.n_agents, spec.obs_dim)).astype(np.float32)


def test_sigma_grows_below_and_shrinks_above_desired(spec):
    R = 2
    # sigma_des huge ⇒ d <= σ_des always ⇒ σ·α; tiny ⇒ σ/α
    for sigma_des, factor in ((10.0, 1.01), (1e-9, 1 / 1.01)):
        L = Learner(make_preset("map", apsn={"sigma_des": sigma_des}), spec, R, 0)
        obs = torch.randn(R * spec.n_agents, 16, spec.obs_dim)
        out = L.exploration.adapt(L.actor, obs)
        assert torch.allclose(out["sigma"], torch.full((R, spec.n_agents), 0.2 * factor))
        out = L.exploration.adapt(L.actor, obs)
        assert torch.allclose(out["sigma"], torch.full((R, spec.n_agents), 0.2 * factor**2))


def test_sigma_adapts_per_run_agent_on_measured_distance():
    L = Learner(make_preset("map"), NAV, 1, 0)
    obs = torch.randn(3, 64, NAV.obs_dim)
    d = L.exploration.distance(L.actor, obs)
    assert d.shape == (1, 3) and (d > 0).all()
    # put σ_des between the agents' distances: agents below grow, above shrink
    mid = d.median().item()
    L.exploration.cfg = type(L.exploration.cfg)(sigma0=0.2, sigma_des=mid, alpha=1.01)
    state = L.gen.get_state()
    d2 = L.exploration.distance(L.actor, obs)
    L.gen.set_state(state)
    sig = L.exploration.adapt(L.actor, obs)["sigma"]
    expected = torch.where(d2 <= mid, torch.tensor(0.2 * 1.01), torch.tensor(0.2 / 1.01))
    assert torch.allclose(sig, expected)


def test_distance_is_rms_of_probability_difference():
    L = Learner(make_preset("map"), NAV, 1, 0)
    obs = torch.randn(3, 8, NAV.obs_dim)
    state = L.gen.get_state()
    d = L.exploration.distance(L.actor, obs)
    L.gen.set_state(state)  # regenerate the same fresh perturbation by hand
    sig = L.exploration.sigma.reshape(-1, 1, 1)
    pert = [torch.randn(p.shape, generator=L.gen) * sig + p.detach() for p in L.actor]
    from macph.learner.networks import mlp_forward

    clean = torch.softmax(mlp_forward([p.detach() for p in L.actor], obs), -1)
    noisy = torch.softmax(mlp_forward(pert, obs), -1)
    assert torch.allclose(d, ((clean - noisy) ** 2).mean(dim=(1, 2)).sqrt().reshape(1, 3))


def test_perturbation_fixed_within_episode_and_resampled_on_reset(spec):
    L = Learner(make_preset("map", apsn={"sample": False}), spec, 2, 0)  # the deterministic reading
    obs = _obs(spec, 2, E=(3,))
    a1, a2 = L.act(obs), L.act(obs)
    assert np.array_equal(a1, a2)  # deterministic, same perturbation
    L.reset_noise()
    a3 = L.act(obs)
    assert not np.allclose(a1, a3)
    assert np.array_equal(a3, L.act(obs))
    greedy = L.act(obs, explore=False)
    assert not np.allclose(greedy, a3)
    # per-head probabilities
    for part in np.split(a3, np.cumsum(spec.act_heads)[:-1], axis=-1):
        assert np.allclose(part.sum(-1), 1.0, atol=1e-5)


def test_perturbation_never_touches_learning_networks(spec):
    L = Learner(make_preset("map", batch_size=16), spec, 2, 0)
    snap = [p.detach().clone() for p in L.actor + L.critic + L.actor_target + L.critic_target]
    L.reset_noise()
    L.act(_obs(spec, 2))
    L.exploration.adapt(L.actor, torch.randn(2 * spec.n_agents, 16, spec.obs_dim))
    for p, s in zip(L.actor + L.critic + L.actor_target + L.critic_target, snap):
        assert torch.equal(p, s)
    # the behaviour actor really is perturbed, by about σ on every tensor
    for pert, p in zip(L.exploration.perturbed, L.actor):
        assert 0.15 < (pert - p.detach()).std().item() < 0.25


def test_behaviour_actor_is_a_snapshot_within_the_episode():
    """An update mid-episode changes the actor but not the behaviour actor (baselines' perturbed copy)."""
    L = Learner(make_preset("map", batch_size=16, apsn={"sample": False}), NAV, 1, 0)
    obs = _obs(NAV, 1)
    before = L.act(obs)
    L.update(FakeBuffer(random_batch(NAV, 1, 16)), 0.4)
    assert np.array_equal(before, L.act(obs))
    assert not np.array_equal(L.act(obs, explore=False), before)


def test_gumbel_exploration_samples_and_greedy_is_softmax(spec):
    L = Learner(make_preset("maddpg"), spec, 2, 0)
    obs = _obs(spec, 2, E=(4,))
    a1, a2 = L.act(obs), L.act(obs)
    assert a1.shape == (2, 4, spec.n_agents, spec.act_dim) and a1.dtype == np.float32
    assert not np.allclose(a1, a2)
    g1, g2 = L.act(obs, explore=False), L.act(obs, explore=False)
    assert np.array_equal(g1, g2)
    for part in np.split(a1, np.cumsum(spec.act_heads)[:-1], axis=-1):
        assert np.allclose(part.sum(-1), 1.0, atol=1e-5)


def test_act_shape_checks():
    L = Learner(make_preset("maddpg"), NAV, 2, 0)
    assert L.act(_obs(NAV, 2)).shape == (2, 3, 5)
    with pytest.raises(ValueError, match="does not match"):
        L.act(_obs(NAV, 3))


def test_act_accepts_read_only_and_float64_obs_and_returns_fresh_arrays():
    L = Learner(make_preset("maddpg"), NAV, 2, 0)
    obs = _obs(NAV, 2)
    ro = obs.copy()
    ro.flags.writeable = False
    a = L.act(ro, explore=False)
    assert np.array_equal(a, L.act(obs.astype(np.float64), explore=False))
    a[:] = 0.0  # the caller may overwrite what it got (e.g. failed runs)
    assert not np.array_equal(a, L.act(obs, explore=False))
    # extra axes: several worlds per run, and two of them
    assert L.act(_obs(NAV, 2, E=(2, 3))).shape == (2, 2, 3, 3, 5)


@pytest.mark.parametrize("name", ["maddpg", "map"])
def test_act_over_worlds_matches_act_per_world(name, spec):
    L = Learner(make_preset(name, **({"apsn": {"sample": False}} if name == "map" else {})), spec, 2, 0)
    obs = _obs(spec, 2, E=(3,))
    explore = name == "map"  # APSN's softmax acting is deterministic, so it can be compared too
    batched = L.act(obs, explore=explore)
    for w in range(3):
        assert np.allclose(batched[:, w], L.act(np.ascontiguousarray(obs[:, w]), explore=explore), atol=1e-6)


def test_apsn_sample_switch_acts_stochastically_on_the_perturbed_actor():
    from macph.spec import EnvSpec

    spec = EnvSpec(n_agents=2, obs_dim=21, act_heads=(5, 10))
    obs = np.random.default_rng(0).random((3, 2, 21), dtype=np.float32)
    det = Learner(make_preset("map", hidden=8, apsn={"sample": False}), spec, num_runs=3, seed=0)
    np.testing.assert_array_equal(det.act(obs), det.act(obs))  # the first reading: deterministic
    sto = Learner(make_preset("map", hidden=8), spec, num_runs=3, seed=0)  # the design's default: sampled
    assert sto.cfg.apsn.sample
    a1, a2 = sto.act(obs), sto.act(obs)
    assert not np.array_equal(a1, a2)
    for a in (a1, a2):  # still one soft vector per head
        np.testing.assert_allclose(a[..., :5].sum(-1), 1.0, rtol=1e-5)
        np.testing.assert_allclose(a[..., 5:].sum(-1), 1.0, rtol=1e-5)


@pytest.mark.parametrize("distance", ["softmax", "logits", "sample"])
def test_apsn_distance_readings(distance):
    """d for each reading, recomputed by hand from the same fresh perturbation (and Gumbel noise)."""
    from macph.learner.losses import gumbel_softmax

    L = Learner(make_preset("map", apsn={"distance": distance}), NAV, 1, 0)
    obs = torch.randn(3, 16, NAV.obs_dim)
    state = L.gen.get_state()
    d = L.exploration.distance(L.actor, obs)
    L.gen.set_state(state)
    fresh = [torch.empty_like(p) for p in L.actor]
    L.exploration._perturb_into(L.actor, fresh)
    clean = mlp_forward([p.detach() for p in L.actor], obs)
    noisy = mlp_forward(fresh, obs)
    if distance == "softmax":
        diff = torch.softmax(clean, -1) - torch.softmax(noisy, -1)
    elif distance == "logits":
        diff = clean - noisy
    else:
        u = torch.rand(clean.shape, generator=L.gen)
        diff = gumbel_softmax(clean, (5,), u) - gumbel_softmax(noisy, (5,), u)
    torch.testing.assert_close(d, diff.square().mean(dim=(1, 2)).sqrt().reshape(1, 3))
    with pytest.raises(ValueError, match="distance"):
        make_preset("map", apsn={"distance": "kl"})


def test_layer_norm_actor_normalises_every_hidden_layer():
    """h = relu(LN(x W0 + b0)); out = LN-free linear layer: recomputed with torch.nn.functional."""
    L = Learner(make_preset("map", batch_size=16, apsn={"layer_norm": True}), NAV, 1, 0)
    obs = _obs(NAV, 1)
    x = torch.from_numpy(obs).reshape(3, 1, -1)
    W0, b0, W1, b1, W2, b2 = [p.detach() for p in L.actor]
    ln = torch.nn.functional.layer_norm
    h = torch.relu(ln(x @ W0 + b0, (64,)))
    h = torch.relu(ln(h @ W1 + b1, (64,)))
    out = torch.softmax(h @ W2 + b2, -1).reshape(1, 3, 5)
    np.testing.assert_allclose(L.act(obs, explore=False), out.numpy(), atol=1e-6)
    plain = Learner(make_preset("map"), NAV, 1, 0)
    assert not np.allclose(plain.act(obs, explore=False), out.numpy(), atol=1e-3)
    stats = L.update(FakeBuffer(random_batch(NAV, 1, 16)), 0.4)  # the update runs through LayerNorm too
    assert bool(stats["finite"].all())


def test_per_run_sigma0_and_sigma_des_are_each_runs_own(spec):
    # run 0: σ_0 0.1 and σ_des huge (d <= σ_des: σ grows); run 1: σ_0 0.3 and σ_des tiny (σ shrinks)
    L = Learner(make_preset("map", apsn={"sigma0": (0.1, 0.3), "sigma_des": (10.0, 1e-9)}), spec, 2, 0)
    N = spec.n_agents
    assert torch.equal(L.exploration.sigma, torch.tensor([[0.1] * N, [0.3] * N]))
    obs = torch.randn(2 * N, 16, spec.obs_dim)
    out = L.exploration.adapt(L.actor, obs)
    expected = torch.tensor([[0.1 * 1.01] * N, [0.3 / 1.01] * N])
    assert torch.allclose(out["sigma"], expected)


def test_per_run_sigma_must_give_one_value_per_run(spec):
    with pytest.raises(ValueError, match="3 per-run values for 2 runs"):
        Learner(make_preset("map", apsn={"sigma0": (0.1, 0.2, 0.3)}), spec, 2, 0)
    with pytest.raises(ValueError, match="one per run"):
        make_preset("map", apsn={"sigma_des": (0.1, -1.0)})


def test_apsn_distance_averages_over_real_action_slots_only():
    from macph.spec import EnvSpec

    # agent 1 has 3 real actions of 5: its distance must equal the RMS over those 3 slots
    masked = EnvSpec(n_agents=2, obs_dim=6, act_heads=(5,), act_mask=((True,) * 5, (True, True, True, False, False)))
    L = Learner(make_preset("map"), masked, 1, 0)
    obs = torch.randn(2, 32, 6)
    state = L.gen.get_state()
    d = L.exploration.distance(L.actor, obs)
    L.gen.set_state(state)
    fresh = [torch.empty_like(p) for p in L.actor]
    L.exploration._perturb_into(L.actor, fresh)
    clean = torch.softmax(mlp_forward([p.detach() for p in L.actor], obs), -1)
    noisy = torch.softmax(mlp_forward(fresh, obs), -1)
    diff = (clean - noisy).square()
    expected = torch.stack([diff[0].mean().sqrt(), diff[1, :, :3].mean().sqrt()])
    torch.testing.assert_close(d.reshape(-1), expected, rtol=1e-5, atol=1e-7)
