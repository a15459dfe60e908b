"""The learner is device-agnostic: no tensor of acting or updating is made on an implied device.

A machine without a GPU can still catch what would break on one: every tensor the learner creates on
its hot paths (acting, the update, the noise) must name its device (or inherit one from a tensor), or a
CUDA run would mix host and device tensors. A TorchFunctionMode records every factory call made from
the learner's own code without ``device=``; the test fails on any.
"""

from __future__ import annotations

import sys
from dataclasses import replace
from pathlib import Path

import numpy as np
import pytest
import torch
from torch.overrides import TorchFunctionMode

from macph.buffers import make_buffer
from macph.learner import Learner, make_preset
from macph.spec import EnvSpec

from .conftest import COMM, NAV, FakeBuffer, random_batch

LEARNER_DIR = str(Path(__import__("macph.learner", fromlist=["x"]).__file__).parent)
FACTORIES = {
    torch.zeros,
    torch.ones,
    torch.full,
    torch.empty,
    torch.rand,
    torch.randn,
    torch.randint,
    torch.tensor,
    torch.eye,
    torch.arange,
    torch.as_tensor,
}


class HostFactoryCalls(TorchFunctionMode):
    """Records ``(function, file:line)`` of factory calls from macph/learner without a device."""

    def __init__(self) -> None:
        super().__init__()
        self.calls: list[str] = []

    def __torch_function__(self, func, types, args=(), kwargs=None):  # noqa: ANN001, ANN204
        kwargs = kwargs or {}
        if func in FACTORIES and kwargs.get("device") is None and kwargs.get("out") is None:
            frame = sys._getframe(1)
            while frame is not None and "torch" in frame.f_code.co_filename.split("/")[-3:-1]:
                frame = frame.f_back
            if frame is not None and frame.f_code.co_filename.startswith(LEARNER_DIR):
                self.calls.append(f"torch.{func.__name__} at {Path(frame.f_code.co_filename).name}:{frame.f_lineno}")
        return func(*args, **kwargs)


MASKED = EnvSpec(n_agents=2, obs_dim=6, act_heads=(5,), act_mask=((True,) * 5, (True, True, True, False, False)))


@pytest.mark.parametrize(
    ("preset", "spec", "over"),
    [
        ("macph", NAV, {}),
        ("macph", COMM, {"apsn": {"distance": "sample"}}),
        ("maddpg", NAV, {}),
        ("matd3", COMM, {}),
        ("ddpg", NAV, {}),
        ("mah", NAV, {"share_params": True}),
        ("macph", MASKED, {"apsn": {"distance": "logits", "sigma_des": (0.1, 0.2)}}),
        ("maddpg", NAV, {"precision": "bf16"}),
    ],
)
def test_acting_and_updating_name_their_device(preset: str, spec: EnvSpec, over: dict) -> None:
    _no_host_factories(preset, spec, over)


def _no_host_factories(preset: str, spec: EnvSpec, over: dict) -> Learner:
    cfg = make_preset(preset, batch_size=192, **over)
    L = Learner(cfg, spec, 2, 0, device="cpu")
    N, od, ad = spec.n_agents, spec.obs_dim, spec.act_dim
    buf = make_buffer(replace(cfg.replay, capacity=1000), 2, N, od, ad, seed=0, groups=cfg.agent_groups(N))
    rng = np.random.default_rng(0)
    for _ in range(300):
        o, o2 = rng.standard_normal((2, 2, N, od), dtype=np.float32)
        buf.add(o, rng.random((2, N, ad), dtype=np.float32), rng.standard_normal((2, N)), o2, np.zeros((2, N)))
    obs = rng.standard_normal((2, N, od)).astype(np.float32)
    mode = HostFactoryCalls()
    with mode:
        L.reset_noise()
        L.act(obs)
        L.act(obs, explore=False)
        L.act(np.repeat(obs[:, None], 3, axis=1))  # worlds per run
        for _ in range(3):
            L.update(buf, 0.5)
    assert not mode.calls, "factory calls without a device:\n" + "\n".join(sorted(set(mode.calls)))
    return L


def test_the_mode_catches_a_factory_call_without_a_device() -> None:
    mode = HostFactoryCalls()
    from macph.learner import learner as module

    with mode:
        module.torch.zeros(3)  # called from this test file: not the learner's, not recorded
    assert not mode.calls
    code = compile("torch.zeros(3)", str(Path(LEARNER_DIR) / "probe.py"), "eval")
    with mode:
        eval(code, {"torch": torch})  # noqa: S307 - a call that looks like the learner's own
    assert mode.calls == ["torch.zeros at probe.py:1"]


def test_state_is_saved_on_the_host_and_restores_in_place() -> None:
    L = Learner(make_preset("macph", batch_size=192), NAV, 2, 0, device=torch.device("cpu"))
    L.update(FakeBuffer(random_batch(NAV, 2, 192)), 0.5)
    sd = L.state_dict()

    def tensors(x):  # noqa: ANN001, ANN202
        if isinstance(x, torch.Tensor):
            yield x
        elif isinstance(x, dict):
            for v in x.values():
                yield from tensors(v)
        elif isinstance(x, (list, tuple)):
            for v in x:
                yield from tensors(v)

    assert all(t.device.type == "cpu" for t in tensors(sd))
    M = Learner(make_preset("macph", batch_size=192), NAV, 2, 1)
    M.load_state_dict(sd)
    assert all(torch.equal(a, b) for a, b in zip(L.actor, M.actor))
    assert L.device == M.device == torch.device("cpu")


@pytest.mark.slow
def test_the_compiled_update_names_its_device() -> None:
    """The compiled path (its wrappers, the drawn noise it takes in, the eager redo of a step) under the same
    check; slow because inductor compiles the graphs first (about a minute on one core)."""
    from macph.learner import compiled as compiled_mod

    if compiled_mod.compiler_problem(torch.device("cpu")) is not None:
        pytest.skip("no C++ compiler")
    fns = _no_host_factories("macph", NAV, {"compile": True})._fns
    assert fns.compiled and fns.fallback is None  # it compiled: a fallback would pass as eager
