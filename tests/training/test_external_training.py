"""Training on third-party PettingZoo envs (``TrainConfig.env``): records, resume, evaluation, rendering.

Three mpe2 envs cover the cases a third-party env brings: simple_spread (cooperative, equal sizes),
simple_tag (two competing teams, observations of 16 and 14 values: padding, own rewards) and
simple_speaker_listener (3 and 5 actions: padded action slots). The hand-written ``Tiny`` env of
``tests/envs/test_external.py`` adds an agent that terminates early.
"""

from __future__ import annotations

import csv
import json

import numpy as np
import pytest
import yaml

from macph.configs import ConfigError
from macph.experiments.records import load_record
from macph.training import evaluate_run, render_run, run_training
from macph.training.api import load_trainer
from macph.training.checkpoint import load_checkpoint
from macph.training.config import build_config, load_config, training_identity
from macph.training.loop import Trainer
from tests.envs.test_external import no_render_factory, tiny_factory

pytest.importorskip("mpe2")

SPREAD = "mpe2.simple_spread_v4:parallel_env"
TAG = "mpe2.simple_tag_v4:parallel_env"
SPEAKER = "mpe2.simple_speaker_listener_v4:parallel_env"


def _over(tiny: dict, **more) -> dict:
    return {**tiny, "runs": 2, "episodes": 12, "eval_every": 3, "checkpoint_every": 6, **more}


@pytest.mark.parametrize(
    "preset, env, kwargs, sizes",
    [
        ("maddpg", SPREAD, {}, (3, 18, 5, None)),
        ("macph", TAG, {"num_good": 1}, (4, 16, 5, None)),
        ("matd3", SPEAKER, {}, (2, 11, 5, [[True] * 3 + [False] * 2, [True] * 5])),
    ],
)
def test_training_writes_every_record_and_evaluates(tmp_path, tiny, preset, env, kwargs, sizes) -> None:
    over = _over(tiny, greedy_eval_episodes=1, tensorboard=True)
    over.update({f"env_kwargs.{k}": v for k, v in kwargs.items()})
    status, out = run_training(preset, env=env, overrides=over, out=tmp_path / "run", progress=False)
    assert status == "done"
    for name in ("config.yaml", "meta.json", "returns.npy", "evals.csv", "checkpoint.pt", "summary.md", "tb"):
        assert (out / name).exists(), name
    cfg = yaml.safe_load((out / "config.yaml").read_text())
    assert (cfg["scenario"], cfg["env"], cfg["env_kwargs"], cfg["reward"]) == ("external", env, kwargs, "own")
    assert cfg["episode_length"] == 25  # the env's max_cycles
    meta = json.loads((out / "meta.json").read_text())
    N, od, ad, mask = sizes
    assert (meta["spec"]["n_agents"], meta["spec"]["obs_dim"], meta["spec"]["act_heads"]) == (N, od, [ad])
    assert meta["spec"].get("act_mask") == mask
    assert len(meta["external_env"]["agents"]) == N and meta["status"] == "done"
    rec = load_record(out)
    assert rec.returns.shape == (2, 12) and np.isfinite(rec.returns).all()
    rows = list(csv.DictReader(open(out / "evals.csv")))
    assert [int(r["episode"]) for r in rows] == [3, 6, 9, 12]
    assert float(rows[0]["run0"]) == pytest.approx(rec.returns[0, :3].mean(), rel=1e-5)
    assert "greedy_mean" in rows[0] and np.isfinite(float(rows[-1]["greedy_mean"]))
    assert env in (out / "summary.md").read_text()
    state, _ = load_checkpoint(out / "checkpoint.pt")
    assert state["env"] == {"external": env}  # never a pickle of a third-party env
    result = evaluate_run(out, episodes=2)
    assert result["per_run"].shape == (2,) and np.isfinite(result["per_run"]).all() and result["phase"] == 0
    assert evaluate_run(out, episodes=2)["mean"] == result["mean"]  # seeded: the same greedy episodes


def test_resume_with_buffers_equals_straight_training(tmp_path, tiny) -> None:
    """The env is rebuilt from the config on resume; every episode starts with a seeded reset, so a
    resumed run (buffers saved) is bit-identical to an uninterrupted one."""
    over = _over(tiny, episodes=14, save_buffers=True, checkpoint_every=7)
    over["env_kwargs.num_good"] = 1
    cfg = build_config("mac", overrides={**over, "env": TAG})
    assert cfg.scenario == "external" and cfg.env == TAG
    Trainer(cfg, tmp_path / "straight", progress=False).train()
    part = Trainer(cfg, tmp_path / "part", progress=False)
    assert part.train(until=7) == "paused"
    part.release()
    status, _ = run_training(resume=tmp_path / "part", progress=False)
    assert status == "done"
    a, b = load_record(tmp_path / "straight").returns, load_record(tmp_path / "part").returns
    np.testing.assert_array_equal(a, b)
    c = load_trainer(tmp_path / "part")
    assert c.state.episode == 14 and c.state.updates > 0


def test_resume_extends_and_refuses_an_env_flag(tmp_path, tiny) -> None:
    status, out = run_training(
        "maddpg", env=SPEAKER, overrides=_over(tiny, episodes=6), out=tmp_path / "r", progress=False
    )
    assert status == "done"
    with pytest.raises(ConfigError, match="--env"):
        run_training(resume=out, env=SPEAKER, progress=False)
    status, _ = run_training(resume=out, episodes=9, progress=False)
    assert status == "done" and load_record(out).returns.shape == (2, 9)
    assert load_config(out / "config.yaml").episodes == 9


def test_a_callable_env_is_recorded_by_name_and_terminations_reach_the_buffer(tmp_path, tiny) -> None:
    over = _over(tiny, episodes=8, checkpoint_every=8, learning_starts=32, save_buffers=True)
    status, out = run_training("maddpg", env=tiny_factory, overrides=over, out=tmp_path / "t", progress=False)
    assert status == "done"
    cfg = load_config(out / "config.yaml")
    assert cfg.env == "tests.envs.test_external:tiny_factory" and cfg.episode_length == 6
    trainer = load_trainer(out)
    batch = trainer.buffer.sample(32, 0.4)
    done = batch.done  # [R, N_i, B]: agent a terminates at step 2, b and c only meet the time limit
    assert float(done[:, 0].max()) == 1.0 and float(done[:, 1:].max()) == 0.0
    # agent a has 2 actions of 4: the acted (and stored) vectors put nothing on its padded slots
    assert float(batch.act[:, 0, :, 0, 2:].abs().max()) == 0.0
    with pytest.raises(ConfigError, match="no importable name"):
        run_training("maddpg", env=lambda: tiny_factory(), overrides=over, out=tmp_path / "x", progress=False)
    assert not (tmp_path / "x").exists()


def test_team_reward_and_same_seeds(tmp_path, tiny) -> None:
    over = _over(tiny, episodes=6, reward="team")
    _, a = run_training("maddpg", env=TAG, overrides=over, out=tmp_path / "a", progress=False)
    _, b = run_training("maddpg", env=TAG, overrides=over, out=tmp_path / "b", progress=False)
    np.testing.assert_array_equal(load_record(a).returns, load_record(b).returns)
    _, c = run_training("maddpg", env=TAG, overrides={**over, "seed": 1}, out=tmp_path / "c", progress=False)
    assert not np.array_equal(load_record(a).returns, load_record(c).returns)


def test_config_rules(tiny) -> None:
    cfg = build_config("maddpg", overrides={"env": SPREAD, "env_kwargs.N": 4, "episode_length": 30})
    assert cfg.env_kwargs == {"N": 4} and cfg.episode_length == 30 and cfg.scenario == "external"
    assert training_identity(cfg)["env"] == SPREAD
    assert "env" not in training_identity(build_config("maddpg", "navigation"))  # built-in identities unchanged
    # n_agents with env is the env's record (the trainer writes the env's count); the env decides, not the identity
    assert "n_agents" not in training_identity(build_config("maddpg", overrides={"env": SPREAD, "n_agents": 4}))
    for over, needle in (
        ({"env": SPREAD, "scenario": "navigation"}, "exclude each other"),
        ({"scenario": "external"}, "set env"),
        ({"env_kwargs.N": 4}, "env_kwargs needs env"),
        ({"reward": "team"}, "needs env"),
        ({"env": SPREAD, "reward": "mine"}, "reward"),
        ({"env": SPREAD, "env_kwargs": [1]}, "env_kwargs"),
        ({"env": SPREAD, "convention": "pettingzoo"}, "convention"),
        ({"env": "mpe2.simple_spread_v4"}, "module:callable"),
        ({"env": "no_such_module_abc:f"}, "cannot import module"),
        ({"env": "tests.envs.test_external:Tiny", "env_kwargs.max_cycles": None}, "episode_length"),
    ):
        with pytest.raises(ConfigError, match=needle):
            build_config("maddpg", overrides=over)


def test_a_third_party_env_with_padded_actions_needs_separate_actors(tmp_path, tiny) -> None:
    over = _over(tiny, episodes=3, **{"learner.share_params": True})
    with pytest.raises(ValueError, match="share_params"):
        run_training("maddpg", env=SPEAKER, overrides=over, out=tmp_path / "s", progress=False)
    status, _ = run_training("maddpg", env=SPREAD, overrides=over, out=tmp_path / "ok", progress=False)
    assert status == "done"


def test_render_draws_the_env_s_own_frames(tmp_path, tiny) -> None:
    status, out = run_training(
        "maddpg", env=SPREAD, overrides=_over(tiny, episodes=3), out=tmp_path / "r", progress=False
    )
    paths = render_run(out, tmp_path / "gif")
    assert [p.name for p in paths] == ["episode-phase0.gif"] and paths[0].read_bytes()[:3] == b"GIF"
    _, out2 = run_training(
        "maddpg",
        env=tiny_factory,
        overrides=_over(tiny, episodes=3, learning_starts=32),
        out=tmp_path / "t",
        progress=False,
    )
    assert render_run(out2, tmp_path / "gif2")[0].exists()  # Tiny renders 4x6 frames: that works too
    # an env whose constructor takes no render_mode is refused, clearly
    _, out3 = run_training(
        "maddpg",
        env=no_render_factory,
        overrides=_over(tiny, episodes=3, learning_starts=32),
        out=tmp_path / "n",
        progress=False,
    )
    with pytest.raises(ConfigError, match="render_mode"):
        render_run(out3, tmp_path / "gif3")


def random_spread_return(episodes: int = 200, seed: int = 123) -> float:
    """Mean team return on simple_spread of uniformly random actions (arg-max of Gumbel samples of zero logits)."""
    from macph.envs.external import ExternalVecEnv

    env = ExternalVecEnv(SPREAD, episodes, seed)
    rng = np.random.default_rng(seed)
    env.reset(0)
    total = np.zeros(episodes)
    for _ in range(env.episode_length):
        g = -np.log(-np.log(rng.random((episodes, env.n_agents, env.act_dim))))
        _, rew, _ = env.step((np.exp(g) / np.exp(g).sum(-1, keepdims=True)).astype(np.float32))
        total += rew.mean(axis=1)
    return float(total.mean())


@pytest.mark.slow
def test_maddpg_learns_simple_spread_beyond_a_random_policy(tmp_path) -> None:
    """3,000 episodes of 2 runs (batch 256, an update every 25 steps, learning after 100 episodes),
    about 2 minutes on one core: random play scores about -27, the trained policies about -18."""
    baseline = random_spread_return()
    over = {"runs": 2, "episodes": 3000, "eval_every": 250, "tensorboard": False}
    over.update({"learner.batch_size": 256, "update_every": 25, "learning_starts": 2560})
    status, out = run_training("maddpg", env=SPREAD, overrides=over, out=tmp_path / "spread", progress=False)
    assert status == "done"
    returns = load_record(out).returns
    first, last = returns[:, :250].mean(), returns[:, -500:].mean(axis=1)
    assert (last > baseline + 5).all(), (last, baseline, first)
    assert (last > first + 5).all(), (last, first)


def test_several_worlds_per_run(tmp_path, tiny) -> None:
    over = _over(tiny, episodes=6, envs_per_run=3, learning_starts=32, save_buffers=True)
    status, out = run_training("matd3", env=tiny_factory, overrides=over, out=tmp_path / "e", progress=False)
    assert status == "done"
    trainer = load_trainer(out)
    assert len(trainer.env.envs) == 6 and len(trainer.buffer) == 6 * 6 * 3  # episodes x steps x worlds per run
    done = trainer.buffer.sample(64, 0.4).done
    assert float(done[:, 0].max()) == 1.0 and float(done[:, 1:].max()) == 0.0
