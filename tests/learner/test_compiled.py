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
from tests.training.test_determinism import ATOL, RTOL, SNAPSHOT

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
    # no compiler on the PATH (inductor's own choice, read once per process, is left alone)
    monkeypatch.delenv("CXX", raising=False)
    monkeypatch.setattr(compiled_mod.shutil, "which", lambda name: None)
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
    _compiled_twin("macph", "communication-ns", tmp_path)


def _compiled_twin(preset: str, scenario: str, tmp: Path) -> None:
    """The compiled training's trace against the eager snapshot, and proof that it did compile (a fallback to
    eager would match the snapshot trivially)."""
    from macph.training.config import build_config
    from macph.training.loop import Trainer
    from tests.training.test_determinism import TINY

    over = {**TINY, "learner.compile": True}
    if not scenario.endswith("-ns"):
        over.pop("change_points")
    trainer = Trainer(build_config(preset, scenario, overrides=over), tmp / "twin", progress=False, log=lambda m: None)
    with warnings.catch_warnings():
        warnings.simplefilter("error", RuntimeWarning)  # a fallback warns: fail instead
        assert trainer.train(until=4) == "paused" and trainer.state.updates >= 3
    fns = trainer.learner._fns
    assert fns.compiled and fns.fallback is None and fns.compile_seconds > 0
    L = trainer.learner
    parts = [p.detach().reshape(-1) for p in L.actor + L.critic + L.actor_target + L.critic_target]
    trace = np.concatenate([torch.cat(parts).numpy(), trainer.returns[:, :4].reshape(-1)])
    key = f"{preset}/{scenario}"
    np.testing.assert_allclose(trace, np.load(SNAPSHOT)[key], rtol=RTOL, atol=ATOL, err_msg=key)


@pytest.mark.slow
@pytest.mark.parametrize("preset", ["ddpg", "maddpg", "matd3", "mac", "map", "mah", "macph-td3"])
@pytest.mark.parametrize("scenario", ["navigation", "communication-ns"])
def test_the_compiled_twin_of_every_case(preset: str, scenario: str, tmp_path: Path) -> None:
    """Fourteen learners compiled in one process: more than torch's default recompile limit of 8 graphs per
    function (compiled.RECOMPILE_LIMIT), so a fallback after the eighth fails here."""
    _compiled_twin(preset, scenario, tmp_path)


def _eager_and_compiled(preset: str, tmp: Path, **over: object) -> tuple[np.ndarray, np.ndarray]:
    """The same short training eager and compiled: parameters after the updates, and the compiled learner's
    proof that it compiled."""
    from macph.training.config import build_config
    from macph.training.loop import Trainer
    from tests.training.test_determinism import TINY

    traces = []
    for compiled in (False, True):
        base = {k: v for k, v in TINY.items() if k != "change_points"}
        cfg = build_config(preset, overrides={**base, **over, "learner.compile": compiled})
        trainer = Trainer(cfg, tmp / f"c{int(compiled)}", progress=False, log=lambda m: None)
        with warnings.catch_warnings():
            warnings.simplefilter("error", RuntimeWarning)
            assert trainer.train(until=4) == "paused" and trainer.state.updates >= 3
        fns = trainer.learner._fns
        assert fns.compiled is compiled and fns.fallback is None
        L = trainer.learner
        traces.append(torch.cat([p.detach().reshape(-1) for p in L.actor + L.critic]).numpy())
    return traces[0], traces[1]


@pytest.mark.slow
@pytest.mark.parametrize("preset", ["maddpg", "macph", "matd3"])
def test_the_compiled_update_trains_a_continuous_pettingzoo_env_like_eager(preset: str, tmp_path: Path) -> None:
    """A third-party env with Box actions (mpe2 simple_spread, continuous): tanh heads, Gaussian or parameter
    noise, MATD3's clipped smoothing, through the compiled update; its parameters match eager's to the
    snapshot's float32 tolerance."""
    pytest.importorskip("mpe2")
    if compiled_mod.compiler_problem(torch.device("cpu")) is not None:
        pytest.skip("no C++ compiler")
    over = {"env": "mpe2.simple_spread_v4:parallel_env", "env_kwargs.continuous_actions": True, "episode_length": 25}
    eager, comp = _eager_and_compiled(preset, tmp_path, **over)
    np.testing.assert_allclose(comp, eager, rtol=RTOL, atol=ATOL)


@pytest.mark.slow
def test_the_compiled_update_trains_a_vmas_scenario_like_eager(tmp_path: Path) -> None:
    """VMAS (batched worlds, Box(-1, 1) actions) through the compiled update, against eager."""
    pytest.importorskip("vmas")
    if compiled_mod.compiler_problem(torch.device("cpu")) is not None:
        pytest.skip("no C++ compiler")
    over = {"env": "vmas:simple_spread", "env_kwargs.max_steps": 25, "episode_length": 25}
    eager, comp = _eager_and_compiled("maddpg", tmp_path, **over)
    np.testing.assert_allclose(comp, eager, rtol=RTOL, atol=ATOL)
