"""VecEnv contract: shapes, observation layouts, rewards, obstacles, batch independence, state."""

from __future__ import annotations

from dataclasses import replace

import numpy as np
import pytest
from hypothesis import assume, given, settings
from hypothesis import strategies as st

from macph.envs import Phase, Schedule, make_vec_env, original_view
from macph.envs.scenarios import LANDMARK_COLORS
from macph.spec import EnvSpec


def _rand_act(env, rng) -> np.ndarray:  # noqa: ANN001
    return rng.uniform(0, 1, (env.num_worlds, env.n_agents, env.act_dim)).astype(np.float32)


@pytest.mark.parametrize(
    "scenario, n, obs_dim, heads",
    [
        ("navigation", 3, 18, (5,)),
        ("communication", 2, 21, (5, 10)),
        ("navigation-ns", 3, 18, (5,)),
        ("communication-ns", 2, 21, (5, 10)),
    ],
)
def test_spec_shapes_dtypes_and_done(scenario: str, n: int, obs_dim: int, heads: tuple[int, ...]) -> None:
    env = make_vec_env(scenario, 3, seed=1)
    assert env.spec == EnvSpec(n_agents=n, obs_dim=obs_dim, act_heads=heads, episode_length=25)
    obs = env.reset(0)
    assert obs.shape == (3, n, obs_dim) and obs.dtype == np.float32
    rng = np.random.default_rng(0)
    for t in range(25):
        obs, rew, done = env.step(_rand_act(env, rng))
        assert obs.shape == (3, n, obs_dim) and obs.dtype == np.float32
        assert rew.shape == (3, n) and rew.dtype == np.float32
        assert done is (t == 24)
    with pytest.raises(RuntimeError):
        env.step(_rand_act(env, rng))
    # Obstacle phase: same observation size (hidden obstacles).
    assert env.reset(env.schedule.first_episode(len(env.schedule.phases) - 1)).shape == (3, n, obs_dim)


def test_navigation_n_agents_parameter() -> None:
    env = make_vec_env("navigation", 2, seed=0, n_agents=4)
    assert env.reset().shape == (2, 4, 24) and env.spec.act_dim == 5


def test_unknown_names_raise_with_valid_choices() -> None:
    with pytest.raises(ValueError, match="navigation.*communication"):
        make_vec_env("spread", 1, 0)
    with pytest.raises(ValueError, match="mpe.*pettingzoo"):
        make_vec_env("navigation", 1, 0, convention="gym")


def _set(env, **kw) -> None:  # noqa: ANN001
    env.set_state(replace(env.get_state(), **kw))


def test_navigation_obs_layout_and_reward_without_self_collision() -> None:
    env = make_vec_env("navigation", 1, seed=0)
    env.reset()
    pos = np.zeros((1, 6, 2))
    pos[0, :3] = [(0.0, 0.0), (0.2, 0.0), (0.0, 1.0)]  # agents 0 and 1 touch (0.2 < 0.3)
    pos[0, 3:] = [(0.0, 0.0), (1.0, 0.0), (0.0, 1.0)]
    vel = np.array([[[0.1, 0.2], [0.3, 0.4], [0.5, 0.6]]])
    _set(env, positions=pos, velocities=vel)
    obs, rew = env.evaluate()
    p, L = pos[0, :3], pos[0, 3:]
    for i in range(3):
        others = [j for j in range(3) if j != i]
        expect = np.concatenate([vel[0, i], p[i], *(L - p[i]), *(p[others] - p[i]), np.zeros(4)])
        np.testing.assert_allclose(obs[0, i], expect, atol=1e-7)
    # min-dist sum = 0 + 0.8 + 0; r_0 = r_1 = -0.8 - 1, r_2 = -0.8 (no self-collision term).
    np.testing.assert_allclose(rew[0], [-4.4] * 3, rtol=1e-6)
    env_pz = make_vec_env("navigation", 1, seed=0, convention="pettingzoo")
    env_pz.reset()
    _set(env_pz, positions=pos, velocities=vel)
    np.testing.assert_allclose(env_pz.evaluate()[1][0], [-0.9, -0.9, -0.4], rtol=1e-6)


def test_communication_obs_layout_and_squared_reward() -> None:
    env = make_vec_env("communication", 1, seed=0)
    env.reset()
    pos = np.array([[(0.1, 0.2), (-0.3, 0.4), (0.5, 0.5), (-0.5, -0.5), (0.9, -0.1)]])
    vel = np.array([[[0.1, -0.1], [0.2, 0.0]]])
    comm = np.arange(20, dtype=np.float64).reshape(1, 2, 10) / 20
    goals = np.array([[2, 0]])  # agent 1 must reach L2, agent 0 must reach L0
    _set(env, positions=pos, velocities=vel, comm=comm, goals=goals)
    obs, rew = env.evaluate()
    p, L = pos[0, :2], pos[0, 2:]
    for i, partner in ((0, 1), (1, 0)):
        expect = np.concatenate([vel[0, i], *(L - p[i]), LANDMARK_COLORS[goals[0, i]], comm[0, partner]])
        np.testing.assert_allclose(obs[0, i], expect, atol=1e-7)
    d2 = np.sum((p[1] - L[2]) ** 2) + np.sum((p[0] - L[0]) ** 2)
    np.testing.assert_allclose(rew[0], [-d2, -d2], rtol=1e-6)
    # The say vector becomes the comm state in the same step (as MPE).
    act = np.zeros((1, 2, 15), np.float32)
    act[0, 0, 5 + 3] = 1.0
    obs, _, _ = env.step(act)
    np.testing.assert_array_equal(obs[0, 1, 11:], np.eye(10)[3])


def test_goals_are_drawn_per_world_and_colours_match() -> None:
    env = make_vec_env("communication", 64, seed=3)
    obs = env.reset()
    g = env.get_state().goals
    assert g.min() >= 0 and g.max() <= 2 and len(np.unique(g)) == 3
    np.testing.assert_allclose(obs[:, :, 8:11], LANDMARK_COLORS[g], atol=1e-7)


def _obstacle_env(scenario: str, **phase_kw):  # noqa: ANN001, ANN202
    sched = Schedule((1,), (Phase(0), Phase(2, positions=((0.0, 0.0), (1.0, 1.0)), **phase_kw)))
    return make_vec_env(scenario, 1, seed=0, schedule=sched)


def test_hidden_obstacles_do_not_change_observations_and_cost_per_agent() -> None:
    env = _obstacle_env("navigation", contact_penalty=1.0)
    env.reset(0)
    st0 = env.get_state()
    pos = st0.positions.copy()
    pos[0, :3] = [(0.1, 0.0), (0.95, 1.0), (-0.9, -0.9)]  # agents 0 and 1 each touch one obstacle
    pos[0, 3:6] = [(0.1, 0.0), (0.95, 1.0), (-0.9, -0.9)]
    _set(env, positions=pos)
    obs_free, rew_free = env.evaluate()
    env.reset(1)  # episode 1: obstacles appear (phase changes only at reset)
    assert env.phase_index == 1 and env.get_state().obstacle_active.all()
    env.set_state(replace(env.get_state(), positions=np.concatenate([pos[:, :6], env.get_state().positions[:, 6:]], 1)))
    obs_obst, rew_obst = env.evaluate()
    assert obs_obst.shape == obs_free.shape == (1, 3, 18)
    np.testing.assert_array_equal(obs_obst, obs_free)
    np.testing.assert_allclose(rew_obst - rew_free, -2.0, rtol=1e-6)  # two agents touch, -1 each
    # The contact penalty is a phase parameter.
    env2 = _obstacle_env("navigation", contact_penalty=0.5)
    env2.reset(1)
    env2.set_state(replace(env2.get_state(), positions=env.get_state().positions))
    np.testing.assert_allclose(env2.evaluate()[1] - rew_free, -1.0, rtol=1e-6)


def test_visible_obstacles_have_fixed_slots() -> None:
    env = _obstacle_env("navigation", visible=True)
    o0 = env.reset(0)
    assert o0.shape == (1, 3, 22)
    np.testing.assert_array_equal(o0[..., 18:], 0.0)  # no obstacles yet: zero slots
    o1 = env.reset(1)
    p = env.get_state().positions[0]
    np.testing.assert_allclose(o1[0, 0, 18:], np.concatenate([p[6] - p[0], p[7] - p[0]]), atol=1e-6)
    np.testing.assert_allclose(o1[..., :18], env.observe()[..., :18])
    env_c = _obstacle_env("communication", visible=True)
    assert env_c.reset(1).shape == (1, 2, 25)


def test_step_never_changes_phase_and_phase_changes_at_reset() -> None:
    env = make_vec_env("navigation-ns", 2, seed=0)
    env.reset(39_999)
    rng = np.random.default_rng(0)
    for _ in range(25):
        env.step(_rand_act(env, rng))
    assert env.phase_index == 0 and not env.get_state().obstacle_active.any()
    env.reset(40_000)
    st = env.get_state()
    assert env.phase_index == 1 and st.obstacle_active.sum() == 2
    for _ in range(25):
        env.step(_rand_act(env, rng))
    np.testing.assert_array_equal(env.get_state().obstacle_positions, st.obstacle_positions)
    env.reset(60_000)
    assert env.phase_index == 2 and not env.get_state().obstacle_active.any()


@pytest.mark.parametrize("scenario", ["navigation-ns", "communication"])
def test_batch_independence(scenario: str) -> None:
    """World r's trajectory does not depend on the batch size or on the other worlds' actions."""
    small = make_vec_env(scenario, 3, seed=11)
    big = make_vec_env(scenario, 8, seed=11)
    rng = np.random.default_rng(5)
    for episode in (0, 1, 40_000):
        o_s, o_b = small.reset(episode), big.reset(episode)
        np.testing.assert_array_equal(o_s, o_b[:3])
        for _ in range(25):
            a_b = _rand_act(big, rng)
            a_s = a_b[:3].copy()
            a_b[3:] = rng.uniform(0, 1, a_b[3:].shape)  # different actions for the others
            o_s, r_s, _ = small.step(a_s)
            o_b, r_b, _ = big.step(a_b)
            np.testing.assert_array_equal(o_s, o_b[:3])
            np.testing.assert_array_equal(r_s, r_b[:3])
    # Different seeds give different worlds; the same seed the same ones.
    assert not np.allclose(make_vec_env(scenario, 2, seed=1).reset(), make_vec_env(scenario, 2, seed=2).reset())
    np.testing.assert_array_equal(make_vec_env(scenario, 2, seed=1).reset(), make_vec_env(scenario, 2, seed=1).reset())
    o = make_vec_env(scenario, 50, seed=1).reset()
    assert len(np.unique(o[:, 0, 2])) == 50  # every world drew its own initial state


def test_get_set_state_roundtrip() -> None:
    env = make_vec_env("communication-ns", 4, seed=2)
    env.reset(25_000)
    rng = np.random.default_rng(1)
    for _ in range(7):
        env.step(_rand_act(env, rng))
    st = env.get_state()
    acts = [_rand_act(env, rng) for _ in range(10)]
    first = [env.step(a) for a in acts]
    env.reset(0)
    env.set_state(st)
    assert env.phase_index == 1 and env.t == 7
    second = [env.step(a) for a in acts]
    for (o1, r1, d1), (o2, r2, d2) in zip(first, second):
        np.testing.assert_array_equal(o1, o2)
        np.testing.assert_array_equal(r1, r2)
        assert d1 == d2
    # get_state returns copies.
    s2 = env.get_state()
    s2.positions[...] = 99.0
    assert not np.any(env.get_state().positions == 99.0)
    # Resets continue the per-world random streams from the restored counter.
    env.set_state(st)
    a = env.reset(3)
    env.set_state(st)
    np.testing.assert_array_equal(a, env.reset(3))


def test_team_reward_and_original_view() -> None:
    env = make_vec_env("navigation", 2, seed=0)
    env.reset()
    _, rew, _ = env.step(np.zeros((2, 3, 5), np.float32))
    assert np.all(rew == rew[:, :1])  # every agent receives the team reward
    assert original_view(-10.0, 3) == -30.0 and env.original_view(-10.0) == -30.0


def test_pettingzoo_convention_clips_actions() -> None:
    a = make_vec_env("navigation", 2, seed=0, convention="pettingzoo")
    b = make_vec_env("navigation", 2, seed=0, convention="pettingzoo")
    a.reset(), b.reset()
    act = np.random.default_rng(0).uniform(-1, 2, (2, 3, 5)).astype(np.float32)
    np.testing.assert_array_equal(a.step(act)[0], b.step(np.clip(act, 0, 1))[0])


def test_returned_arrays_are_fresh() -> None:
    env = make_vec_env("communication", 2, seed=0)
    o0 = env.reset()
    keep = o0.copy()
    o1, r1, _ = env.step(np.full((2, 2, 15), 0.5, np.float32))
    assert o1 is not o0 and o1.flags.c_contiguous and r1.flags.c_contiguous
    np.testing.assert_array_equal(o0, keep)
    o1[...] = 7.0
    assert not np.any(env.observe() == 7.0)


@settings(max_examples=30, deadline=None)
@given(st.lists(st.floats(-1.0, 1.0), min_size=6, max_size=6), st.lists(st.floats(0, 1), min_size=15, max_size=15))
def test_contact_forces_conserve_momentum(coords: list[float], acts: list[float]) -> None:
    """Agent-agent contact forces are pairwise opposite: the total velocity change equals the action part."""
    env = make_vec_env("navigation", 1, seed=0)
    env.reset()
    pos = env.get_state().positions.copy()
    pos[0, :3] = np.asarray(coords).reshape(3, 2)
    d = np.linalg.norm(pos[0, :3, None] - pos[0, None, :3], axis=-1) + np.eye(3)
    assume(d.min() > 1e-6)  # MPE divides by the centre distance (no guard for coincident agents)
    env.set_state(replace(env.get_state(), positions=pos, velocities=np.zeros((1, 3, 2))))
    a = np.asarray(acts, np.float32).reshape(1, 3, 5)
    env.step(a)
    v = env.get_state().velocities[0]
    a64 = a.astype(np.float64)
    u = 0.5 * np.stack([a64[0, :, 1] - a64[0, :, 2], a64[0, :, 3] - a64[0, :, 4]], axis=1)
    np.testing.assert_allclose(v.sum(axis=0), u.sum(axis=0), atol=1e-9)


def test_pettingzoo_convention_obstacle_cost_is_local() -> None:
    sched = Schedule((1,), (Phase(0), Phase(1, positions=((0.0, 0.0),))))
    env = make_vec_env("navigation", 1, seed=0, convention="pettingzoo", schedule=sched)
    env.reset(0)
    pos = env.get_state().positions.copy()
    pos[0, :3] = [(0.1, 0.0), (2.0, 2.0), (-2.0, -2.0)]
    _set(env, positions=pos)
    free = env.evaluate()[1]
    env.reset(1)
    pos1 = env.get_state().positions.copy()
    pos1[0, :6] = pos[0, :6]
    _set(env, positions=pos1)
    np.testing.assert_allclose(env.evaluate()[1] - free, [[-0.5, 0.0, 0.0]], atol=1e-6)
