"""Scripted reference policies (macph.envs.reference): hand-checkable facts, each test fast."""

import itertools
import json
import math
from pathlib import Path

import numpy as np
import pytest

from macph.envs import make_vec_env
from macph.envs.reference import (
    NoopPolicy,
    OracleCommunication,
    RandomPolicy,
    ScriptedCommunication,
    ScriptedNavigation,
    assign_landmarks,
    evaluate,
    force_to_action,
    mean_ci,
    normalised_score,
    pd_force,
    rollout,
)

RESULTS = Path(__file__).resolve().parents[2] / "results" / "references" / "references.json"


def _brute_force(cost):
    W, N, L = cost.shape
    best = np.empty((W, N), dtype=np.int64)
    for w in range(W):
        perms = list(itertools.permutations(range(L), N))
        totals = [sum(cost[w, a, p[a]] for a in range(N)) for p in perms]
        best[w] = perms[int(np.argmin(totals))]
    return best


@pytest.mark.parametrize("N,L", [(2, 2), (3, 3), (4, 4), (2, 4)])
def test_assignment_is_the_brute_force_minimum(N, L):
    cost = np.random.default_rng(N * 10 + L).random((40, N, L))
    got = assign_landmarks(cost)
    want = _brute_force(cost)
    total = lambda a: np.take_along_axis(cost, a[..., None], axis=2)[..., 0].sum(axis=1)  # noqa: E731
    np.testing.assert_allclose(total(got), total(want))
    assert all(len(set(row)) == N for row in got.tolist())  # distinct landmarks


def test_assignment_hand_case_and_scipy_path():
    # Agent 0 is nearest landmark 0 but the total is smaller with the crossing 0->1, 1->0.
    cost = np.array([[[1.0, 1.1], [0.2, 5.0]]])
    np.testing.assert_array_equal(assign_landmarks(cost), [[1, 0]])
    # 8 landmarks goes through scipy's linear_sum_assignment: same optimum as enumeration.
    cost8 = np.random.default_rng(3).random((2, 8, 8))
    got = assign_landmarks(cost8)
    rows = np.arange(8)
    for w in range(2):
        best = min(cost8[w, rows, list(p)].sum() for p in itertools.permutations(range(8)))
        assert math.isclose(cost8[w, rows, got[w]].sum(), best)


def test_pd_at_target_and_at_rest_is_zero_force():
    u = pd_force(np.zeros((4, 3, 2)), np.zeros((4, 3, 2)), 18.0, 1.75)
    np.testing.assert_array_equal(u, 0.0)
    np.testing.assert_array_equal(force_to_action(u, 1.0, "simplex"), np.broadcast_to([1.0, 0, 0, 0, 0], (4, 3, 5)))
    np.testing.assert_array_equal(force_to_action(u, -1.0, "box"), 0.0)


def test_force_to_action_saturates_in_direction_and_follows_the_sign():
    u = np.array([[3.0, -1.0], [0.2, 0.1]])
    a = force_to_action(u, 1.0, "simplex")
    np.testing.assert_allclose(a, [[0.0, 0.75, 0.0, 0.0, 0.25], [0.7, 0.2, 0.0, 0.1, 0.0]])
    np.testing.assert_allclose(a.sum(axis=1), 1.0)
    b = force_to_action(u, -1.0, "box")  # pettingzoo: u_x = a2 - a1
    np.testing.assert_allclose(b, [[0.0, 0.0, 1.0, 1 / 3, 0.0], [0.0, 0.0, 0.2, 0.0, 0.1]])
    assert np.all((a >= 0) & (a <= 1)) and np.all((b >= 0) & (b <= 1))


def test_agents_resting_on_their_landmarks_get_no_force_and_stay():
    env = make_vec_env("navigation", 4, 0)
    env.reset(0)
    s = env.get_state()
    s.positions[:, :3] = s.positions[:, [5, 3, 4]]  # agent a on landmark (2, 0, 1)[a], at rest
    s.velocities[...] = 0.0
    env.set_state(s)
    pol = ScriptedNavigation()
    pol.reset(env)
    np.testing.assert_array_equal(pol.assignment, np.tile([2, 0, 1], (4, 1)))
    act = pol.act(env)
    np.testing.assert_allclose(act @ env.world.act_to_force, 0.0)
    before = env.world.pos[:, :3].copy()
    env.step(act)
    # Only contact pushes can move them (two landmarks closer than 0.3): none in these worlds.
    np.testing.assert_allclose(env.world.pos[:, :3], before)


@pytest.mark.parametrize("convention", ["mpe", "pettingzoo"])
def test_scripted_force_points_at_the_assigned_landmark(convention):
    env = make_vec_env("navigation", 50, 1, convention=convention)
    env.reset(0)
    pol = ScriptedNavigation()
    pol.reset(env)
    force = pol.act(env) @ env.world.act_to_force  # [W, N, 2], agents start at rest
    N = env.n_agents
    target = np.take_along_axis(env.world.pos[:, N:], pol.assignment[..., None], axis=1)
    delta = target - env.world.pos[:, :N]
    cos = (force * delta).sum(-1) / (np.linalg.norm(force, axis=-1) * np.linalg.norm(delta, axis=-1))
    np.testing.assert_allclose(cos, 1.0, atol=1e-5)


def test_scripted_navigation_beats_random_by_a_wide_margin():
    s = evaluate(ScriptedNavigation(), "navigation", 200, 5)
    r = evaluate(RandomPolicy(5), "navigation", 200, 5)
    assert s["mean"] > r["mean"] + 60  # about -35 against -150
    assert s["ci_low"] > r["ci_high"]


def test_communication_says_the_partners_goal_and_the_listener_follows_it():
    env = make_vec_env("communication", 64, 3)
    obs = env.reset(0)
    pol, oracle = ScriptedCommunication(), OracleCommunication()
    act = pol.act(env, obs)
    goal = env.scenario.goal  # goal[w, i]: landmark agent i's partner must reach
    np.testing.assert_array_equal(act[..., 5:], np.eye(10)[goal])
    obs, _, _ = env.step(act)
    # The listener now hears its partner: it goes for its own goal, as the oracle (from world state) does.
    heard = obs[..., 11:21]
    np.testing.assert_array_equal(heard, np.eye(10)[goal[:, ::-1]])
    a, b = pol.act(env, obs), oracle.act(env)
    np.testing.assert_allclose(a[..., :5] @ env.world.act_to_force, b[..., :5] @ env.world.act_to_force, atol=1e-4)


def test_oracle_is_at_least_as_good_as_scripted_communication():
    o = evaluate(OracleCommunication(), "communication", 200, 4)
    s = evaluate(ScriptedCommunication(), "communication", 200, 4)
    r = evaluate(RandomPolicy(4), "communication", 200, 4)
    assert o["mean"] >= s["mean"] > r["mean"] + 30


@pytest.mark.parametrize("scenario", ["navigation", "communication"])
def test_random_actions_lie_in_the_unit_interval(scenario):
    env = make_vec_env(scenario, 30, 0)
    env.reset(0)
    a = RandomPolicy(0).act(env)
    assert a.shape == (30, env.n_agents, env.act_dim) and a.dtype == np.float32
    assert np.all((a >= 0) & (a <= 1)) and a.std() > 0.2


def test_noop_return_is_25_times_the_initial_reward():
    # Communication agents do not collide, so with zero force nothing moves. (Navigation agents that
    # start overlapping are pushed apart by the contact force even under the no-op.)
    env = make_vec_env("communication", 20, 7)
    env.reset(0)
    _, r0 = env.evaluate()
    ret = rollout(NoopPolicy(), make_vec_env("communication", 20, 7), 0)
    np.testing.assert_allclose(ret, 25 * r0.mean(axis=1).astype(np.float64), rtol=1e-5)
    nav = make_vec_env("navigation", 200, 7)
    nav.reset(0)
    p0 = nav.world.pos[:, :3].copy()
    d = np.linalg.norm(p0[:, :, None] - p0[:, None], axis=-1)[:, [0, 0, 1], [1, 2, 2]]
    apart = (d > 0.3 + 0.05).all(axis=1)  # no pair within contact range (plus the softplus margin)
    for _ in range(25):
        nav.step(NoopPolicy().act(nav))
    np.testing.assert_allclose(nav.world.pos[apart, :3], p0[apart], atol=1e-12)
    assert not np.allclose(nav.world.pos[~apart, :3], p0[~apart])


def test_evaluate_returns_n_episodes_and_a_ci_around_the_mean():
    res = evaluate(ScriptedNavigation(), "navigation", 150, 0, batch_size=64)
    assert res["returns"].shape == (150,) and res["n"] == 150
    assert res["ci_low"] < res["mean"] < res["ci_high"]
    assert math.isclose(res["mean"], res["returns"].mean())
    first = evaluate(ScriptedNavigation(), "navigation", 64, 0)
    np.testing.assert_allclose(res["returns"][:64], first["returns"])  # batch 0 = the same 64 worlds


def test_evaluate_selects_the_phase():
    absent = evaluate(ScriptedNavigation(), "navigation-ns", 100, 0, phase=0)
    present = evaluate(ScriptedNavigation(), "navigation-ns", 100, 0, phase=1)
    std = evaluate(ScriptedNavigation(), "navigation", 100, 0)
    assert (absent["n_obstacles"], present["n_obstacles"]) == (0, 2)
    assert present["episode_index"] == 40_000
    np.testing.assert_allclose(absent["returns"], std["returns"])  # hidden obstacles absent: same worlds
    assert present["mean"] < absent["mean"]


def test_mean_ci_hand_case_and_normalised_score():
    r = mean_ci([1.0, 2.0, 3.0, 4.0, 5.0])
    half = 2.7764451051977987 * math.sqrt(2.5) / math.sqrt(5)  # t(0.975, 4) * s / sqrt(n)
    assert math.isclose(r["mean"], 3.0) and math.isclose(r["std"], math.sqrt(2.5))
    assert math.isclose(r["ci_low"], 3.0 - half) and math.isclose(r["ci_high"], 3.0 + half)
    assert normalised_score(-150.0, -150.0, -35.0) == 0.0 and normalised_score(-35.0, -150.0, -35.0) == 1.0


def test_pd_actions_stay_in_the_action_set():
    env = make_vec_env("communication", 40, 2)
    obs = env.reset(0)
    for pol in (ScriptedCommunication(), OracleCommunication(action_set="box")):
        a = pol.act(env, obs)
        assert np.all((a >= 0) & (a <= 1))
    np.testing.assert_allclose(ScriptedCommunication().act(env, obs)[..., :5].sum(-1), 1.0, atol=1e-6)


@pytest.mark.skipif(not RESULTS.exists(), reason="results/references/references.json not written yet")
def test_measured_table_has_every_reference():
    doc = json.loads(RESULTS.read_text())
    keys = {
        (r["scenario"], r["phase"], r["policy"])
        for r in doc["rows"]
        if r["variant"] == "default" and r["convention"] == "mpe"
    }
    for sc, ph in [("navigation", 0), ("navigation-ns", 1), ("communication", 0), ("communication-ns", 1)]:
        pols = ["scripted", "random", "noop"] + (["oracle"] if sc.startswith("comm") else [])
        for p in pols:
            assert (sc, ph, p) in keys
    for r in doc["rows"]:
        assert r["episodes"] >= 2000 and r["ci_low"] < r["mean"] < r["ci_high"]
        assert {"policy", "scenario", "phase", "episodes", "seed", "mean", "ci_low", "ci_high", "std"} <= set(r)


@pytest.mark.skipif(not RESULTS.exists(), reason="results/references/references.json not written yet")
def test_load_references_keys_the_default_rows():
    from macph.envs.reference import load_references

    refs = load_references()
    nav = refs[("navigation", 0, "scripted", "mpe")]
    rnd = refs[("navigation", 0, "random", "mpe")]
    assert nav["kp"] == 18.0 and nav["action_set"] == "simplex" and nav["seed"] == 2
    assert nav["mean"] > rnd["mean"]
    assert refs[("communication-ns", 1, "oracle", "mpe")]["n_obstacles"] == 2


def test_references_found_from_the_working_directory_when_the_package_is_elsewhere(tmp_path, monkeypatch):
    import macph.envs.reference as ref

    # a copy of the package outside any checkout (an installed wheel, a frozen copy): nothing next to it
    monkeypatch.setattr(ref, "__file__", str(tmp_path / "site" / "macph" / "envs" / "reference.py"))
    work = tmp_path / "work"
    (work / "results" / "references").mkdir(parents=True)
    row = {"variant": "default", "scenario": "navigation", "phase": 0, "policy": "scripted", "convention": "mpe"}
    (work / "results" / "references" / "references.json").write_text(json.dumps({"rows": [{**row, "mean": -35.0}]}))
    monkeypatch.chdir(work)
    assert ref.references_path() == work / "results" / "references" / "references.json"
    assert ref.load_references()[("navigation", 0, "scripted", "mpe")]["mean"] == -35.0


def test_report_says_when_the_references_are_missing(tmp_path, monkeypatch):
    import macph.envs.reference as ref
    from macph.experiments.report import _reference_lines

    monkeypatch.setattr(ref, "__file__", str(tmp_path / "site" / "macph" / "envs" / "reference.py"))
    monkeypatch.chdir(tmp_path)
    lines = _reference_lines("navigation", [0])
    assert any("not shown" in line and "references.json" in line for line in lines)
