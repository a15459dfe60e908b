"""The change kinds made to break a stale policy (action maps, sensor offsets, message and goal permutations),
each checked at the world level by hand, as ``test_change_kinds.py`` checks the dynamics kinds.

One mpe step from rest: ``v = accel · M u · dt / m`` with ``u = (a1 − a2, a3 − a4)``, dt = 0.1, accel 5, m 1.
"""

from __future__ import annotations

import pickle

import numpy as np
import pytest

from macph.envs import make_vec_env
from macph.envs.reference import RandomPolicy, ScriptedCommunication, ScriptedNavigation, evaluate
from macph.envs.scenarios import LANDMARK_COLORS
from macph.envs.schedule import ACTION_MAPS, Phase, Schedule

from .test_change_kinds import FAR, RIGHT, RIGHT_UP, _env, _place, _push

STEP = 5.0 * 0.1  # speed after one full push from rest


@pytest.mark.parametrize(
    "name, move, expected",
    [
        ("identity", RIGHT, (STEP, 0.0)),
        ("rot90", RIGHT, (0.0, STEP)),  # right turns counter-clockwise into up
        ("rot180", RIGHT, (-STEP, 0.0)),
        ("rot270", RIGHT, (0.0, -STEP)),
        ("mirror_x", RIGHT_UP, (-STEP, STEP)),
        ("mirror_y", RIGHT_UP, (STEP, -STEP)),
        ("rot90", RIGHT_UP, (-STEP, STEP)),  # (1, 1) -> (-1, 1)
    ],
)
@pytest.mark.parametrize("convention", ["mpe", "pettingzoo"])
def test_an_action_map_moves_the_agent_where_the_map_sends_the_push(name, move, expected, convention) -> None:
    env = _env(Phase(action_map=name), convention=convention)
    _place(env, FAR)
    push = list(move)
    if convention == "pettingzoo":  # mpe2's signs: u = (a2 − a1, a4 − a3)
        push = [move[0], move[2], move[1], move[4], move[3]]
    env.step(_push(env, push))
    np.testing.assert_allclose(env.world.vel[0], [expected] * 3, rtol=0, atol=1e-12)


def test_per_agent_action_maps_turn_each_agent_by_its_own_map() -> None:
    env = _env(Phase(action_map=("identity", "rot90", "rot180")))
    _place(env, FAR)
    env.step(_push(env, RIGHT))
    np.testing.assert_allclose(env.world.vel[0], [[STEP, 0.0], [0.0, STEP], [-STEP, 0.0]], rtol=0, atol=1e-12)


def test_an_action_map_leaves_contact_forces_alone() -> None:
    """Two overlapping agents with no action: the contact pushes them apart along x whatever the map."""
    touching = np.array([[-0.1, 0.0], [0.1, 0.0], [0.8, 0.8]])
    vel = {}
    for name in ("identity", "rot90"):
        env = _env(Phase(action_map=name))
        _place(env, touching)
        env.step(_push(env, [1.0, 0.0, 0.0, 0.0, 0.0]))
        vel[name] = env.world.vel[0].copy()
    np.testing.assert_array_equal(vel["identity"], vel["rot90"])
    assert vel["identity"][0, 0] < 0 < vel["identity"][1, 0] and vel["identity"][0, 1] == 0.0


def test_action_maps_are_the_rotations_and_mirrors_they_are_named() -> None:
    for m in ACTION_MAPS.values():
        M = np.asarray(m)
        np.testing.assert_array_equal(M @ M.T, np.eye(2))  # orthogonal: the scripted policy inverts by M^T
    np.testing.assert_array_equal(np.asarray(ACTION_MAPS["rot90"]) @ [1, 0], [0, 1])
    assert np.linalg.det(np.asarray(ACTION_MAPS["mirror_x"])) == -1.0


@pytest.mark.parametrize("scenario", ["navigation", "communication"])
def test_a_landmark_offset_moves_only_the_observed_landmarks(scenario: str) -> None:
    base, shifted = _env(Phase(), scenario), _env(Phase(landmark_obs_offset=(0.5, -0.25)), scenario)
    ob, os_ = base.reset(3), shifted.reset(3)
    L = base.world.L
    lm = slice(2, 2 + 2 * L) if scenario == "communication" else slice(4, 4 + 2 * L)
    # observation: every landmark's (x, y) offset gains (0.5, -0.25); nothing else moves
    np.testing.assert_allclose(os_[..., lm] - ob[..., lm], np.tile([0.5, -0.25], L) + 0 * ob[..., lm], atol=1e-6)
    rest = np.ones(ob.shape[-1], bool)
    rest[lm] = False
    np.testing.assert_array_equal(os_[..., rest], ob[..., rest])
    # the world and its rewards are untouched
    np.testing.assert_array_equal(shifted.world.pos, base.world.pos)
    act = np.random.default_rng(0).random((base.num_worlds, base.n_agents, base.act_dim), dtype=np.float32)
    (_, rb, _), (_, rs, _) = base.step(act), shifted.step(act)
    np.testing.assert_array_equal(rb, rs)


PERM = (3, 0, 1, 2, 4, 5, 6, 7, 8, 9)


def test_a_permuted_message_arrives_permuted() -> None:
    env = _env(Phase(message_permutation=PERM), "communication")
    env.reset(0)
    for said in range(10):
        act = np.zeros((env.num_worlds, 2, env.act_dim), np.float32)
        act[:, 0, 5 + said] = 1.0  # agent 0 says symbol `said`; agent 1 says nothing
        obs, _, _ = env.step(act)
        heard = obs[:, 1, -10:]  # agent 1's observation ends with its partner's comm
        expected = np.zeros(10)
        expected[PERM[said]] = 1.0  # heard[p[s]] = said[s]
        np.testing.assert_array_equal(heard, [expected] * env.num_worlds)
        np.testing.assert_array_equal(obs[:, 0, -10:], 0.0)  # agent 0 hears silence
        np.testing.assert_array_equal(env.world.comm[:, 0], act[:, 0, 5:])  # what is said is unchanged


def test_a_goal_permutation_changes_the_colour_that_names_a_goal_not_the_goal() -> None:
    gp = (1, 2, 0)  # colour c names landmark gp[c]
    base, perm = _env(Phase(), "communication", worlds=64), _env(Phase(goal_permutation=gp), "communication", worlds=64)
    ob, op = base.reset(5), perm.reset(5)
    np.testing.assert_array_equal(perm.scenario.goal, base.scenario.goal)  # the same goals drawn
    colour = slice(8, 11)
    for w in range(64):
        for i in range(2):
            g = base.scenario.goal[w, i]
            np.testing.assert_allclose(ob[w, i, colour], LANDMARK_COLORS[g])
            c = gp.index(g)  # the colour whose landmark is g
            np.testing.assert_allclose(op[w, i, colour], LANDMARK_COLORS[c])
            assert gp[c] == g
    act = np.random.default_rng(1).random((64, 2, 15), dtype=np.float32)
    np.testing.assert_array_equal(base.step(act)[1], perm.step(act)[1])  # rewarded on the same goals


def test_the_new_kinds_are_checked_and_round_trip() -> None:
    for kwargs, needle in (
        ({"action_map": "rot45"}, "action_map"),
        ({"action_map": ()}, "action_map"),
        ({"action_map": ("rot90", 3)}, "action_map"),
        ({"landmark_obs_offset": (1.0,)}, "landmark_obs_offset"),
        ({"landmark_obs_offset": (float("inf"), 0.0)}, "landmark_obs_offset"),
        ({"message_permutation": (0, 0, 1)}, "permutation"),
        ({"message_permutation": (1, 2)}, "permutation"),
        ({"goal_permutation": "012"}, "permutation"),
        ({"goal_permutation": (True, False)}, "permutation"),
    ):
        with pytest.raises(ValueError, match=needle):
            Phase(**kwargs)
    p = Phase(action_map=["rot90", "identity", "mirror_x"], landmark_obs_offset=[1, 2], goal_permutation=[2, 0, 1])
    assert p.action_map == ("rot90", "identity", "mirror_x") and p.landmark_obs_offset == (1.0, 2.0)
    assert Phase.from_dict(p.to_dict()) == p and hash(p) == hash(Phase.from_dict(p.to_dict()))
    assert pickle.loads(pickle.dumps(p)) == p


def test_the_new_kinds_that_do_not_fit_the_scenario_are_refused() -> None:
    with pytest.raises(ValueError, match="action_map gives 2 per-agent maps, but navigation has 3 agents"):
        _env(Phase(action_map=("rot90", "rot90")))
    with pytest.raises(ValueError, match="message_permutation is for the communication scenario"):
        _env(Phase(message_permutation=tuple(range(10))))
    with pytest.raises(ValueError, match="goal_permutation is for the communication scenario"):
        _env(Phase(goal_permutation=(0, 1, 2)))
    with pytest.raises(ValueError, match="must permute the 10 say slots"):
        _env(Phase(message_permutation=(1, 0)), "communication")
    with pytest.raises(ValueError, match="must permute the 3 landmarks"):
        _env(Phase(goal_permutation=(1, 0)), "communication")


def test_a_world_changed_by_the_new_kinds_is_bit_identical_once_back_in_the_paper_world() -> None:
    changed = Phase(
        action_map="rot90", landmark_obs_offset=(0.3, 0.3), message_permutation=PERM, goal_permutation=(2, 1, 0)
    )
    a = make_vec_env("communication-ns", 4, seed=2, schedule=Schedule((1, 2), (Phase(), changed, Phase())))
    b = make_vec_env("communication", 4, seed=2)
    acts = np.random.default_rng(0).random((3, 25, 4, 2, 15), dtype=np.float32)
    for ep in range(3):
        oa, ob = a.reset(ep), b.reset(ep)
        for t in range(25):
            (oa, ra, _), (ob, rb, _) = a.step(acts[ep, t]), b.step(acts[ep, t])
            if ep != 1:
                np.testing.assert_array_equal(oa, ob)
                np.testing.assert_array_equal(ra, rb)
            else:
                assert not np.array_equal(oa, ob)


@pytest.mark.parametrize(
    "scenario, phase",
    [
        ("navigation", Phase(action_map="rot90")),
        ("navigation", Phase(action_map="mirror_x")),
        ("navigation", Phase(landmark_obs_offset=(0.5, 0.5))),
        ("communication", Phase(action_map="rot180")),
        ("communication", Phase(landmark_obs_offset=(0.5, 0.5))),
        ("communication", Phase(message_permutation=PERM)),
        ("communication", Phase(goal_permutation=(1, 2, 0))),
    ],
)
def test_the_scripted_references_know_the_hidden_change(scenario: str, phase: Phase) -> None:
    """A scripted reference told the phase's hidden parameters scores as in the paper's world (the same
    episodes), far above random: the changed phase stays solvable and the reference stays its ceiling."""
    cls = ScriptedNavigation if scenario == "navigation" else ScriptedCommunication
    paper = evaluate(cls(), scenario, 200, seed=3)["mean"]
    changed = evaluate(cls(), scenario, 200, seed=3, schedule=Schedule.stationary(phase))["mean"]
    rand = evaluate(RandomPolicy(3), scenario, 200, seed=3, schedule=Schedule.stationary(phase))["mean"]
    assert abs(changed - paper) < 0.05 * abs(paper - rand), (paper, changed, rand)
