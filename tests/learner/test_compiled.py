"""``learner.compile``: the compiled update equals the eager one to float32 rounding, and any compiler failure
falls back to eager with one warning, the step redone eagerly (so the results are eager's, bit for bit)."""

from __future__ import annotations

import warnings
from pathlib import Path

import numpy as np
import pytest
import torch

from macph.learner import Learner, make_preset
from macph.learner import compiled as compiled_mod
from macph.spec import EnvSpec
from tests.training.test_determinism import ATOL, RTOL, SNAPSHOT, _trace

SPEC = EnvSpec(n_agents=2, obs_dim=6, act_heads=(3, 2))


def _buffer(cfg, R: int, seed: int = 0):
    from macph.buffers.replay import make_buffer

    buf = make_buffer(cfg.replay, R, SPEC.n_agents, SPEC.obs_dim, SPEC.act_dim, seed)
    rng = np.random.default_rng(seed)
    for _ in range(300):
        buf.add(
            rng.standard_normal((R, 2, 6), dtype=np.float32),
            rng.dirichlet(np.ones(5), size=(R, 2)).astype(np.float32),
            rng.standard_normal((R, 2), dtype=np.float32),
            rng.standard_normal((R, 2, 6), dtype=np.float32),
            np.zeros((R, 2), np.float32),
        )
    return buf


def _params(L: Learner) -> list[torch.Tensor]:
    return [p.detach().clone() for p in L.actor + L.critic + L.actor_target + L.critic_target]


def _run(cfg, updates: int = 4) -> tuple[Learner, list[dict]]:
    L = Learner(cfg, SPEC, 2, seed=3)
    buf = _buffer(cfg, 2)
    return L, [L.update(buf, 0.5) for _ in range(updates)]


def test_without_a_compiler_the_update_runs_eager_with_one_warning(monkeypatch: pytest.MonkeyPatch) -> None:
    monkeypatch.setenv("CXX", "/nonexistent/g++")
    cfg = make_preset("macph", batch_size=16, hidden=8, replay={"capacity": 300, "recent": 4})
    with pytest.warns(RuntimeWarning, match="no C\\+\\+ compiler found") as caught:
        L, _ = _run(make_preset("macph", batch_size=16, hidden=8, replay={"capacity": 300, "recent": 4}, compile=True))
    assert len([w for w in caught if "learner.compile" in str(w.message)]) == 1
    assert not L._fns.compiled and "no C++ compiler" in (L._fns.fallback or "")
    eager, _ = _run(cfg)
    for a, b in zip(_params(L), _params(eager)):
        assert torch.equal(a, b)  # the eager path, exactly


def test_a_compiler_failure_on_the_first_step_falls_back_and_redoes_the_step(monkeypatch: pytest.MonkeyPatch) -> None:
    """A failure in the first compiled call (the forward, or its backward) must not half-update anything."""

    def broken(fn, **kwargs):  # noqa: ANN001, ANN202 - stands in for torch.compile
        def call(*args):  # noqa: ANN002, ANN202
            raise RuntimeError("inductor exploded\nwith a long traceback")

        return call

    monkeypatch.setattr(compiled_mod.torch, "compile", broken)
    cfg = make_preset("matd3", batch_size=16, hidden=8, replay={"capacity": 300})
    with warnings.catch_warnings(record=True) as caught:
        warnings.simplefilter("always")
        L, stats = _run(make_preset("matd3", batch_size=16, hidden=8, replay={"capacity": 300}, compile=True))
    msgs = [str(w.message) for w in caught if "learner.compile" in str(w.message)]
    assert len(msgs) == 1 and "RuntimeError: inductor exploded" in msgs[0] and "traceback" not in msgs[0]
    assert L._fns.fallback is not None and L._fns.compile_seconds == 0.0
    eager, estats = _run(cfg)
    for a, b in zip(_params(L), _params(eager)):
        assert torch.equal(a, b)
    assert all(torch.equal(s[k], e[k]) for s, e in zip(stats, estats) for k in s)


def test_the_compiled_twin_of_the_determinism_snapshot(tmp_path: Path) -> None:
    """The real compiled update (inductor) through the real loop: the snapshot of the eager update, to the
    snapshot's float32 tolerance. One case (the one with every mechanism of MACPH, two action heads and
    obstacles): compiling every preset takes minutes, so the others are `make test-slow`'s."""
    if compiled_mod.compiler_problem(torch.device("cpu")) is not None:
        pytest.skip("no C++ compiler: the fallback is tested above")
    key = "macph/communication-ns"
    trace = _trace("macph", "communication-ns", tmp_path, **{"learner.compile": True})
    np.testing.assert_allclose(trace, np.load(SNAPSHOT)[key], rtol=RTOL, atol=ATOL, err_msg=key)


@pytest.mark.slow
@pytest.mark.parametrize("preset", ["ddpg", "maddpg", "matd3", "mac", "map", "mah", "macph-td3"])
@pytest.mark.parametrize("scenario", ["navigation", "communication-ns"])
def test_the_compiled_twin_of_every_case(preset: str, scenario: str, tmp_path: Path) -> None:
    key = f"{preset}/{scenario}"
    trace = _trace(preset, scenario, tmp_path, **{"learner.compile": True})
    np.testing.assert_allclose(trace, np.load(SNAPSHOT)[key], rtol=RTOL, atol=ATOL, err_msg=key)
