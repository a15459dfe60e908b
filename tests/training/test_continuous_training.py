"""Training on continuous-action envs through the trainer (docs/readings.md, "Continuous actions"): a Box env's tanh
actor acts in the env's units, which the buffer stores and the critic sees; the record shows the env's real agent
count; a VMAS scenario trains, resumes and evaluates as a PettingZoo env does."""

from __future__ import annotations

import numpy as np
import pytest
import yaml

from macph.training import evaluate_run, run_training
from macph.training.api import load_trainer

pytest.importorskip("mpe2")

SPREAD = "mpe2.simple_spread_v4:parallel_env"
SPEAKER = "mpe2.simple_speaker_listener_v4:parallel_env"


def _over(tiny: dict, **more) -> dict:
    return {**tiny, "runs": 2, "episodes": 6, "eval_every": 3, "checkpoint_every": 3, **more}


@pytest.mark.parametrize("preset", ["maddpg", "matd3", "macph"])
def test_a_box_env_trains_with_tanh_heads_and_stores_the_envs_actions(tmp_path, tiny, preset) -> None:
    over = _over(tiny, save_buffers=True, **{"env_kwargs.continuous_actions": True})
    status, out = run_training(preset, env=SPREAD, overrides=over, out=tmp_path / "run", progress=False)
    assert status == "done"
    cfg = yaml.safe_load((out / "config.yaml").read_text())
    assert cfg["learner"]["action"] == "auto" and cfg["n_agents"] == 3
    trainer = load_trainer(out)
    assert trainer.learner.head_kinds == (("tanh",) * 5,) * 3
    act = trainer.buffer.sample(16, 0.4).act.numpy()  # what the env received: Box(0, 1, (5,)) actions
    assert (act >= 0).all() and (act <= 1).all() and not np.allclose(act.sum(-1), 1.0)
    trainer.release()


def test_the_record_shows_the_envs_own_agent_count(tmp_path, tiny) -> None:
    status, out = run_training("maddpg", env=SPEAKER, overrides=_over(tiny), out=tmp_path / "run", progress=False)
    assert status == "done"
    assert yaml.safe_load((out / "config.yaml").read_text())["n_agents"] == 2  # not the built-in default 3


def test_a_vmas_scenario_trains_resumes_and_evaluates(tmp_path, tiny) -> None:
    pytest.importorskip("vmas")
    over = _over(tiny, **{"env_kwargs.max_steps": 8})
    over.pop("episode_length", None)
    status, out = run_training("maddpg", env="vmas:balance", overrides=over, out=tmp_path / "run", progress=False)
    assert status == "done"
    cfg = yaml.safe_load((out / "config.yaml").read_text())
    assert cfg["episode_length"] == 8 and cfg["n_agents"] == 3 and cfg["env"] == "vmas:balance"
    status, _ = run_training(resume=out, episodes=9, progress=False)
    assert status == "done" and np.load(out / "returns.npy").shape == (2, 9)
    assert np.isfinite(evaluate_run(out, episodes=2)["per_run"]).all()


def test_a_tanh_head_for_discrete_agents_is_refused_before_anything_is_written(tmp_path, tiny) -> None:
    from macph.configs import ConfigError

    over = _over(tiny, **{"learner.action": "tanh"})
    with pytest.raises(ConfigError, match="Discrete"):
        run_training("maddpg", env=SPREAD, overrides=over, out=tmp_path / "run", progress=False)
    assert not (tmp_path / "run" / "config.yaml").exists()
