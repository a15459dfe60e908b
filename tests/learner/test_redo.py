"""ReDo (``learner.redo``): the dormant-unit score, the recycling of a hand-made network, and the learner's checks.

The hand network has two groups (two runs), 2 inputs, 2 hidden ReLU units and 1 output. In group 0 unit 0
never fires (its incoming weights and bias are negative on positive inputs); everything else fires.
"""

from __future__ import annotations

import pytest
import torch

from macph.learner import Learner, make_preset
from macph.learner.adaptation import STREAM_REDO, dormant_fraction, dormant_units, hidden_activations, recycle_
from macph.learner.networks import derived_seed, init_mlp, layer_sizes

from .conftest import NAV, FakeBuffer, random_batch

B = 16


def _hand_network() -> list[torch.Tensor]:
    W0 = torch.tensor([[[-1.0, 1.0], [-1.0, 2.0]], [[1.0, 1.0], [0.5, 2.0]]])  # [G=2, in=2, H=2]
    b0 = torch.tensor([[[-0.5, 0.0]], [[0.0, 0.0]]])
    W1 = torch.tensor([[[3.0], [4.0]], [[5.0], [6.0]]])  # [G, H, out=1]
    b1 = torch.tensor([[[0.1]], [[0.2]]])
    return [p.clone().requires_grad_(True) for p in (W0, b0, W1, b1)]


X = torch.tensor([[[1.0, 2.0], [3.0, 1.0]], [[1.0, 2.0], [3.0, 1.0]]])  # [G, rows=2, in=2], positive inputs


def test_hidden_activations_are_the_relu_outputs():
    params = _hand_network()
    (h,) = hidden_activations(params, (X,), "relu")
    # group 0: unit 0 = relu(-x1 - x2 - 0.5) = 0; unit 1 = x1 + 2 x2 = 5, 5; group 1: x1 + 0.5 x2, x1 + 2 x2
    assert torch.equal(h, torch.tensor([[[0.0, 5.0], [0.0, 5.0]], [[2.0, 5.0], [3.5, 5.0]]]))
    # the same parts split in two give the same activations (the critic's observations | actions)
    (h2,) = hidden_activations(params, (X[..., :1], X[..., 1:]), "relu")
    assert torch.equal(h, h2)


def test_the_score_is_mean_abs_activation_over_the_layers_mean():
    params = _hand_network()
    (h,) = hidden_activations(params, (X,), "relu")
    # group 0: means (0, 5) / 2.5 = (0, 2): unit 0 dormant; group 1: (2.75, 5) / 3.875 = (0.71, 1.29)
    assert torch.equal(dormant_units(h, 0.025), torch.tensor([[True, False], [False, False]]))
    assert torch.equal(dormant_units(h, 0.75), torch.tensor([[True, False], [True, False]]))  # 0.7097 <= 0.75
    assert torch.equal(dormant_units(h, 0.70), torch.tensor([[True, False], [False, False]]))
    assert torch.equal(dormant_fraction([dormant_units(h, 0.025)]), torch.tensor([0.5, 0.0]))
    silent = torch.zeros(1, 3, 4)  # a layer that never fires: every unit scores 0
    assert bool(dormant_units(silent, 0.0).all())


def test_recycling_one_dead_unit_touches_exactly_its_weights_and_moments():
    params = _hand_network()
    opt = torch.optim.Adam(params, lr=0.1)
    loss = sum((p * torch.arange(1, p.numel() + 1).reshape(p.shape)).sum() for p in params)
    loss.backward()
    opt.step()  # nonzero moments everywhere
    before = [p.detach().clone() for p in params]
    moments = {k: [opt.state[p][k].clone() for p in params] for k in ("exp_avg", "exp_avg_sq")}
    step = [opt.state[p]["step"].clone() for p in params]
    fresh = [torch.full_like(p, 7.0) for p in params]
    (h,) = hidden_activations(params, (X,), "relu")
    dead = [dormant_units(h, 0.025)]
    recycle_(params, opt, dead, fresh)
    W0, b0, W1, b1 = (p.detach() for p in params)
    # group 0, unit 0: incoming weights fresh, bias 0, outgoing weights 0
    assert torch.equal(W0[0, :, 0], torch.tensor([7.0, 7.0])) and b0[0, 0, 0] == 0 and W1[0, 0, 0] == 0
    # group 0, unit 1 and all of group 1: unchanged; the output bias too
    assert torch.equal(W0[0, :, 1], before[0][0, :, 1]) and b0[0, 0, 1] == before[1][0, 0, 1]
    assert W1[0, 1, 0] == before[2][0, 1, 0] and torch.equal(b1, before[3])
    for p, q in zip((W0, b0, W1), before[:3]):
        assert torch.equal(p[1], q[1])
    for k in ("exp_avg", "exp_avg_sq"):
        m = [opt.state[p][k] for p in params]
        assert not m[0][0, :, 0].any() and m[1][0, 0, 0] == 0 and m[2][0, 0, 0] == 0
        assert torch.equal(m[0][0, :, 1], moments[k][0][0, :, 1]) and torch.equal(m[0][1], moments[k][0][1])
        assert m[2][0, 1, 0] == moments[k][2][0, 1, 0] and torch.equal(m[3], moments[k][3])
    assert all(torch.equal(opt.state[p]["step"], s) for p, s in zip(params, step))  # the count stays


def test_incoming_first_then_outgoing_a_weight_between_two_recycled_units_ends_at_zero():
    W0, b0 = torch.ones(1, 2, 2), torch.zeros(1, 1, 2)
    W1, b1 = torch.ones(1, 2, 2), torch.zeros(1, 1, 2)
    W2, b2 = torch.ones(1, 2, 1), torch.zeros(1, 1, 1)
    params = [W0, b0, W1, b1, W2, b2]
    opt = torch.optim.Adam(params)
    fresh = [torch.full_like(p, 7.0) for p in params]
    dead = [torch.tensor([[True, False]]), torch.tensor([[False, True]])]
    recycle_(params, opt, dead, fresh)
    # W1 column 1 (layer-1 unit 1's incoming) is fresh, except its row 0 (layer-0 unit 0's outgoing): 0
    assert torch.equal(W1[0], torch.tensor([[0.0, 0.0], [1.0, 7.0]]))
    assert torch.equal(W2[0], torch.tensor([[1.0], [0.0]]))


def _redo_learner(redo: dict, R: int = 2, name: str = "maddpg") -> Learner:
    return Learner(make_preset(name, batch_size=B, hidden=2, n_layers=1, redo=redo), NAV, R, seed=0)


def _kill_unit0(L: Learner, runs: list[int]) -> None:
    """Unit 0 of every actor and critic of the given runs never fires (bias -1000; inputs are N(0, 1)), every
    other unit always fires (bias +5), so nothing but those units is dormant."""
    with torch.no_grad():
        for net, C in ((L.actor, 1), (L.critic, L.C)):
            b = net[1].reshape(C, L.R, L.L, 1, -1)
            b.fill_(5.0)
            for r in runs:
                b[:, r, :, 0, 0] = -1000.0


def test_the_learner_recycles_at_update_f_and_reports_the_dormant_fractions():
    L = _redo_learner({"enabled": True, "every": 2})
    M = _redo_learner({})  # the same updates, no ReDo
    buf = FakeBuffer(random_batch(NAV, 2, B))
    for X in (L, M):
        _kill_unit0(X, [1])
        stats = X.update(buf)
        for opt in (X.opt_actor, X.opt_critic):  # give every moment a value the recycling must clear
            for st in opt.state.values():
                st["exp_avg"].fill_(1e-3)
                st["exp_avg_sq"].fill_(1e-6)
    assert "dormant_actor" not in stats  # no check at update 1
    sl, sm = L.update(buf), M.update(buf)
    assert torch.equal(sl["dormant_actor"], torch.tensor([[0.0] * 3, [0.5] * 3]))
    assert torch.equal(sl["dormant_critic"], torch.tensor([[0.0] * 3, [0.5] * 3]))
    assert "dormant_actor" not in sm
    gens = [torch.Generator().manual_seed(derived_seed(0, r, STREAM_REDO, 2)) for r in range(2)]
    fresh_a = init_mlp(layer_sizes(NAV.obs_dim, NAV.act_dim, 2, 1), (1, 2, 3), gens)
    for net, ref, fresh_w0 in ((L.actor, M.actor, fresh_a[0]), (L.critic, M.critic, None)):
        W0, b0, W1 = (net[i].detach().reshape(2, 3, *net[i].shape[1:]) for i in range(3))
        R0, Rb0, RW1 = (ref[i].detach().reshape(2, 3, *ref[i].shape[1:]) for i in range(3))
        # run 0 (nothing dormant) is the update's result, bit for bit; run 1's live unit 1 too
        assert torch.equal(W0[0], R0[0]) and torch.equal(b0[0], Rb0[0]) and torch.equal(W1[0], RW1[0])
        assert torch.equal(W0[1, :, :, 1], R0[1, :, :, 1]) and torch.equal(W1[1, :, 1], RW1[1, :, 1])
        # run 1's dead unit 0: fresh incoming weights, bias 0, outgoing weights 0
        assert not b0[1, :, 0, 0].any() and not W1[1, :, 0].any()
        if fresh_w0 is not None:
            assert torch.equal(W0[1, :, :, 0], fresh_w0.reshape(2, 3, *fresh_w0.shape[1:])[1, :, :, 0])
    for p in L.actor[:3]:
        m = L.opt_actor.state[p]["exp_avg"].reshape(2, 3, *p.shape[1:])
        assert m[0].ne(0).all()  # run 0's moments were kept
    m0 = L.opt_actor.state[L.actor[0]]["exp_avg"].reshape(2, 3, NAV.obs_dim, 2)
    assert not m0[1, :, :, 0].any() and m0[1, :, :, 1].ne(0).all()


def test_measuring_alone_reports_the_fractions_and_changes_nothing():
    L = _redo_learner({"measure_every": 1})
    M = _redo_learner({})
    buf = FakeBuffer(random_batch(NAV, 2, B))
    for X in (L, M):
        _kill_unit0(X, [0, 1])
    for _ in range(3):
        sl, _ = L.update(buf), M.update(buf)
        assert torch.equal(sl["dormant_actor"], torch.full((2, 3), 0.5))
    for p, q in zip(
        L.actor + L.critic + L.actor_target + L.critic_target, M.actor + M.critic + M.actor_target + M.critic_target
    ):
        assert torch.equal(p, q)
    assert torch.equal(L.gen.get_state(), M.gen.get_state())


@pytest.mark.parametrize("name, share", [("matd3", False), ("maddpg", True), ("map", False)])
def test_fractions_have_one_value_per_run_and_agent_group(name, share):
    L = Learner(make_preset(name, batch_size=B, hidden=8, share_params=share, redo={"measure_every": 1}), NAV, 2, 0)
    buf = FakeBuffer(random_batch(NAV, 2, B))
    buf.groups = L.L  # type: ignore[attr-defined]
    stats = L.update(buf)
    shape = (2, 1 if share else 3)
    assert stats["dormant_actor"].shape == shape and stats["dormant_critic"].shape == shape
    assert ((stats["dormant_critic"] >= 0) & (stats["dormant_critic"] <= 1)).all()
