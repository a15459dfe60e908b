"""``mpe`` convention physics against hand-computed MPE rules (facts sheet §1)."""

from __future__ import annotations

import math
from dataclasses import replace

import numpy as np

from macph.envs import Phase, Schedule, make_vec_env


def _nav(n_worlds: int = 1, convention: str = "mpe", schedule: Schedule | None = None, T: int = 25):
    env = make_vec_env("navigation", n_worlds, seed=0, convention=convention, schedule=schedule, episode_length=T)
    env.reset()
    return env


def _place(env, agents, landmarks=None, vel=None) -> None:  # noqa: ANN001
    st = env.get_state()
    pos = st.positions.copy()
    pos[:, : len(agents)] = np.asarray(agents, dtype=np.float64)
    if landmarks is not None:
        pos[:, env.n_agents : env.n_agents + len(landmarks)] = np.asarray(landmarks, dtype=np.float64)
    v = st.velocities.copy() if vel is None else np.broadcast_to(np.asarray(vel, np.float64), st.velocities.shape)
    env.set_state(replace(st, positions=pos, velocities=v.copy(), step=0))


def _act(env, per_agent) -> np.ndarray:  # noqa: ANN001
    a = np.zeros((env.num_worlds, env.n_agents, env.act_dim), np.float32)
    if len(per_agent):
        a[:, : len(per_agent)] = np.asarray(per_agent, np.float32)
    return a


FAR = [(-5.0, -5.0), (-5.0, 0.0), (-5.0, 5.0)]
PUSH_X = [0, 1, 0, 0, 0]  # mpe: u_x = a1 - a2 = +1, times sensitivity 5


def test_terminal_speed_is_two_under_full_push() -> None:
    env = _nav(T=200)
    _place(env, FAR, vel=0.0)
    act = _act(env, [PUSH_X] * 3)
    for _ in range(80):
        env.step(act)
    v = env.get_state().velocities[0]
    np.testing.assert_allclose(v[:, 0], 2.0, atol=1e-6)
    np.testing.assert_allclose(v[:, 1], 0.0, atol=1e-12)
    # Velocity after n steps from rest: 2 (1 - 0.75^n); position moves with the new velocity.
    env2 = _nav(T=200)
    _place(env2, FAR, vel=0.0)
    env2.step(_act(env2, [PUSH_X] * 3))
    st = env2.get_state()
    np.testing.assert_allclose(st.velocities[0, :, 0], 0.5)
    np.testing.assert_allclose(st.positions[0, :3, 0], -5.0 + 0.05)


def test_pettingzoo_convention_moves_with_old_velocity_and_flipped_signs() -> None:
    env = _nav(convention="pettingzoo")
    _place(env, FAR, vel=0.0)
    env.step(_act(env, [PUSH_X] * 3))  # pettingzoo: u_x = a2 - a1 = -1
    st = env.get_state()
    np.testing.assert_allclose(st.velocities[0, :, 0], -0.5)
    np.testing.assert_allclose(st.positions[0, :3, 0], -5.0)  # old velocity was zero


def test_agent_pushing_into_obstacle_settles_about_005_inside() -> None:
    sched = Schedule.stationary(Phase(1, radius=0.2, positions=((0.0, 0.0),)))
    env = _nav(schedule=sched, T=300)
    _place(env, [(-1.0, 0.0), (-5.0, 4.0), (-5.0, -4.0)], vel=0.0)
    act = _act(env, [PUSH_X])
    xs = []
    for _ in range(250):
        env.step(act)
        xs.append(env.get_state().positions[0, 0, 0])
    d_min = 0.15 + 0.2
    penetration = d_min - abs(xs[-1])
    assert abs(penetration - 0.05) < 2e-3, penetration
    # Arriving at full speed it overshoots deeper first (about 0.18 in MPE).
    overshoot = d_min - min(abs(x) for x in xs)
    assert 0.12 < overshoot < 0.25, overshoot
    np.testing.assert_allclose(env.get_state().obstacle_positions[0], 0.0)  # immovable


def test_collision_forces_are_symmetric() -> None:
    env = _nav()
    _place(env, [(0.1, 0.05), (-0.07, -0.02), (3.0, 3.0)], vel=0.0)
    env.step(_act(env, []))
    v = env.get_state().velocities[0]
    np.testing.assert_allclose(v[0], -v[1], atol=1e-12)
    assert np.linalg.norm(v[0]) > 0.1
    np.testing.assert_allclose(v[2], 0.0, atol=1e-12)
    # The force points along the line between the centres (a pushes away from b).
    d = np.array([0.17, 0.07])
    assert abs(v[0, 0] * d[1] - v[0, 1] * d[0]) < 1e-12
    assert v[0] @ d > 0


def _softplus_force(pa, pb, dmin, k=1e-3, c=100.0) -> np.ndarray:  # noqa: ANN001
    delta = np.asarray(pa) - np.asarray(pb)
    dist = math.hypot(*delta)
    pen = k * math.log1p(math.exp(-(dist - dmin) / k))
    return c * delta / dist * pen


def test_hand_computed_single_step() -> None:
    p = [(0.2, 0.1), (0.35, 0.3), (-0.8, 0.9)]
    v0 = np.array([[0.3, -0.2], [0.0, 0.4], [-1.0, 0.5]])
    a = np.array([[0.1, 0.6, 0.2, 0.3, 0.9], [0.5, 0.0, 0.7, 0.1, 0.1], [0.2, 0.2, 0.2, 0.2, 0.2]])
    a = a.astype(np.float32).astype(np.float64)  # the env receives float32 actions
    for convention in ("mpe", "pettingzoo"):
        env = _nav(convention=convention)
        _place(env, p, vel=v0)
        env.step(_act(env, a))
        st = env.get_state()
        f01 = _softplus_force(p[0], p[1], 0.3)
        f02 = _softplus_force(p[0], p[2], 0.3)
        f12 = _softplus_force(p[1], p[2], 0.3)
        contact = np.array([f01 + f02, -f01 + f12, -f02 - f12])
        s = 1.0 if convention == "mpe" else -1.0
        u = 5.0 * s * np.stack([a[:, 1] - a[:, 2], a[:, 3] - a[:, 4]], axis=1)
        v1 = 0.75 * v0 + 0.1 * (u + contact)
        p1 = np.asarray(p) + 0.1 * (v1 if convention == "mpe" else v0)
        np.testing.assert_allclose(st.velocities[0], v1, atol=1e-12)
        np.testing.assert_allclose(st.positions[0, :3], p1, atol=1e-12)
        assert st.step == 1


def test_landmarks_never_move_and_communication_agents_pass_through_each_other() -> None:
    env = make_vec_env("communication", 1, seed=0)
    env.reset()
    st = env.get_state()
    pos = st.positions.copy()
    pos[0, 0] = (0.0, 0.0)
    pos[0, 1] = (0.01, 0.0)
    env.set_state(replace(st, positions=pos))
    before = env.get_state().positions[0, 2:].copy()
    env.step(np.zeros((1, 2, 15), np.float32))
    after = env.get_state()
    np.testing.assert_allclose(after.velocities, 0.0)  # no agent-agent contact in communication
    np.testing.assert_array_equal(after.positions[0, 2:], before)


def test_obstacles_push_communication_agents() -> None:
    sched = Schedule.stationary(Phase(1, positions=((0.0, 0.0),)))
    env = make_vec_env("communication", 1, seed=0, schedule=sched)
    env.reset()
    st = env.get_state()
    pos = st.positions.copy()
    pos[0, 0] = (0.2, 0.0)  # inside the obstacle (d_min = 0.25)
    pos[0, 1] = (3.0, 3.0)
    env.set_state(replace(st, positions=pos))
    env.step(np.zeros((1, 2, 15), np.float32))
    v = env.get_state().velocities[0]
    assert v[0, 0] > 0.1 and abs(v[0, 1]) < 1e-12
    np.testing.assert_allclose(v[1], 0.0)
    # With obstacles_push_all=False communication agents pass through obstacles (cost still counts).
    sched2 = Schedule.stationary(Phase(1, positions=((0.0, 0.0),), obstacles_push_all=False))
    env2 = make_vec_env("communication", 1, seed=0, schedule=sched2)
    env2.reset()
    env2.set_state(replace(env2.get_state(), positions=pos))
    _, r = env2.evaluate()
    env2.step(np.zeros((1, 2, 15), np.float32))
    np.testing.assert_allclose(env2.get_state().velocities, 0.0)
    d2 = np.sum((pos[0, 1] - pos[0, 2 + env2.scenario.goal[0, 0]]) ** 2) + np.sum(
        (pos[0, 0] - pos[0, 2 + env2.scenario.goal[0, 1]]) ** 2
    )
    np.testing.assert_allclose(r[0], -(d2 + 1.0), rtol=1e-6)
