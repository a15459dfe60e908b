"""The change detector (macph.adapt.detect) and the detector trigger, with hand-computed values."""

import numpy as np
import pytest

from macph.adapt.config import DetectConfig
from macph.adapt.detect import PageHinkley, robust_sigma
from macph.configs import ConfigError
from macph.experiments.detection import alarms, excursions
from macph.training.config import build_config
from macph.training.loop import Trainer

CFG = DetectConfig(block=1, calibrate_from=0, arm_at=4, drift=0.5, threshold=8.0)
SIGMA = 1.0 / 0.6745 / np.sqrt(2.0)  # MAD of the diffs [2, -1, 3] is 1


def test_robust_sigma_by_hand():
    assert robust_sigma(np.array([[0.0, 2.0, 1.0, 4.0]]))[0] == pytest.approx(SIGMA)
    assert np.isnan(robust_sigma(np.array([[1.0, np.nan, np.nan]]))[0])  # fewer than 3 finite means


def test_page_hinkley_alarms_when_the_drop_exceeds_the_threshold():
    """Calibration on 0, 2, 1, 4 (σ = 1.0483); then 1.75 (x̄ = 1.75, m = 0.5σ) and -10 (x̄ = -0.2083,
    m = 0.5σ - 9.2675): M − m = 9.2675 = 8.840σ, above λ = 8, below λ = 9."""
    x = np.array([[0.0, 2.0, 1.0, 4.0, 1.75, -10.0]])
    det = PageHinkley(CFG, 1)
    got = [bool(det.observe(x[:, t])[0]) for t in range(6)]
    assert got == [False] * 5 + [True]
    assert det.episodes[0] == 0  # restarted after the alarm
    ex = excursions(x, CFG)
    assert ex[0] == pytest.approx(9.2674962 / SIGMA, rel=1e-6)
    assert alarms(x, DetectConfig(block=1, calibrate_from=0, arm_at=4, threshold=9.0)) == [[]]
    assert alarms(x, CFG) == [[5]]


def test_page_hinkley_runs_are_independent_and_nan_is_no_evidence():
    x = np.array([[0.0, 2.0, 1.0, 4.0, 1.75, -10.0], [0.0, 2.0, 1.0, 4.0, 1.75, 1.75]])
    x2 = x.copy()
    x2[1, 5] = np.nan
    assert alarms(x, CFG) == [[5], []]
    assert alarms(x2, CFG) == [[5], []]


def test_blocks_average_episodes():
    cfg = DetectConfig(block=2, calibrate_from=0, arm_at=8, threshold=8.0)
    x = np.repeat(np.array([[0.0, 2.0, 1.0, 4.0, 1.75, -10.0]]), 2, axis=1)  # each block mean as above
    assert alarms(x, cfg) == [[11]]


def test_the_detector_trigger_responds_for_the_alarmed_run_only(tmp_path, tiny):
    over = {
        **tiny,
        "runs": 2,
        "episodes": 30,
        "adapt.trigger": "detector",
        "adapt.replay": "empty",
        "adapt.reset": "all",
        "adapt.warmup": True,
    }
    cfg = build_config("maddpg", "navigation", overrides=over)  # no change points: a detector needs none
    tr = Trainer(cfg, tmp_path / "r", progress=False)
    assert tr.train(until=10) == "paused"
    tr.adapt.pending[:] = [False, True]  # as if run 1's detector had alarmed after the last episode
    tr.adapt.on_episode(10, tr.state.steps, tr.state.adapt_events)
    ev = tr.state.adapt_events[-1]
    assert ev["runs"] == [1] and ev["reset"] == ["none", "all"] and ev["replay"] == ["keep", "empty"]
    assert tr.buffer.stored().tolist() == [len(tr.buffer), 0]
    assert not tr.adapt.pending.any()
    tr.release()
    with pytest.raises(ConfigError, match="a detector says that the world changed"):
        build_config("maddpg", "navigation", overrides={**over, "adapt.library": True})
