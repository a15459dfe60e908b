"""TrainConfig.device: validated, refused where this machine lacks it, recorded, and never part of a run's identity."""

from __future__ import annotations

import dataclasses

import pytest
import torch

from macph.configs import ConfigError
from macph.training import run_training
from macph.training.api import load_trainer
from macph.training.config import build_config, config_digest, dump_config, load_config


def test_device_is_validated_and_record_only() -> None:
    assert build_config(overrides={"device": "cuda:1"}).device == "cuda:1"
    with pytest.raises(ConfigError, match="device must be cpu, cuda, cuda:<index> or mps"):
        build_config(overrides={"device": "tpu"})
    assert config_digest(build_config(overrides={"device": "mps"})) == config_digest(build_config())


@pytest.mark.skipif(torch.cuda.is_available(), reason="this machine has CUDA")
def test_a_missing_device_is_refused_before_anything_is_written(tmp_path, tiny) -> None:
    with pytest.raises(ConfigError, match="device cuda is not available on this machine"):
        run_training("maddpg", "navigation", overrides={**tiny, "episodes": 4, "device": "cuda"}, out=tmp_path / "r")
    assert not (tmp_path / "r").exists()


@pytest.mark.skipif(torch.cuda.is_available(), reason="this machine has CUDA")
def test_a_run_trained_elsewhere_evaluates_here_on_the_cpu(tmp_path, tiny) -> None:
    status, out = run_training(
        "maddpg", "navigation", overrides={**tiny, "episodes": 10}, out=tmp_path / "r", progress=False
    )
    assert status == "done"
    # the record of a run trained on a GPU (device is record-only: the checkpoint stays valid)
    (out / "config.yaml").write_text(dump_config(dataclasses.replace(load_config(out / "config.yaml"), device="cuda")))
    trainer = load_trainer(out)
    assert trainer.learner.device == torch.device("cpu")
    assert trainer.greedy_returns(2).shape == (1,)
