"""Tanh action heads (docs/readings.md, "Continuous actions"): every point of the box is reachable, the exploration
noise has the configured σ and decays as configured, MATD3's target smoothing is clipped as TD3/MATD3 specify, APSN's
distance is measured on tanh(z), the critic sees the env's actions, and every preset trains with them, eager and
compiled."""

from __future__ import annotations

import functools
import math

import numpy as np
import pytest
import torch

from macph.buffers import make_buffer
from macph.learner import PRESETS, Learner, make_preset
from macph.learner.actions import ActionLayout, action_layout, head_kinds, smooth_target
from macph.learner.config import ActionNoiseConfig
from macph.learner.exploration import ParamNoiseExploration
from macph.spec import EnvSpec

from .conftest import COMM, NAV

# two Box agents with different bounds, one of them padded (a third-party env's spec)
BOX = EnvSpec(
    n_agents=2,
    obs_dim=4,
    act_heads=(3,),
    act_mask=((True, True, True), (True, True, False)),
    act_spaces=("box", "box"),
    act_low=((-1.0, -1.0, -2.0), (0.0, -3.0, 0.0)),
    act_high=((1.0, 1.0, 4.0), (1.0, 5.0, 0.0)),
)
MIXED = EnvSpec(  # a Discrete agent beside a Box agent
    n_agents=2,
    obs_dim=4,
    act_heads=(3,),
    act_spaces=("discrete", "box"),
    act_low=((0.0, 0.0, 0.0), (-1.0, -1.0, -1.0)),
    act_high=((0.0, 0.0, 0.0), (1.0, 1.0, 1.0)),
)


def _learner(spec: EnvSpec, preset: str = "maddpg", R: int = 2, **over) -> Learner:
    return Learner(make_preset(preset, batch_size=8, hidden=8, **over), spec, R, seed=0)


def _set_output(L: Learner, z: torch.Tensor) -> None:
    """Make every actor output the constant ``z [ad]`` (output weights 0, bias z; padded slots stay padded)."""
    with torch.no_grad():
        L.actor[-2].zero_()
        L.actor[-1].copy_(z.reshape(1, 1, -1).expand_as(L.actor[-1]))
        L._pad_(L.actor)


def test_head_kinds_follow_the_spaces_and_refuse_tanh_for_discrete_agents() -> None:
    assert head_kinds("auto", BOX) == (("tanh",) * 3,) * 2
    assert head_kinds("auto", MIXED) == (("softmax",) * 3, ("tanh",) * 3)
    assert head_kinds("auto", NAV) == (("softmax",) * 5,) * 3  # the built-in worlds: the paper's soft actions
    assert head_kinds(("tanh", "softmax"), COMM)[0] == ("tanh",) * 5 + ("softmax",) * 10
    with pytest.raises(ValueError, match="Discrete"):
        head_kinds("tanh", MIXED)
    with pytest.raises(ValueError, match="one per head"):
        head_kinds(("tanh",), COMM)
    assert action_layout(head_kinds("auto", NAV), NAV, 2, 3) is None  # softmax in [0, 1]: the old arithmetic


def test_every_point_of_the_box_is_reachable() -> None:
    """For any point a of [low, high] the output z = atanh((a - mid) / half) acts exactly a (to float32 rounding),
    corners within 1e-6, where the softmax head of a Box(-1, 1, (2,)) reaches only a_y = -a_x."""
    L = _learner(BOX)
    lo, hi = np.array(BOX.act_low[0]), np.array(BOX.act_high[0])
    rng = np.random.default_rng(0)
    points = [lo + (hi - lo) * rng.random(3) for _ in range(20)] + [lo + 1e-6 * (hi - lo), hi - 1e-6 * (hi - lo)]
    points.append(np.array([0.5, 0.5, 0.0]))  # off the simplex's line: out of the softmax head's reach
    obs = np.zeros((2, 2, 4), np.float32)
    for a in points:
        mid, half = (lo + hi) / 2, (hi - lo) / 2
        z = np.arctanh(np.clip((a - mid) / half, -1 + 1e-7, 1 - 1e-7))
        _set_output(L, torch.tensor(z, dtype=torch.float32))
        got = L.act(obs, explore=False)
        np.testing.assert_allclose(got[:, 0], np.broadcast_to(a, (2, 3)), atol=2e-5 * (hi - lo).max())
    # agent 1: its padded third slot is exactly 0, its real slots in their own bounds
    assert (got[:, 1, 2] == 0).all() and (got[:, 1, :2] >= [0, -3]).all() and (got[:, 1, :2] <= [1, 5]).all()
    soft = _learner(BOX, action="softmax")  # the old head: low + (high - low) * p, p on the simplex
    _set_output(soft, torch.zeros(3))
    np.testing.assert_allclose(soft.act(obs, explore=False)[0, 0], lo + (hi - lo) / 3, atol=1e-6)


@pytest.mark.parametrize("sigma", [0.1, 0.3])
def test_the_exploration_noise_has_the_configured_sigma_in_half_ranges(sigma: float) -> None:
    L = _learner(BOX, R=4, action_noise={"sigma": sigma})
    _set_output(L, torch.zeros(3))  # the box's centre: no clipping within 3 sigma
    obs = np.zeros((4, 2, 4), np.float32)
    acts = np.stack([L.act(obs) for _ in range(500)])  # [500, R, N, ad]
    lo, hi = np.array(BOX.act_low[0]), np.array(BOX.act_high[0])
    x = (acts[:, :, 0] - (lo + hi) / 2) / ((hi - lo) / 2)  # in half-ranges, [500, R, 3]
    n = x[..., 0].size
    assert abs(x.mean()) < 4 * sigma / math.sqrt(x.size)
    np.testing.assert_allclose(x.reshape(-1, 3).std(axis=0), sigma, rtol=4 / math.sqrt(2 * n))
    assert (acts[:, :, 1, 2] == 0).all()  # padding stays 0
    assert L.exploration.steps == 500


def test_the_noise_is_clipped_to_the_box_and_decays_linearly() -> None:
    L = _learner(BOX, action_noise={"sigma": 2.0})
    _set_output(L, torch.full((3,), 3.0))  # near the upper bounds
    acts = np.stack([L.act(np.zeros((2, 2, 4), np.float32)) for _ in range(100)])
    lo, hi = np.array(BOX.act_low[0]), np.array(BOX.act_high[0])
    assert (acts[:, :, 0] <= hi + 1e-6).all() and (acts[:, :, 0] >= lo - 1e-6).all()
    assert (acts[:, :, 0, 0] == np.float32(1.0)).mean() > 0.3  # clipped at the bound, not folded back
    cfg = ActionNoiseConfig(sigma=0.8, sigma_end=0.01, decay_steps=100)
    assert cfg.sigma_at(0) == 0.8 and cfg.sigma_at(50) == pytest.approx(0.405) and cfg.sigma_at(10**6) == 0.01
    with pytest.raises(ValueError, match="both"):
        ActionNoiseConfig(sigma_end=0.01)


def test_target_smoothing_is_clipped_as_matd3_and_td3_specify() -> None:
    """tanh slots: a' + half * clip(0.2 * eps, -0.5, 0.5), then clamped to the box; softmax slots: a' + clip(...),
    neither re-clipped nor renormalised (the official MATD3 code)."""
    tanh = torch.tensor([[[True, True, False]]])
    low, high = torch.tensor([[[-1.0, 0.0, 0.0]]]), torch.tensor([[[1.0, 4.0, 1.0]]])
    layout = ActionLayout(tanh, low, high, scale_softmax=False, any_tanh=True)
    a = torch.tensor([[[0.9, 2.0, 0.3]]])
    eps = torch.tensor([[[10.0, -1.0, 10.0]]])
    got = smooth_target(a, 0.2, 0.5, eps, layout)
    # slot 0: 0.9 + 1 * min(2, 0.5) = 1.4 -> clamped to 1; slot 1: 2 + 2 * (-0.2) = 1.6; slot 2: 0.3 + 0.5 = 0.8
    torch.testing.assert_close(got, torch.tensor([[[1.0, 1.6, 0.8]]]))
    assert torch.equal(smooth_target(a, 0.0, 0.5, eps, layout), a)


def test_matd3_learner_smooths_tanh_targets_inside_the_box() -> None:
    L = _learner(BOX, "matd3", target_noise=5.0, target_noise_clip=100.0)  # huge noise: only the box bounds it
    batch = _batch(BOX, L)
    seen = []
    ci_target = L.ci.target_input

    def spy(next_obs, policy):
        out = ci_target(next_obs, lambda x: seen.append(policy(x)) or seen[-1])
        return out

    L.ci.target_input = spy  # type: ignore[method-assign]
    L.td_target(batch)
    a = seen[0].reshape(2, 2, -1, 3)  # [R, N_j, rows, ad]
    lo, hi = torch.tensor(BOX.act_low), torch.tensor(BOX.act_high)
    assert bool((a >= lo[None, :, None] - 1e-6).all() and (a <= hi[None, :, None] + 1e-6).all())
    assert bool((a[:, 1, :, 2] == 0).all())  # padding


def test_apsn_distance_is_the_rms_of_tanh_differences() -> None:
    L = _learner(BOX, "map")
    expl = L.exploration
    assert isinstance(expl, ParamNoiseExploration)
    obs = torch.zeros(4, 5, 4)
    zero = [torch.zeros_like(p) for p in L.actor]
    clean = [p.detach().clone() for p in L.actor]
    clean[-2].zero_()
    clean[-1].copy_(torch.tensor([0.0, 0.5, 1.0]).expand_as(clean[-1]))
    noise = [z.clone() for z in zero]
    noise[-1].fill_(1.0)  # bias + σ·1 on every slot
    sig = float(expl.sigma[0, 0])
    d = expl.distance(clean, obs, None, noise)
    z = torch.tensor([0.0, 0.5, 1.0])
    diff = torch.tanh(z) - torch.tanh(z + sig)
    # agent 0: all 3 slots real; agent 1: its 2 real slots (padding is excluded from the mean)
    torch.testing.assert_close(d[:, 0], diff.square().mean().sqrt().expand(2))
    torch.testing.assert_close(d[:, 1], diff[:2].square().mean().sqrt().expand(2))


def _batch(spec: EnvSpec, L: Learner):
    buf = make_buffer(L.cfg.replay, L.R, spec.n_agents, spec.obs_dim, spec.act_dim, seed=0, groups=L.L)
    rng = np.random.default_rng(0)
    for _ in range(16):
        o = rng.standard_normal((L.R, spec.n_agents, spec.obs_dim)).astype(np.float32)
        buf.add(o, L.act(o), rng.standard_normal((L.R, spec.n_agents)), o, np.zeros((L.R, spec.n_agents)))
    return buf.sample(8, 0.4)


def _filled(spec: EnvSpec, L: Learner):
    buf = make_buffer(L.cfg.replay, L.R, spec.n_agents, spec.obs_dim, spec.act_dim, seed=0, groups=L.L)
    rng = np.random.default_rng(1)
    for _ in range(32):
        o = rng.standard_normal((L.R, spec.n_agents, spec.obs_dim)).astype(np.float32)
        buf.add(o, L.act(o), rng.standard_normal((L.R, spec.n_agents)), o, np.zeros((L.R, spec.n_agents)))
    return buf


@pytest.mark.parametrize("preset", list(PRESETS))
@pytest.mark.parametrize("spec", [BOX, MIXED], ids=["box", "mixed"])
def test_every_preset_acts_in_the_box_and_updates(preset: str, spec: EnvSpec) -> None:
    """The critic sees the env's actions: what ``act`` returns (and the buffer stores) lies in each agent's box."""
    over = {"replay": {"recent": 4}} if "mac" in preset else {}
    L = _learner(spec, preset, **over)
    buf = _filled(spec, L)
    for _ in range(3):
        stats = L.update(buf, 0.4)
    assert bool(stats["finite"].all())
    a = L.act(np.zeros((2, 2, 4), np.float32))
    box = spec.act_spaces.index("box")
    lo, hi = np.array(spec.act_low[box]), np.array(spec.act_high[box])
    assert (a[:, box] >= lo - 1e-6).all() and (a[:, box] <= hi + 1e-6).all()
    sd = L.state_dict()
    M = _learner(spec, preset, **over)
    M.load_state_dict(sd)
    assert M.exploration.state_dict().keys() == L.exploration.state_dict().keys()


def test_the_built_in_worlds_take_tanh_moves_in_mpe_continuous_bounds() -> None:
    """navigation with learner.action=tanh: five components in [0, 1] (mpe2's Box(0, 1, (5,))); communication
    with [tanh, softmax]: a continuous move and a say on its simplex."""
    L = _learner(NAV, R=2, action="tanh")
    a = L.act(np.random.default_rng(0).standard_normal((2, 3, 18)).astype(np.float32))
    assert (a >= 0).all() and (a <= 1).all() and not np.allclose(a.sum(-1), 1)
    C = _learner(COMM, R=2, action=["tanh", "softmax"])
    c = C.act(np.zeros((2, 2, 21), np.float32), explore=False)
    np.testing.assert_allclose(c[..., 5:].sum(-1), 1, rtol=1e-6)
    np.testing.assert_allclose(c[..., :5], 0.5, atol=1e-6)  # tanh(0) = the box's centre


def test_the_compiled_update_takes_tanh_heads(monkeypatch) -> None:
    """``learner.compile`` with tanh heads: the random numbers are drawn outside the compiled functions, the
    compiled update agrees with the eager one (aot_eager traces as inductor does, without C++)."""
    import torch._dynamo

    from macph.learner import compiled

    monkeypatch.setattr(compiled.torch, "compile", functools.partial(torch.compile, backend="aot_eager"))
    monkeypatch.setattr(compiled, "compiler_problem", lambda device: None)
    torch._dynamo.reset()
    eager, comp = (
        _learner(BOX, "macph-td3", replay={"recent": 4}),
        _learner(BOX, "macph-td3", replay={"recent": 4}, compile=True),
    )
    buf_e, buf_c = _filled(BOX, eager), _filled(BOX, comp)
    for _ in range(2):
        se, sc = eager.update(buf_e, 0.4), comp.update(buf_c, 0.4)
    assert comp._fns.compiled and comp._fns.fallback is None
    torch.testing.assert_close(sc["critic_loss"], se["critic_loss"], rtol=1e-4, atol=1e-5)
    for p, q in zip(comp.actor, eager.actor):
        torch.testing.assert_close(p, q, rtol=1e-4, atol=1e-5)
    torch._dynamo.reset()
