"""Run records written before a reading's default changed load with the reading they were trained under."""

from __future__ import annotations

from pathlib import Path

import yaml

from macph.training.config import build_config, config_digest, dump_config, load_config, training_identity


def _old_record(tmp: Path) -> Path:
    """A MACPH config.yaml as the first readings wrote it: no recent_weight, apsn.sample false, none of
    the newer fields."""
    data = yaml.safe_load(dump_config(build_config("macph", "navigation")))
    del data["learner"]["replay"]["recent_weight"]
    for name in ("staging", "priority_clip", "new_priority"):
        del data["learner"]["replay"][name]
    data["learner"]["apsn"] = {"sigma0": 0.2, "sigma_des": 0.1, "alpha": 1.01}  # before sample existed
    path = tmp / "config.yaml"
    path.write_text(yaml.safe_dump(data, sort_keys=False))
    return path


def test_old_record_loads_under_the_first_readings_and_says_so(tmp_path: Path) -> None:
    notes: list[str] = []
    cfg = load_config(_old_record(tmp_path), notes)
    assert cfg.learner.replay.recent_weight == "one" and cfg.learner.apsn.sample is False
    assert cfg.learner.replay.staging is False and cfg.learner.apsn.distance == "softmax"
    assert len(notes) == 1 and "recent_weight=one" in notes[0] and "sample=False" in notes[0]


def test_new_records_load_unchanged_without_a_note(tmp_path: Path) -> None:
    cfg = build_config("macph", "navigation")
    assert cfg.learner.replay.recent_weight == "joint" and cfg.learner.apsn.sample is True
    (tmp_path / "config.yaml").write_text(dump_config(cfg))
    notes: list[str] = []
    assert load_config(tmp_path / "config.yaml", notes) == cfg and notes == []


def test_training_identity_ignores_what_the_switches_never_read() -> None:
    a = build_config("maddpg", "navigation")
    b = build_config(
        "maddpg",
        "navigation",
        overrides={
            "learner.replay.recent_weight": "one",
            "learner.apsn.sample": False,
            "greedy_eval_episodes": 10,
            "checkpoint_every": 7,
            "tensorboard": False,
        },
    )
    assert training_identity(a) == training_identity(b) and config_digest(a) == config_digest(b)
    c = build_config("macph", "navigation", overrides={"learner.replay.recent_weight": "one"})
    assert training_identity(c) != training_identity(build_config("macph", "navigation"))
    d = build_config("maddpg", "navigation", overrides={"learner.lr": 0.005})
    assert config_digest(d) != config_digest(a)
