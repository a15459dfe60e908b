"""Padded action slots (``EnvSpec.act_mask``) carry probability exactly 0 and are never trained.

Agent 0 has 2 real actions of 4, agent 1 all 4 (a third-party env's agents with different action
sizes, padded to the largest). The learner gives padded slots zero output weights and a -1e4 bias:
softmax and Gumbel-softmax give them exactly 0, their gradient is exactly 0, so Adam never moves them,
and the actor regulariser and MATD3's target noise leave them alone.
"""

from __future__ import annotations

import numpy as np
import pytest
import torch

from macph.buffers.replay import make_buffer
from macph.learner import Learner, make_preset
from macph.learner.learner import PAD_LOGIT
from macph.spec import EnvSpec

MASK = ((True, True, False, False), (True, True, True, True))
SPEC = EnvSpec(n_agents=2, obs_dim=5, act_heads=(4,), act_mask=MASK)
PAD = ~torch.tensor(MASK)  # [N, ad]


def _output_layer(params: list[torch.Tensor], R: int) -> tuple[torch.Tensor, torch.Tensor]:
    """The actor's output weight ``[R, N, hidden, ad]`` and bias ``[R, N, ad]``."""
    W, b = params[-2].detach(), params[-1].detach()
    return W.reshape(R, 2, *W.shape[1:]), b.reshape(R, 2, -1)


def _train(name: str, updates: int = 12, R: int = 2) -> tuple[Learner, np.ndarray]:
    cfg = make_preset(name, batch_size=32, hidden=16, replay={"capacity": 512, "recent": 8})
    learner = Learner(cfg, SPEC, R, seed=0)
    buf = make_buffer(cfg.replay, R, 2, SPEC.obs_dim, SPEC.act_dim, seed=0)
    rng = np.random.default_rng(0)
    acted = []
    while learner.n_updates < updates:
        learner.reset_noise()
        for _ in range(8):
            obs = rng.standard_normal((R, 2, SPEC.obs_dim)).astype(np.float32)
            act = learner.act(obs)
            acted.append(act)
            rew = (act[..., 1] + act[..., 3]).astype(np.float32)  # something to learn
            done = (rng.random((R, 2)) < 0.2).astype(np.float32)
            buf.add(obs, act, rew, rng.standard_normal(obs.shape).astype(np.float32), done)
        if len(buf) >= 32:
            stats = learner.update(buf, 0.4)
            assert bool(stats["finite"].all())
    return learner, np.stack(acted)


@pytest.mark.parametrize("name", ["maddpg", "matd3", "macph", "ddpg"])
def test_padded_slots_stay_at_zero_probability_through_training(name: str) -> None:
    learner, acted = _train(name)
    R = learner.R
    for params in (learner.actor, learner.actor_target):
        W, b = _output_layer(params, R)
        pad = PAD.reshape(1, 2, 1, 4).expand_as(W)
        assert (W[pad] == 0).all()  # exactly: zero gradient, untouched by Adam and the soft updates
        assert (b[PAD.expand(R, 2, 4)] == PAD_LOGIT).all()
    # the real slots did learn
    W0, _ = _output_layer(Learner(learner.cfg, SPEC, R, seed=0).actor, R)
    W1, _ = _output_layer(learner.actor, R)
    assert not torch.equal(W0[:, :, :, :2], W1[:, :, :, :2])
    # every acted vector (Gumbel sample or APSN-perturbed) has exactly 0 where agent 0 has no action
    assert (acted[..., 0, 2:] == 0).all()
    np.testing.assert_allclose(acted.sum(-1), 1.0, rtol=1e-5)
    obs = np.random.default_rng(1).standard_normal((R, 16, 2, SPEC.obs_dim)).astype(np.float32)
    greedy = learner.act(obs, explore=False)
    assert (greedy[..., 0, 2:] == 0).all() and (greedy[..., 1, :] > 0).all()


def test_apsn_perturbation_keeps_padded_slots_near_zero_probability() -> None:
    learner, _ = _train("macph", updates=6)
    exp = learner.exploration
    assert hasattr(exp, "perturbed") and float(exp.sigma.max()) > 0
    # the perturbed output layer moves the padded logits by sigma-sized noise only: still ~ -1e4
    from macph.learner.networks import mlp_forward

    obs = torch.randn(learner.R * 2, 64, SPEC.obs_dim)
    logits = mlp_forward(exp.perturbed, obs).reshape(learner.R, 2, 64, 4)
    assert (logits[:, 0, :, 2:] < PAD_LOGIT / 2).all()
    p = torch.softmax(logits, dim=-1)
    assert float(p[:, 0, :, 2:].max()) < 1e-30


def test_the_actor_regulariser_counts_real_slots_only() -> None:
    cfg = make_preset("maddpg", hidden=8)
    masked = Learner(cfg, SPEC, 1, seed=0)
    logits = torch.tensor([[[1.0, 2.0, PAD_LOGIT, PAD_LOGIT]], [[1.0, 2.0, 3.0, 4.0]]])  # groups (r=0, i), one row
    np.testing.assert_allclose(masked._logit_penalty(logits).numpy(), [2.5, 7.5])  # (1 + 4) / 2, (1 + 4 + 9 + 16) / 4


def test_shared_parameters_need_the_same_padding_for_every_agent() -> None:
    cfg = make_preset("maddpg", share_params=True, hidden=8)
    with pytest.raises(ValueError, match="share_params"):
        Learner(cfg, SPEC, 1, seed=0)
    same = EnvSpec(n_agents=2, obs_dim=5, act_heads=(4,), act_mask=((True, True, True, False),) * 2)
    learner = Learner(cfg, same, 2, seed=0)
    b = learner.actor[-1].detach()  # [R, 1, ad]: one shared actor per run
    assert (b[..., 3] == PAD_LOGIT).all() and (b[..., :3] == 0).all()


def test_a_full_mask_is_no_mask() -> None:
    full = EnvSpec(n_agents=2, obs_dim=5, act_heads=(4,), act_mask=((True,) * 4,) * 2)
    plain = EnvSpec(n_agents=2, obs_dim=5, act_heads=(4,))
    cfg = make_preset("maddpg", hidden=8)
    a, b = Learner(cfg, full, 2, seed=3), Learner(cfg, plain, 2, seed=3)
    for p, q in zip(a.actor + a.actor_target, b.actor + b.actor_target):
        assert torch.equal(p, q)


def test_the_mask_must_fit_the_spec() -> None:
    with pytest.raises(ValueError, match="act_mask"):
        EnvSpec(n_agents=2, obs_dim=5, act_heads=(4,), act_mask=((True, True),) * 2)
    with pytest.raises(ValueError, match="at least one"):
        EnvSpec(n_agents=1, obs_dim=5, act_heads=(2,), act_mask=((False, False),))
