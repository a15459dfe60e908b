"""Change kinds of the built-in worlds (``Phase`` fields beyond obstacles), each checked by hand.

Every test puts the world into a hand-made state (agents far apart, so contact forces are ~1e-200)
and compares one step, or one episode, with what MPE's rules give on paper: dt = 0.1, velocity
``v <- (1 - damping) v + accel * u * dt / mass`` (``u = (a1 - a2, a3 - a4)``), then the speed cap, then
``x <- x + v dt`` (mpe convention; pettingzoo moves with the old velocity first).
"""

from __future__ import annotations

import pickle

import numpy as np
import pytest

from macph.envs import make_vec_env
from macph.envs.core import BatchedWorld
from macph.envs.schedule import Phase, Schedule

DT = 0.1
FAR = np.array([[-0.8, 0.0], [0.0, 0.8], [0.8, -0.4]])
"""Agent positions at least 0.9 apart (agents have radius 0.15)."""


def _env(phase: Phase, scenario: str = "navigation", convention: str = "mpe", worlds: int = 2):
    return make_vec_env(scenario, worlds, seed=0, convention=convention, schedule=Schedule.stationary(phase))


def _place(env, agents: np.ndarray, vel: np.ndarray | None = None) -> None:
    """Agents of every world at ``agents [N, 2]`` with velocities ``vel [N, 2]`` (zero by default)."""
    env.reset(0)
    st = env.get_state()
    pos = st.positions.copy()
    pos[:, : env.n_agents] = agents
    v = np.zeros_like(st.velocities) if vel is None else np.broadcast_to(vel, st.velocities.shape).copy()
    env.set_state(type(st)(**{**st.__dict__, "positions": pos, "velocities": v}))


def _push(env, move: list[float], agents: list[int] | None = None) -> np.ndarray:
    """Actions ``[W, N, act_dim]``: the soft move vector ``move`` for ``agents`` (default all), zeros elsewhere."""
    act = np.zeros((env.num_worlds, env.n_agents, env.act_dim), np.float32)
    for i in range(env.n_agents) if agents is None else agents:
        act[:, i, :5] = move
    return act


RIGHT = [0.0, 1.0, 0.0, 0.0, 0.0]
"""mpe convention: u = (a1 - a2, a3 - a4) = (1, 0)."""
RIGHT_UP = [0.0, 1.0, 0.0, 1.0, 0.0]
"""u = (1, 1)."""


@pytest.mark.parametrize("damping", [0.25, 0.0, 0.6, 1.0])
def test_damping_scales_the_velocity_by_one_minus_d_under_zero_action(damping: float) -> None:
    env = _env(Phase(damping=damping))
    v0 = np.array([[0.4, -0.2], [0.0, 1.0], [-0.3, 0.3]])
    _place(env, FAR, v0)
    env.step(_push(env, [1.0, 0.0, 0.0, 0.0, 0.0]))  # "no move" action
    np.testing.assert_allclose(env.world.vel[0], (1 - damping) * v0, rtol=0, atol=1e-12)
    np.testing.assert_allclose(env.world.pos[0, :3], FAR + (1 - damping) * v0 * DT, rtol=0, atol=1e-12)


def test_damping_in_the_pettingzoo_convention_moves_with_the_old_velocity() -> None:
    env = _env(Phase(damping=0.5), convention="pettingzoo")
    v0 = np.array([[0.4, -0.2], [0.0, 1.0], [-0.3, 0.3]])
    _place(env, FAR, v0)
    env.step(_push(env, [1.0, 0.0, 0.0, 0.0, 0.0]))
    np.testing.assert_allclose(env.world.vel[0], 0.5 * v0, rtol=0, atol=1e-12)
    np.testing.assert_allclose(env.world.pos[0, :3], FAR + v0 * DT, rtol=0, atol=1e-12)


@pytest.mark.parametrize("accel, mass", [(5.0, 1.0), (2.0, 1.0), (5.0, 2.0), (3.0, 4.0), (0.0, 1.0)])
def test_accel_and_mass_set_the_velocity_change_of_a_full_push(accel: float, mass: float) -> None:
    env = _env(Phase(accel=accel, mass=mass))
    _place(env, FAR)
    env.step(_push(env, RIGHT))
    v = accel * DT / mass  # from rest: v = accel * u * dt / m, u = (1, 0)
    np.testing.assert_allclose(env.world.vel[0], [[v, 0.0]] * 3, rtol=1e-12, atol=1e-12)
    np.testing.assert_allclose(env.world.pos[0, :3], FAR + [v * DT, 0.0], rtol=1e-12, atol=1e-12)


def test_mass_also_divides_contact_forces() -> None:
    """Two overlapping agents push each other apart; with mass m the push is 1/m of the unit-mass push."""
    touching = np.array([[0.0, 0.0], [0.2, 0.0], [0.8, 0.8]])  # agents 0 and 1 overlap by 0.1
    pushes = []
    for mass in (1.0, 4.0):
        env = _env(Phase(mass=mass))
        _place(env, touching)
        env.step(_push(env, [1.0, 0.0, 0.0, 0.0, 0.0]))
        pushes.append(env.world.vel[0, 0, 0])
    # softplus(0.1 / 1e-3) * 1e-3 = 0.1 of penetration, times contact_force 100 and dt: 1 to the left
    assert pushes[0] == pytest.approx(-1.0, rel=1e-9)
    assert pushes[1] == pytest.approx(pushes[0] / 4.0, rel=1e-12)


@pytest.mark.parametrize("convention", ["mpe", "pettingzoo"])
def test_per_agent_masses_scale_each_agents_push(convention: str) -> None:
    masses = (1.0, 2.0, 4.0)
    env = _env(Phase(mass=masses), convention=convention)
    _place(env, FAR)
    env.step(_push(env, RIGHT if convention == "mpe" else [0.0, 0.0, 1.0, 0.0, 0.0]))
    expected = [[5.0 * DT / m, 0.0] for m in masses]  # accel 5, u = (1, 0), from rest
    np.testing.assert_allclose(env.world.vel[0], expected, rtol=1e-6, atol=1e-12)
    # equal per-agent masses step exactly as the one mass
    one, each = _env(Phase(mass=2.0)), _env(Phase(mass=[2.0, 2.0, 2.0]))
    for e in (one, each):
        _place(e, FAR)
        e.step(_push(e, RIGHT_UP))
    np.testing.assert_array_equal(one.world.vel, each.world.vel)


def test_per_agent_masses_divide_contact_forces_by_each_mass() -> None:
    touching = np.array([[0.0, 0.0], [0.2, 0.0], [0.8, 0.8]])  # agents 0 and 1 overlap by 0.1
    env = _env(Phase(mass=(1.0, 4.0, 1.0)))
    _place(env, touching)
    env.step(_push(env, [1.0, 0.0, 0.0, 0.0, 0.0]))
    assert env.world.vel[0, 0, 0] == pytest.approx(-1.0, rel=1e-9)  # as with unit mass
    assert env.world.vel[0, 1, 0] == pytest.approx(0.25, rel=1e-9)  # the equal and opposite force, / 4


def test_max_speed_caps_the_speed_along_the_velocity() -> None:
    env = _env(Phase(max_speed=0.3))
    _place(env, FAR)
    env.step(_push(env, RIGHT_UP))  # uncapped: (0.5, 0.5), speed 0.707
    np.testing.assert_allclose(env.world.vel[0], [[0.3 / np.sqrt(2)] * 2] * 3, rtol=1e-12)
    np.testing.assert_allclose(env.world.pos[0, :3], FAR + 0.3 / np.sqrt(2) * DT, rtol=1e-12)  # moves capped
    for _ in range(20):  # under a full push the speed stays at the cap (uncapped it approaches 2)
        env.step(_push(env, RIGHT))
    speed = np.hypot(*env.world.vel.transpose(2, 0, 1))
    np.testing.assert_allclose(speed, 0.3, rtol=1e-12)
    slow = _env(Phase(max_speed=1.0))  # a speed under the cap is untouched
    _place(slow, FAR)
    slow.step(_push(slow, RIGHT))
    np.testing.assert_allclose(slow.world.vel[0, :, 0], 0.5, rtol=1e-12)


def test_max_speed_in_the_pettingzoo_convention_caps_after_the_move() -> None:
    env = _env(Phase(max_speed=0.3), convention="pettingzoo")
    v0 = np.array([[1.0, 0.0]] * 3)
    _place(env, FAR, v0)
    env.step(_push(env, [1.0, 0.0, 0.0, 0.0, 0.0]))
    np.testing.assert_allclose(env.world.pos[0, :3], FAR + v0 * DT, rtol=0, atol=1e-12)  # the old velocity
    np.testing.assert_allclose(env.world.vel[0], [[0.3, 0.0]] * 3, rtol=1e-12)  # 0.75 damped, then capped


def test_a_disabled_agent_does_not_move_under_a_large_action_but_observes_and_is_rewarded() -> None:
    env = _env(Phase(disabled_agents=(1,)))
    _place(env, FAR)
    start = env.world.pos[0, :3].copy()
    for _ in range(env.episode_length):
        obs, rew, _ = env.step(_push(env, RIGHT))
    pos = env.world.pos[0, :3]
    np.testing.assert_allclose(pos[1], start[1], rtol=0, atol=1e-12)  # agent 1 stayed put
    assert (pos[[0, 2], 0] - start[[0, 2], 0] > 3.0).all()  # the others went far to the right
    # it observes as usual: its own position, and the others relative to it
    np.testing.assert_allclose(obs[0, 1, 2:4], pos[1], atol=1e-6)
    np.testing.assert_allclose(obs[0, 1, 10:12], pos[0] - pos[1], atol=1e-5)
    # and it is rewarded as usual: the team reward -N * sum_l min_a dist (nobody touches anybody)
    lm = env.world.pos[0, 3:6]
    g = np.linalg.norm(lm[:, None] - pos[None], axis=-1).min(axis=1).sum()
    np.testing.assert_allclose(rew[0], -3 * g, rtol=1e-5)


def test_a_disabled_speaker_says_nothing() -> None:
    env = _env(Phase(disabled_agents=(0,)), scenario="communication")
    env.reset(0)
    act = np.zeros((2, 2, 15), np.float32)
    act[:, :, 5 + 3] = 1.0  # both say "3"
    act[:, :, 1] = 1.0  # and push right
    start = env.world.pos[:, :2].copy()
    obs, _, _ = env.step(act)
    np.testing.assert_array_equal(env.world.comm[:, 0], 0.0)
    np.testing.assert_array_equal(env.world.comm[:, 1], act[:, 1, 5:])
    np.testing.assert_array_equal(obs[:, 1, 11:], 0.0)  # agent 1 hears nothing from agent 0
    np.testing.assert_array_equal(obs[:, 0, 11:], act[:, 1, 5:])  # agent 0 still hears agent 1
    np.testing.assert_array_equal(env.world.pos[:, 0], start[:, 0])  # agent 0 did not move
    np.testing.assert_allclose(env.world.pos[:, 1], start[:, 1] + [0.05, 0.0], rtol=1e-12)


def test_landmarks_are_drawn_in_the_phases_area_from_the_same_draws() -> None:
    base = make_vec_env("navigation", 50, seed=3)
    moved = make_vec_env(
        "navigation", 50, seed=3, schedule=Schedule.stationary(Phase(landmark_range=0.1, landmark_offset=(2.0, -3.0)))
    )
    for ep in range(5):
        base.reset(ep)
        moved.reset(ep)
        lm, lm0 = moved.world.pos[:, 3:6], base.world.pos[:, 3:6]
        assert (np.abs(lm - [2.0, -3.0]) <= 0.1).all()
        np.testing.assert_allclose(lm, [2.0, -3.0] + 0.1 * lm0, rtol=0, atol=1e-12)  # offset + range * u
        np.testing.assert_array_equal(moved.world.pos[:, :3], base.world.pos[:, :3])  # agents as before
    wide = make_vec_env("communication", 200, seed=1, schedule=Schedule.stationary(Phase(landmark_range=3.0)))
    wide.reset(0)
    lm = wide.world.pos[:, 2:5]
    assert np.abs(lm).max() <= 3.0 and np.abs(lm).max() > 2.5 and np.abs(wide.world.pos[:, :2]).max() <= 1.0


@pytest.mark.parametrize("convention", ["mpe", "pettingzoo"])
def test_collision_penalty_scales_the_collision_term(convention: str) -> None:
    """Agents 0 and 1 touch: the collision term is 2 * c of the team reward (mpe: 1 for each side), and
    -local_ratio * c of each touching agent's reward (pettingzoo); the distance term is unchanged."""
    touching = np.array([[0.0, 0.0], [0.2, 0.0], [0.8, 0.8]])
    rewards = {}
    for c in (0.0, 1.0, 3.0):
        env = _env(Phase(collision_penalty=c), convention=convention)
        _place(env, touching)
        rewards[c] = env.evaluate()[1][0].astype(np.float64)
    if convention == "mpe":
        np.testing.assert_allclose(rewards[1.0], rewards[0.0] - 2.0, rtol=1e-6)
        np.testing.assert_allclose(rewards[3.0], rewards[0.0] - 6.0, rtol=1e-6)
    else:
        np.testing.assert_allclose(rewards[3.0] - rewards[0.0], [-1.5, -1.5, 0.0], atol=1e-6)  # local_ratio 0.5
        np.testing.assert_allclose(rewards[1.0] - rewards[0.0], [-0.5, -0.5, 0.0], atol=1e-6)


def test_back_in_a_default_phase_the_world_is_bit_identical_to_one_never_changed() -> None:
    changed = Phase(
        damping=0.5,
        mass=2.0,
        accel=3.0,
        max_speed=0.1,
        disabled_agents=(0, 2),
        landmark_range=0.3,
        landmark_offset=(1.0, 1.0),
        collision_penalty=5.0,
    )
    a = make_vec_env("navigation-ns", 4, seed=2, schedule=Schedule((1, 2), (Phase(), changed, Phase())))
    b = make_vec_env("navigation", 4, seed=2)
    rng = np.random.default_rng(0)
    acts = rng.random((3, 25, 4, 3, 5), dtype=np.float32)
    for ep in range(3):
        oa, ob = a.reset(ep), b.reset(ep)
        if ep != 1:
            np.testing.assert_array_equal(oa, ob)
        for t in range(25):
            (oa, ra, _), (ob, rb, _) = a.step(acts[ep, t]), b.step(acts[ep, t])
            if ep != 1:
                np.testing.assert_array_equal(oa, ob)
                np.testing.assert_array_equal(ra, rb)
    assert a.phase_index == 2


def test_a_world_pickled_before_the_change_kinds_steps_as_before() -> None:
    """A checkpoint written before these fields existed holds a world without them: MPE's values are used."""
    env = make_vec_env("navigation", 3, seed=1)
    env.reset(0)
    state = env.world.__getstate__()
    for name in ("damping", "_keep", "sensitivity", "max_speed", "disabled", "_disabled_idx", "_act_scale"):
        state.pop(name)
    for name in ("collision_penalty", "landmark_range", "landmark_offset"):
        state.pop(name)
    old = BatchedWorld.__new__(BatchedWorld)
    old.__setstate__(pickle.loads(pickle.dumps(state)))
    act = np.random.default_rng(0).random((3, 3, 5))
    old.step(act, None)
    env.world.step(act, None)
    np.testing.assert_array_equal(old.pos, env.world.pos)
    np.testing.assert_array_equal(old.vel, env.world.vel)


def test_phase_fields_are_checked_and_round_trip() -> None:
    for kwargs, needle in (
        ({"damping": 1.5}, "damping"),
        ({"damping": -0.1}, "damping"),
        ({"mass": 0.0}, "mass"),
        ({"mass": (1.0, -1.0, 1.0)}, "mass"),
        ({"mass": ()}, "mass"),
        ({"mass": "1"}, "mass"),
        ({"accel": -1.0}, "accel"),
        ({"accel": float("nan")}, "accel"),
        ({"max_speed": 0.0}, "max_speed"),
        ({"max_speed": True}, "max_speed"),
        ({"landmark_range": -1.0}, "landmark_range"),
        ({"landmark_offset": (1.0,)}, "landmark_offset"),
        ({"landmark_offset": "ab"}, "landmark_offset"),
        ({"collision_penalty": -1.0}, "collision_penalty"),
        ({"disabled_agents": (0, 0)}, "twice"),
        ({"disabled_agents": (-1,)}, "disabled_agents"),
        ({"disabled_agents": 1}, "disabled_agents"),
    ):
        with pytest.raises(ValueError, match=needle):
            Phase(**kwargs)
    p = Phase(2, max_speed=0.5, landmark_offset=[1, 2], disabled_agents=[2, 0], collision_penalty=2)
    assert p.landmark_offset == (1.0, 2.0) and p.disabled_agents == (0, 2)
    assert Phase.from_dict(p.to_dict()) == p and hash(p) == hash(Phase.from_dict(p.to_dict()))
    s = Schedule((3,), (Phase(), p))
    assert Schedule.from_dict(s.to_dict()) == s
    heavy = Phase(mass=[1, 2.5, 3])
    assert heavy.mass == (1.0, 2.5, 3.0) and heavy.to_dict()["mass"] == [1.0, 2.5, 3.0]
    assert Phase.from_dict(heavy.to_dict()) == heavy and Phase().to_dict()["mass"] == 1.0


def test_phases_that_do_not_fit_the_scenario_are_refused() -> None:
    with pytest.raises(ValueError, match=r"disabled_agents \[3\] names agent\(s\) \[3\]"):
        _env(Phase(disabled_agents=(3,)))
    with pytest.raises(ValueError, match="never collide"):
        _env(Phase(collision_penalty=2.0), scenario="communication")
    make_vec_env("navigation", 1, 0, n_agents=4, schedule=Schedule.stationary(Phase(disabled_agents=(3,))))
    with pytest.raises(ValueError, match="mass gives 2 per-agent values, but navigation has 3 agents"):
        _env(Phase(mass=(1.0, 2.0)))
