"""The adaptation mechanisms with every preset, with and without parameter sharing; resume across a reset;
padded action slots; the compiled update; and the statistics' way to TensorBoard.

Two mechanism sets cover all five: A = reset + ReDo + critic LayerNorm + decoupled weight decay (+ ERE with
uniform replay), B = shrink-and-perturb + ReDo's measurement + L2 decay (+ ERE). Tiny networks, intervals of
two updates, so every mechanism fires within a few updates.
"""

from __future__ import annotations

import functools

import numpy as np
import pytest
import torch

from macph.buffers import make_buffer
from macph.learner import PRESETS, Learner, make_preset
from macph.learner.learner import PAD_LOGIT
from macph.spec import EnvSpec

from .conftest import NAV

B = 8

SETS = {
    "A": {
        "reset": {"enabled": True, "every": 2},
        "redo": {"enabled": True, "every": 2},
        "critic_layer_norm": True,
        "weight_decay": {"enabled": True},
        "ere": {"enabled": True, "burst": 3, "c_min": 10},
    },
    "B": {
        "shrink_perturb": {"enabled": True, "every": 2},
        "redo": {"measure_every": 1},
        "weight_decay": {"enabled": True, "kind": "l2"},
        "ere": {"enabled": True, "burst": 2, "c_min": 10, "anneal": False},
    },
}


def _cfg(preset: str, mechanisms: str, share: bool = False, **extra):
    over = dict(SETS[mechanisms])
    if PRESETS[preset].get("replay", {}).get("kind", "uniform") != "uniform":
        over.pop("ere")  # ERE needs uniform replay (refused otherwise: test_adaptation_config)
    return make_preset(
        preset, batch_size=B, hidden=8, share_params=share, replay={"capacity": 200, "recent": 4}, **over, **extra
    )


def _filled(cfg, spec: EnvSpec, R: int, n: int = 60, seed: int = 0):
    buf = make_buffer(
        cfg.replay, R, spec.n_agents, spec.obs_dim, spec.act_dim, seed=0, groups=cfg.agent_groups(spec.n_agents)
    )
    rng = np.random.default_rng(seed)
    N = spec.n_agents
    for _ in range(n):
        buf.add(
            rng.standard_normal((R, N, spec.obs_dim)),
            rng.random((R, N, spec.act_dim)),
            rng.standard_normal((R, N)),
            rng.standard_normal((R, N, spec.obs_dim)),
            np.zeros((R, N)),
        )
    return buf


def _all(L: Learner) -> list[torch.Tensor]:
    return [p.detach() for p in L.actor + L.critic + L.actor_target + L.critic_target]


@pytest.mark.parametrize("mechanisms", sorted(SETS))
@pytest.mark.parametrize("share", [False, True])
@pytest.mark.parametrize("preset", sorted(PRESETS))
def test_every_preset_takes_the_mechanisms(preset, share, mechanisms, spec):
    cfg = _cfg(preset, mechanisms, share)
    R, L_groups = 2, cfg.agent_groups(spec.n_agents)
    L = Learner(cfg, spec, R, seed=1)
    buf = _filled(cfg, spec, R)
    for u in range(1, 5):
        L.reset_noise()
        L.act(np.zeros((R, spec.n_agents, spec.obs_dim), dtype=np.float32))
        stats = L.update(buf, 0.4 + 0.1 * u)
        assert bool(stats["finite"].all())
        measured = mechanisms == "B" or u % 2 == 0
        assert ("dormant_actor" in stats) == measured
        if measured:
            assert stats["dormant_actor"].shape == stats["dormant_critic"].shape == (R, L_groups)
        assert ("ere_window" in stats) == cfg.ere.enabled
    assert all(bool(torch.isfinite(p).all()) for p in _all(L))


@pytest.mark.parametrize("mechanisms", sorted(SETS))
@pytest.mark.parametrize("preset", ["maddpg", "macph", "matd3"])
def test_resume_across_a_reset_boundary_is_bit_identical(preset, mechanisms):
    """Seven updates straight, or three, a checkpoint (learner and buffer) loaded into new objects built with
    another seed, and four more: the same parameters, optimiser state and statistics, bit for bit."""
    cfg, R = _cfg(preset, mechanisms), 2
    A, bufA = Learner(cfg, NAV, R, seed=3), _filled(cfg, NAV, R)
    straight = [A.update(bufA, 0.5) for _ in range(7)]
    Bl, bufB = Learner(cfg, NAV, R, seed=3), _filled(cfg, NAV, R)
    first = [Bl.update(bufB, 0.5) for _ in range(3)]
    C, bufC = Learner(cfg, NAV, R, seed=99), _filled(cfg, NAV, R, seed=5)
    C.load_state_dict(Bl.state_dict())
    bufC.load_state_dict(bufB.state_dict())
    resumed = first + [C.update(bufC, 0.5) for _ in range(4)]
    for s1, s2 in zip(straight, resumed):
        assert s1.keys() == s2.keys() and all(torch.equal(s1[k], s2[k]) for k in s1)
    assert all(torch.equal(p, q) for p, q in zip(_all(A), _all(C)))
    for o1, o2 in ((A.opt_actor, C.opt_actor), (A.opt_critic, C.opt_critic)):
        for p, q in zip(o1.param_groups[0]["params"], o2.param_groups[0]["params"]):
            assert all(torch.equal(o1.state[p][k], o2.state[q][k]) for k in o1.state[p])


MASK = ((True, True, False, False), (True, True, True, True))
MASKED = EnvSpec(n_agents=2, obs_dim=5, act_heads=(4,), act_mask=MASK)


@pytest.mark.parametrize("mechanisms", sorted(SETS))
def test_padded_action_slots_stay_exactly_padded(mechanisms):
    cfg = _cfg("maddpg", mechanisms, **{"redo.enabled": True, "redo.every": 1})
    L = Learner(cfg, MASKED, 2, seed=0)
    buf = _filled(cfg, MASKED, 2)
    pad = ~torch.tensor(MASK).reshape(1, 2, 1, 4).expand(2, 2, 1, 4).reshape(4, 1, 4)
    for _ in range(4):
        L.update(buf, 0.4)
        for net in (L.actor, L.actor_target):
            W, b = net[-2].detach(), net[-1].detach()
            assert not W.masked_select(pad.expand_as(W)).any()
            assert bool((b.masked_select(pad) == PAD_LOGIT).all())


def test_the_compiled_update_takes_the_mechanisms_without_recompiling(monkeypatch):
    """With ``learner.compile`` every mechanism runs between the compiled calls, in place: after the first
    update compiled them, a reset, a shrink-perturb-free ReDo, ERE's windows and weight decay recompile
    nothing (dynamo's ``error_on_recompile``). The aot_eager backend traces exactly as inductor does (guards,
    AOTAutograd's backward) without generating C++, which keeps this test to seconds."""
    import torch._dynamo

    from macph.learner import compiled

    monkeypatch.setattr(compiled.torch, "compile", functools.partial(torch.compile, backend="aot_eager"))
    monkeypatch.setattr(compiled, "compiler_problem", lambda device: None)
    torch._dynamo.reset()
    cfg = _cfg("map", "A", compile=True)
    L = Learner(cfg, NAV, 2, seed=0)
    buf = _filled(cfg, NAV, 2)
    L.update(buf, 0.4)
    with torch._dynamo.config.patch(error_on_recompile=True):
        for _ in range(5):  # resets after updates 2 and 4, ReDo checks after 2 and 4
            stats = L.update(buf, 0.4)
    assert L._fns.compiled and L._fns.fallback is None and bool(stats["finite"].all())
    torch._dynamo.reset()


def test_the_statistics_reach_tensorboard(tmp_path):
    """The training loop hands every update's statistics to RunLogger; ReDo's appear only at its checks."""
    pytest.importorskip("tensorboard")
    from macph.training.logger import RunLogger

    cfg = _cfg("maddpg", "A")
    L = Learner(cfg, NAV, 2, seed=0)
    buf = _filled(cfg, NAV, 2)
    log = RunLogger(tmp_path, 2, 3, eval_every=5, tensorboard=True)
    for _ in range(5):
        log.collect(L.update(buf, 0.4))
    assert len(log.pending["dormant_actor"]) == 2 and len(log.pending["critic_loss"]) == 5
    log.tensorboard(5, np.zeros(2), None, {})
    log.close()
    from tensorboard.backend.event_processing.event_accumulator import EventAccumulator

    acc = EventAccumulator(str(next(tmp_path.rglob("events.*")).parent))
    acc.Reload()
    tags = set(acc.Tags()["scalars"])
    assert {"train/dormant_actor", "train/dormant_critic", "train/ere_window"} <= tags


def test_a_training_with_every_mechanism_resumes_bit_identically(tmp_path):
    """Through the training loop and its checkpoints (buffers saved): paused at episode 8, between a ReDo check
    and a reset, and resumed, a training ends where the uninterrupted one does; its TensorBoard has the tags."""
    from macph.training.config import build_config
    from macph.training.loop import Trainer

    over = {
        "runs": 2,
        "episodes": 16,
        "learning_starts": 32,
        "update_every": 25,
        "eval_every": 4,
        "checkpoint_every": 4,
        "save_buffers": True,
        "learner.batch_size": 32,
        "learner.hidden": 8,
        "learner.replay.capacity": 500,
        "learner.reset.enabled": True,
        "learner.reset.every": 5,
        "learner.redo.enabled": True,
        "learner.redo.every": 3,
        "learner.ere.enabled": True,
        "learner.ere.c_min": 40,
        "learner.critic_layer_norm": True,
        "learner.weight_decay.enabled": True,
    }
    cfg = build_config("maddpg", "navigation", overrides=over)
    straight = Trainer(cfg, tmp_path / "a", progress=False, log=lambda m: None)
    assert straight.train() == "done" and straight.state.updates == 15  # resets after 5, 10, 15
    paused = Trainer(cfg, tmp_path / "b", progress=False, log=lambda m: None)
    assert paused.train(until=8) == "paused"
    paused.release()
    resumed = Trainer(cfg, tmp_path / "b", resume=True, progress=False, log=lambda m: None)
    assert resumed.train() == "done"
    assert all(torch.equal(p, q) for p, q in zip(_all(straight.learner), _all(resumed.learner)))
    assert np.array_equal(straight.returns, resumed.returns)
    if cfg.tensorboard:
        from tensorboard.backend.event_processing.event_accumulator import EventAccumulator

        acc = EventAccumulator(str(next((tmp_path / "a").rglob("events.*")).parent))
        acc.Reload()
        assert {"train/dormant_actor", "train/dormant_critic", "train/ere_window"} <= set(acc.Tags()["scalars"])


@pytest.mark.parametrize("mechanisms", sorted(SETS))
def test_the_mechanisms_name_their_device(mechanisms):
    """As ``test_device``: no tensor of the mechanisms is made on an implied device, except the fresh networks,
    which are drawn on the CPU and then moved, as the learner's initial networks (``init_mlp``)."""
    from .test_device import HostFactoryCalls

    cfg = _cfg("map", mechanisms, **{"redo.enabled": True, "redo.every": 1})
    L = Learner(cfg, NAV, 2, 0, device="cpu")
    buf = _filled(cfg, NAV, 2)
    mode = HostFactoryCalls()
    with mode:
        for _ in range(4):
            L.update(buf, 0.5)
    calls = sorted(
        {c for c in mode.calls if not c.startswith(("torch.empty at networks.py", "torch.zeros at networks.py"))}
    )
    assert not calls, "factory calls without a device:\n" + "\n".join(calls)
    assert mode.calls  # the fresh draws were seen (the mode works here)
