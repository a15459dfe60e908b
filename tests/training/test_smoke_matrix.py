"""Every preset x every scenario (standard and non-stationary) trains end to end on a tiny config."""

import numpy as np
import pytest

from macph.learner import PRESETS
from macph.training.config import SCENARIOS, build_config
from macph.training.loop import Trainer


@pytest.mark.parametrize("scenario", SCENARIOS)
@pytest.mark.parametrize("preset", sorted(PRESETS))
def test_preset_trains_on_scenario(tmp_path, tiny, preset, scenario):
    over = {**tiny, "runs": 2, "episodes": 12, "checkpoint_every": 12}
    if scenario.endswith("-ns"):
        over["change_points"] = [4, 8]
    cfg = build_config(preset, scenario, overrides=over)
    trainer = Trainer(cfg, tmp_path / "r", progress=False)
    assert trainer.train() == "done"
    assert trainer.state.updates > 0 and not trainer.failed
    assert np.isfinite(trainer.returns).all()
    if scenario.endswith("-ns"):  # the phase really changed under the learner
        assert trainer.env.phase_index == 2


@pytest.mark.parametrize("scenario", ["navigation-ns", "communication"])
@pytest.mark.parametrize("preset", ["ddpg", "maddpg", "matd3", "macph"])
def test_preset_trains_with_shared_params(tmp_path, tiny, preset, scenario):
    over = {**tiny, "runs": 2, "episodes": 12, "checkpoint_every": 12, "envs_per_run": 2, "learner.share_params": True}
    if scenario.endswith("-ns"):
        over["change_points"] = [4, 8]
    cfg = build_config(preset, scenario, overrides=over)
    trainer = Trainer(cfg, tmp_path / "r", progress=False)
    assert trainer.buffer.groups == 1 and trainer.learner.L == 1
    assert trainer.train() == "done"
    assert trainer.state.updates > 0 and not trainer.failed
    assert np.isfinite(trainer.returns).all()
