"""The ``pettingzoo`` convention reproduces Farama mpe2 step for step, to 1e-6.

The mpe2 module is picked from what is installed: ``simple_spread_v4`` (mpe2 >= 1.2) or
``simple_spread_v3`` (mpe2 1.1), and ``simple_reference_v3``. Both releases have the same physics,
observations and rewards for default arguments; ``make parity-mpe2`` runs this file against mpe2
1.1.1 in a separate environment (docs/dependencies.md).
"""

from __future__ import annotations

import importlib

import numpy as np
import pytest

from macph.envs import make_vec_env

mpe2 = pytest.importorskip("mpe2")

N_EPISODES = 2000
T = 25
ATOL = 1e-6


def mpe2_module(base: str):  # noqa: ANN201 - a module
    """The newest installed mpe2 release of ``base`` (``simple_spread`` -> v4, else v3)."""
    for version in (4, 3):
        try:
            return importlib.import_module(f"mpe2.{base}_v{version}")
        except ModuleNotFoundError:
            continue
    raise AssertionError(f"mpe2 {getattr(mpe2, '__version__', '?')} has neither {base}_v4 nor {base}_v3")


def _actions(rng: np.random.Generator, action_type: str, n_act: int, N: int, act_dim: int):  # noqa: ANN202
    """One episode of actions: (what mpe2 gets per step and agent, our soft vectors [T, N, act_dim])."""
    if action_type == "continuous":
        a = rng.uniform(0, 1, (T, N, act_dim)).astype(np.float32)
        return a, a
    # Discrete(5) movement, or Discrete(50) = move + 5 * say (mpe2's decoding); ours: one-hot heads.
    idx = rng.integers(0, n_act, (T, N))
    ours = np.zeros((T, N, act_dim), dtype=np.float32)
    ti, ni = np.meshgrid(np.arange(T), np.arange(N), indexing="ij")
    ours[ti, ni, idx % 5] = 1.0
    if act_dim > 5:
        ours[ti, ni, 5 + idx // 5] = 1.0
    return idx, ours


def _rollout_mpe2(module, n_episodes: int, act_dim: int, action_type: str, seed: int, **kw):  # noqa: ANN001, ANN003
    """Run mpe2 for ``n_episodes`` episodes; return its initial states, our actions, observations, rewards."""
    env = module.parallel_env(continuous_actions=action_type == "continuous", max_cycles=T, **kw)
    rng = np.random.default_rng(seed)
    names = env.possible_agents
    N = len(names)
    n_act = env.action_space(names[0]).n if action_type == "discrete" else 0
    starts, acts, obs, rews = [], [], [], []
    for ep in range(n_episodes):
        o, _ = env.reset(seed=1000 + ep)
        world = env.unwrapped.world
        goals = [world.landmarks.index(a.goal_b) if hasattr(a, "_goal_b") else 0 for a in world.agents]
        starts.append(
            (
                np.array([e.state.p_pos for e in world.entities]),
                np.array([a.state.p_vel for a in world.agents]),
                np.array([a.state.c for a in world.agents]),
                np.array(goals),
                np.stack([o[n] for n in names]),
            )
        )
        theirs, ours = _actions(rng, action_type, n_act, N, act_dim)
        ep_obs, ep_rew = [], []
        for t in range(T):
            o, r, term, trunc, _ = env.step({n: theirs[t, i] for i, n in enumerate(names)})
            ep_obs.append(np.stack([o[n] for n in names]))
            ep_rew.append(np.array([r[n] for n in names]))
        assert all(trunc.values())
        acts.append(ours)
        obs.append(ep_obs)
        rews.append(ep_rew)
    env.close()
    # -> [T, W, N, ...]
    return starts, np.stack(acts, 1), np.stack(obs, 1), np.stack(rews, 1)


@pytest.mark.parametrize(
    "scenario, base, act_dim, action_type, n_episodes, kw",
    [
        # navigation's long cases run under `make test-slow`; its 200-episode case (4 agents) stays by default
        pytest.param("navigation", "simple_spread", 5, "continuous", N_EPISODES, {}, marks=pytest.mark.slow),
        pytest.param("navigation", "simple_spread", 5, "discrete", N_EPISODES, {}, marks=pytest.mark.slow),
        ("navigation", "simple_spread", 5, "discrete", 200, {}),
        ("communication", "simple_reference", 15, "continuous", N_EPISODES, {}),
        ("communication", "simple_reference", 15, "discrete", N_EPISODES, {}),
        ("navigation", "simple_spread", 5, "continuous", 200, {"N": 4}),
    ],
)
def test_pettingzoo_convention_matches_mpe2(
    scenario: str, base: str, act_dim: int, action_type: str, n_episodes: int, kw: dict
) -> None:
    module = mpe2_module(base)
    starts, acts, obs, rews = _rollout_mpe2(module, n_episodes, act_dim, action_type, seed=7, **kw)
    ours_kw = {"n_agents": kw["N"]} if "N" in kw else {}
    env = make_vec_env(scenario, n_episodes, seed=0, convention="pettingzoo", **ours_kw)
    env.reset()
    st = env.get_state()
    pos = np.stack([s[0] for s in starts])
    st = type(st)(
        **{
            **st.__dict__,
            "positions": pos,
            "velocities": np.stack([s[1] for s in starts]),
            "comm": np.stack([s[2] for s in starts]),
            "goals": np.stack([s[3] for s in starts]),
        }
    )
    env.set_state(st)
    np.testing.assert_allclose(env.observe(), np.stack([s[4] for s in starts]), atol=ATOL, rtol=0)
    worst = 0.0
    for t in range(T):
        o, r, done = env.step(acts[t])
        assert o.dtype == np.float32 and r.dtype == np.float32
        np.testing.assert_allclose(o, obs[t], atol=ATOL, rtol=0, err_msg=f"obs at step {t}")
        np.testing.assert_allclose(r, rews[t], atol=ATOL, rtol=0, err_msg=f"reward at step {t}")
        worst = max(worst, float(np.abs(o - obs[t]).max()))
        assert done == (t == T - 1)
    assert np.isfinite(o).all()
    print(f"mpe2 {module.__name__}: worst observation difference {worst:.2e} over {n_episodes} episodes")


def test_module_choice_follows_installed_release() -> None:
    """v4 where mpe2 ships it (1.2), else v3 (1.1): the test never names a module that is missing."""
    spread = mpe2_module("simple_spread")
    has_v4 = importlib.util.find_spec("mpe2.simple_spread_v4") is not None
    assert spread.__name__.endswith("_v4" if has_v4 else "_v3")
