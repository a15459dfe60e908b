"""Random configurations are either accepted and train, or rejected with a message naming a field."""

import tempfile
from pathlib import Path

from hypothesis import HealthCheck, event, given, settings
from hypothesis import strategies as st

from macph.configs import ConfigError
from macph.training.config import build_config
from macph.training.loop import Trainer

ints = st.integers(-3, 70)
floats = st.floats(-0.5, 2.0, allow_nan=False)
junk = st.sampled_from(["x", None, [1], True])

FIELDS = {
    "runs": st.integers(-1, 3),
    "episodes": st.integers(-1, 4),
    "episode_length": st.integers(-1, 6),
    "learning_starts": st.one_of(st.none(), ints),
    "update_every": st.integers(-1, 8),
    "change_points": st.one_of(st.none(), st.lists(st.integers(-1, 5), max_size=3)),
    "learner.batch_size": ints,
    "learner.replay.capacity": st.integers(-1, 200),
    "learner.replay.recent": ints,
    "learner.replay.alpha": floats,
    "learner.replay.beta0": floats,
    "learner.lr": floats,
    "learner.gamma": floats,
    "learner.tau": floats,
    "learner.huber_delta": floats,
    "learner.apsn.sigma0": floats,
    "learner.apsn.sigma_des": floats,
    "learner.apsn.alpha": floats,
    "learner.hidden": st.integers(-1, 8),
}


@st.composite
def configs(draw):
    scenario = draw(st.sampled_from(["navigation", "communication", "navigation-ns", "communication-ns", "maze"]))
    keys = draw(st.lists(st.sampled_from(sorted(FIELDS)), unique=True, max_size=4))
    over = {
        k: draw(st.one_of(FIELDS[k], junk) if draw(st.booleans()) and k != "change_points" else FIELDS[k]) for k in keys
    }
    over.setdefault("learner.hidden", 8)
    over.setdefault("learner.batch_size", 16)
    over.setdefault("learner.replay.capacity", 100)
    over.setdefault("learner.replay.recent", 4)
    over.setdefault("episodes", 4)
    over.setdefault("learning_starts", 32)
    over["tensorboard"] = False
    if scenario.endswith("-ns"):
        over.setdefault("change_points", [1, 2])
    preset = draw(st.sampled_from(["maddpg", "macph", "matd3", "ddpg", "mac", "map", "mah", "macph-td3", "nope"]))
    return preset, scenario, over


@settings(max_examples=100, deadline=None, suppress_health_check=[HealthCheck.too_slow])
@given(configs())
def test_config_is_accepted_and_trains_or_rejected_clearly(case):
    preset, scenario, over = case
    try:
        cfg = build_config(preset, scenario, overrides=over)
    except ConfigError as exc:
        event("rejected")
        msg = str(exc)
        assert "\n" not in msg
        named = [k.split(".")[-1] for k in over] + [
            "preset",
            "scenario",
            "change_points",
            "learning_starts",
            "batch_size",
        ]
        assert any(n in msg for n in named), msg
        return
    event("accepted")
    with tempfile.TemporaryDirectory() as d:
        trainer = Trainer(cfg, Path(d) / "r", progress=False)
        assert trainer.train(until=1) in ("paused", "done")
        assert trainer.state.episode == 1
