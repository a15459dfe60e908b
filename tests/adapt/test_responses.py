"""The responses to a change (macph.adapt): mechanism tests on tiny learners and worlds."""

import numpy as np
import pytest
import torch

from macph.adapt import AdaptConfig, world_ids
from macph.buffers import make_buffer
from macph.configs import ConfigError
from macph.experiments.records import load_record, split_per_run
from macph.learner import Learner, make_preset
from macph.learner.adaptation import STREAM_RESPONSE, event_generators
from macph.learner.per_run import fresh_adam_rows_, group_rows
from macph.spec import EnvSpec
from macph.training import run_training
from macph.training.config import build_config, config_digest, training_identity
from macph.training.loop import Trainer

SPEC = EnvSpec(n_agents=2, obs_dim=4, act_heads=(3,))


def _learner(preset="maddpg", runs=2, **over):
    cfg = make_preset(preset, hidden=8, batch_size=16, **{"replay.recent": 4, **over})
    return Learner(cfg, SPEC, runs, seed=3), cfg


def _filled_buffer(cfg, runs=2, n=64, seed=0):
    buf = make_buffer(cfg.replay, runs, SPEC.n_agents, SPEC.obs_dim, SPEC.act_dim, seed=seed)
    rng = np.random.default_rng(seed)
    for _ in range(n):
        buf.add(
            rng.standard_normal((runs, 2, 4)).astype(np.float32),
            rng.random((runs, 2, 3)).astype(np.float32),
            rng.standard_normal((runs, 2)).astype(np.float32),
            rng.standard_normal((runs, 2, 4)).astype(np.float32),
            np.zeros((runs, 2), dtype=np.float32),
        )
    return buf


def _rows(t, run, R=2, L=2, C=1):
    return t.detach()[group_rows(torch.tensor([r == run for r in range(R)]), L, C)]


def test_world_ids_name_equal_phases_one_world():
    assert world_ids([{}, {"action_map": "rot180"}, {}]) == [0, 1, 0]
    assert world_ids(["a", "b", "c", "b", "a"]) == [0, 1, 2, 1, 0]


def test_fresh_adam_rows_take_a_fresh_adams_steps():
    """Two rows share one Adam; row 1 is reset after 3 steps. With its own step count it then follows exactly an
    Adam created at the reset on row 1 alone (hand-built reference), while row 0 follows the shared Adam."""
    torch.manual_seed(0)
    grads = [torch.randn(2, 3) for _ in range(8)]
    p = torch.zeros(2, 3, requires_grad=True)
    opt = torch.optim.Adam([p], lr=0.1)
    ref0 = torch.zeros(1, 3, requires_grad=True)
    opt0 = torch.optim.Adam([ref0], lr=0.1)
    for g in grads[:3]:
        p.grad, ref0.grad = g.clone(), g[:1].clone()
        opt.step()
        opt0.step()
    with torch.no_grad():  # the reset of row 1: new value, zero moments
        p[1] = torch.tensor([1.0, -1.0, 0.5])
        opt.state[p]["exp_avg"][1] = 0.0
        opt.state[p]["exp_avg_sq"][1] = 0.0
    ref1 = torch.tensor([[1.0, -1.0, 0.5]], requires_grad=True)
    opt1 = torch.optim.Adam([ref1], lr=0.1)
    rows = torch.tensor([False, True])
    for k, g in enumerate(grads[3:], start=1):
        before = [p.detach()[rows].clone()]
        p.grad, ref0.grad, ref1.grad = g.clone(), g[:1].clone(), g[1:].clone()
        opt.step()
        fresh_adam_rows_(opt, [p], rows, before, torch.tensor([k]))
        opt0.step()
        opt1.step()
        torch.testing.assert_close(p.detach()[1:], ref1.detach(), rtol=1e-6, atol=1e-7)
        torch.testing.assert_close(p.detach()[:1], ref0.detach(), rtol=0, atol=0)
    # without the correction the reset row's first steps would be larger: the test can fail
    assert opt.state[p]["step"].item() == 8


def test_reinitialise_runs_draws_the_chosen_runs_networks_anew():
    lrn, cfg = _learner()
    buf = _filled_buffer(cfg)
    for _ in range(3):
        lrn.update(buf)
    before = {n: [t.detach().clone() for t in getattr(lrn, n)] for n in ("actor", "critic", "actor_target")}
    lrn.reinitialise_runs(torch.tensor([False, True]), ("actor", "critic"), event=7)
    fresh = lrn._init_networks(event_generators(lrn.seed, 2, STREAM_RESPONSE, 7))
    for name, new in zip(("actor", "critic", "actor_target", "critic_target"), fresh):
        C = lrn.C if name.startswith("critic") else 1
        for t, f in zip(getattr(lrn, name), new):
            torch.testing.assert_close(_rows(t, 1, C=C), _rows(f, 1, C=C), rtol=0, atol=0)  # run 1: the new draw
    for name in ("actor", "critic", "actor_target"):
        C = lrn.C if name == "critic" else 1
        for t, b in zip(getattr(lrn, name), before[name]):
            torch.testing.assert_close(_rows(t, 0, C=C), _rows(b, 0, C=C), rtol=0, atol=0)  # run 0 untouched
            assert not torch.equal(_rows(t, 1, C=C), _rows(b, 1, C=C))  # every tensor of run 1 drawn anew...
    for p in lrn.actor:
        assert torch.count_nonzero(_rows(lrn.opt_actor.state[p]["exp_avg"], 1)) == 0  # ...with a fresh Adam
        assert torch.count_nonzero(_rows(lrn.opt_actor.state[p]["exp_avg"], 0)) > 0
    assert lrn._own_steps["actor"].tolist() == [-1, 0] and lrn._own_steps["critic"].tolist() == [-1, 0]
    lrn.update(buf)
    assert lrn._own_steps["actor"].tolist() == [-1, 1]


def test_reset_of_the_critic_only_keeps_the_actor():
    lrn, cfg = _learner()
    actor = [t.detach().clone() for t in lrn.actor]
    critic = [t.detach().clone() for t in lrn.critic]
    lrn.reinitialise_runs(torch.tensor([True, True]), ("critic",), event=1)
    assert all(torch.equal(a, b) for a, b in zip(lrn.actor, actor))
    assert not any(torch.equal(a, b) for a, b in zip(lrn.critic[0::2], critic[0::2]))


@pytest.mark.parametrize("preset", ["maddpg", "macph"])
def test_a_skipped_run_is_left_exactly_as_it_was(preset):
    lrn, cfg = _learner(preset)
    buf = _filled_buffer(cfg)
    lrn.update(buf)
    saved = lrn.save_runs()
    tree = buf.tree.get(np.arange(64)[None, :].repeat(buf.num_trees, 0)).copy() if preset == "macph" else None
    for _ in range(3):
        stats = lrn.update(buf, skip=np.array([True, False]))
    assert bool(stats["finite"].all())
    for name in ("actor", "critic", "actor_target", "critic_target"):
        C = lrn.C if name.startswith("critic") else 1
        for t, s in zip(getattr(lrn, name), saved["nets"][name]):
            assert torch.equal(_rows(t, 0, C=C), _rows(s, 0, C=C)), name
            assert not torch.equal(_rows(t, 1, C=C), _rows(s, 1, C=C)), name
    for p, m in zip(lrn.critic, saved["moments"]["critic"]):
        assert torch.equal(_rows(lrn.opt_critic.state[p]["exp_avg_sq"], 0), _rows(m["exp_avg_sq"], 0))
    if preset == "macph":  # APSN's σ and the priorities of run 0 (trees 0, 1) stay; run 1's moved
        sig = lrn.exploration.sigma
        assert torch.equal(sig[0], saved["exploration"]["sigma"][0]) and not torch.equal(
            sig[1], saved["exploration"]["sigma"][1]
        )
        now = buf.tree.get(np.arange(64)[None, :].repeat(buf.num_trees, 0))
        np.testing.assert_array_equal(now[:2], tree[:2])
        assert not np.array_equal(now[2:], tree[2:])


def test_a_restored_snapshot_acts_as_the_saved_learner():
    lrn, cfg = _learner("macph")
    buf = _filled_buffer(cfg)
    lrn.update(buf)
    obs = np.random.default_rng(1).standard_normal((2, 2, 4)).astype(np.float32)
    greedy = lrn.act(obs, explore=False)
    snap = lrn.save_runs()
    for _ in range(5):
        lrn.update(buf)
    lrn.reinitialise_runs(torch.tensor([True, True]), ("actor", "critic"), event=3)
    assert not np.allclose(lrn.act(obs, explore=False)[0], greedy[0])
    lrn.load_runs(snap, torch.tensor([True, False]))
    np.testing.assert_array_equal(lrn.act(obs, explore=False)[0], greedy[0])  # run 0 is the saved learner again
    assert not np.allclose(lrn.act(obs, explore=False)[1], greedy[1])
    assert torch.equal(lrn.exploration.sigma[0], snap["exploration"]["sigma"][0])
    assert lrn._own_steps["actor"].tolist() == [-1, 0]


def test_the_config_checks_the_responses():
    base = {"runs": 2, "episodes": 30, "change_points": [10, 20], "adapt.trigger": "oracle"}
    with pytest.raises(ConfigError, match="adapt.reset gives 3 per-run values for runs = 2"):
        build_config("maddpg", "navigation-ns", overrides={**base, "adapt.reset": ["all", "none", "all"]})
    with pytest.raises(ConfigError, match="adapt.replay: invalid value .aside."):
        build_config("maddpg", "navigation-ns", overrides={**base, "adapt.replay": "aside"})
    with pytest.raises(ConfigError, match="has none"):
        build_config("maddpg", "navigation", overrides={"adapt.trigger": "oracle"})
    with pytest.raises(ConfigError, match="adapt.warmup"):
        build_config("maddpg", "navigation-ns", overrides={**base, "adapt.warmup": "yes"})


def test_the_default_responses_leave_a_runs_identity_as_before():
    cfg = build_config("macph", "navigation")
    assert "adapt" not in training_identity(cfg)
    told = build_config("macph", "navigation-ns", overrides={"adapt.trigger": "oracle", "episodes": 80_000})
    assert training_identity(told)["adapt"]["trigger"] == "oracle"
    assert config_digest(cfg) != config_digest(build_config("macph", "navigation", overrides={"seed": 1}))
    assert AdaptConfig().for_runs(2)["reset"] == ("none", "none")


def _arms(tiny, **over):
    return {
        **tiny,
        "runs": 3,
        "episodes": 40,
        "change_points": [15, 30],
        "adapt.trigger": "oracle",
        "adapt.reset": ["none", "all", "all"],
        "adapt.replay": ["empty", "keep", "empty"],
        "adapt.warmup": [False, True, True],
        "adapt.library": True,
        **over,
    }


def test_arms_of_one_job_respond_as_set_and_are_recorded(tmp_path, tiny):
    cfg = build_config("macph", "navigation-ns", overrides=_arms(tiny))
    tr = Trainer(cfg, tmp_path / "r", progress=False)
    assert tr.train(until=15) == "paused"
    steps, L = tr.state.steps, cfg.learning_start_transitions
    tr.adapt.on_episode(15, steps, tr.state.adapt_events)  # what the next episode does first
    assert tr.buffer.stored().tolist() == [0, len(tr.buffer), 0]  # runs 0 and 2 forgot their replay
    assert tr.adapt.skip(steps).tolist() == [True, True, True]
    assert tr.adapt.skip(steps + cfg.learner.batch_size).tolist() == [False, True, True]  # one batch for run 0
    assert tr.adapt.skip(steps + L) is None  # the warm-up of runs 1 and 2 is over: no run waits
    ev = tr.state.adapt_events[-1]
    assert ev["episode"] == 15 and ev["world"] == 1 and ev["restored"] == []
    assert ev["reset"] == ["none", "all", "all"] and ev["warmup"] == [False, True, True]
    tr.release()


def test_a_training_with_responses_resumes_exactly_and_splits_into_arms(tmp_path, tiny):
    over = _arms(tiny, save_buffers=True)
    cfg = build_config("macph", "navigation-ns", overrides=over)
    assert Trainer(cfg, tmp_path / "straight", progress=False).train() == "done"
    assert Trainer(cfg, tmp_path / "part", progress=False).train(until=20) == "paused"  # between the changes
    status, _ = run_training(resume=tmp_path / "part", progress=False)
    assert status == "done"
    a, b = load_record(tmp_path / "straight"), load_record(tmp_path / "part")
    np.testing.assert_array_equal(a.returns, b.returns)
    events = a.meta["adapt_events"]
    assert [e["episode"] for e in events] == [15, 30] and events[1]["restored"] == [0, 1, 2]  # the library
    arms = split_per_run(a)
    assert [p.runs for p in arms] == [1, 1, 1]
    assert [p.get("adapt.reset") for p in arms] == ["none", "all", "all"]
