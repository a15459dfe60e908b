"""Config validation, presets and overrides."""

from __future__ import annotations

import dataclasses

import pytest

from macph.learner import PRESETS, ApsnConfig, LearnerConfig, make_preset
from macph.learner.config import ReplayConfig


def test_defaults_are_maddpg():
    c = LearnerConfig()
    assert (c.lr, c.gamma, c.tau, c.hidden, c.n_layers, c.batch_size) == (0.01, 0.95, 0.01, 64, 2, 1024)
    assert (c.grad_clip, c.actor_reg, c.critic, c.twin_critics, c.policy_delay) == (0.5, 1e-3, "central", False, 1)
    assert (c.target_noise, c.exploration, c.critic_loss, c.huber_delta) == (0.0, "gumbel", "mse", 1.0)
    assert c.apsn == ApsnConfig(0.2, 0.1, 1.01) and c.replay.kind == "uniform" and c.n_critics == 1
    with pytest.raises(dataclasses.FrozenInstanceError):
        c.lr = 1.0  # type: ignore[misc]


@pytest.mark.parametrize(
    "kwargs, pattern",
    [
        ({"lr": 0.0}, r"LearnerConfig\.lr must be > 0, got 0\.0"),
        ({"gamma": 1.0}, r"LearnerConfig\.gamma must be in \[0, 1\), got 1\.0"),
        ({"gamma": -0.1}, r"LearnerConfig\.gamma"),
        ({"tau": 0.0}, r"LearnerConfig\.tau must be in \(0, 1\], got 0\.0"),
        ({"tau": 1.5}, r"LearnerConfig\.tau"),
        ({"batch_size": 0}, r"LearnerConfig\.batch_size must be a positive int, got 0"),
        ({"hidden": 0}, r"LearnerConfig\.hidden"),
        ({"n_layers": 0}, r"LearnerConfig\.n_layers"),
        ({"grad_clip": 0.0}, r"LearnerConfig\.grad_clip"),
        ({"actor_reg": -1.0}, r"LearnerConfig\.actor_reg"),
        ({"critic": "global"}, r"LearnerConfig\.critic must be 'central' or 'local', got 'global'"),
        ({"policy_delay": 0}, r"LearnerConfig\.policy_delay must be an int >= 1, got 0"),
        ({"target_noise": -0.2}, r"LearnerConfig\.target_noise must be >= 0"),
        ({"exploration": "eps"}, r"LearnerConfig\.exploration"),
        ({"critic_loss": "l1"}, r"LearnerConfig\.critic_loss"),
        ({"huber_delta": 0.0}, r"LearnerConfig\.huber_delta must be > 0, got 0\.0"),
        ({"lr": float("nan")}, r"LearnerConfig\.lr"),
    ],
)
def test_learner_config_validation(kwargs, pattern):
    with pytest.raises(ValueError, match=pattern):
        LearnerConfig(**kwargs)


@pytest.mark.parametrize(
    "kwargs, pattern",
    [
        ({"sigma0": 0.0}, r"ApsnConfig\.sigma0 must be > 0, got 0\.0"),
        ({"sigma_des": -1.0}, r"ApsnConfig\.sigma_des must be > 0"),
        ({"alpha": 1.0}, r"ApsnConfig\.alpha must be > 1 and finite, got 1\.0"),
    ],
)
def test_apsn_config_validation(kwargs, pattern):
    with pytest.raises(ValueError, match=pattern):
        ApsnConfig(**kwargs)


def test_composite_needs_recent_below_batch():
    with pytest.raises(ValueError, match=r"replay\.recent must be < batch_size \(128\).*got 128"):
        LearnerConfig(batch_size=128, replay=ReplayConfig(kind="composite", recent=128))
    LearnerConfig(batch_size=128, replay=ReplayConfig(kind="uniform", recent=128))  # uniform ignores recent


EXPECTED = {
    "ddpg": dict(critic="local", twin_critics=False, exploration="gumbel", critic_loss="mse", kind="uniform"),
    "maddpg": dict(critic="central", twin_critics=False, exploration="gumbel", critic_loss="mse", kind="uniform"),
    "matd3": dict(critic="central", twin_critics=True, exploration="gumbel", critic_loss="mse", kind="uniform"),
    "mac": dict(critic="central", twin_critics=False, exploration="gumbel", critic_loss="mse", kind="composite"),
    "map": dict(critic="central", twin_critics=False, exploration="param_noise", critic_loss="mse", kind="uniform"),
    "mah": dict(critic="central", twin_critics=False, exploration="gumbel", critic_loss="huber", kind="uniform"),
    "macph": dict(
        critic="central", twin_critics=False, exploration="param_noise", critic_loss="huber", kind="composite"
    ),
    "macph-td3": dict(
        critic="central", twin_critics=True, exploration="param_noise", critic_loss="huber", kind="composite"
    ),
}


@pytest.mark.parametrize("name", sorted(EXPECTED))
def test_presets_resolve_to_documented_switches(name):
    c = make_preset(name)
    e = EXPECTED[name]
    assert (c.critic, c.twin_critics, c.exploration, c.critic_loss, c.replay.kind) == (
        e["critic"],
        e["twin_critics"],
        e["exploration"],
        e["critic_loss"],
        e["kind"],
    )
    if c.twin_critics:
        assert (c.policy_delay, c.target_noise, c.target_noise_clip, c.n_critics) == (2, 0.2, 0.5, 2)
    else:
        assert (c.policy_delay, c.target_noise, c.n_critics) == (1, 0.0, 1)
    # hyperparameters stay MADDPG's
    assert (c.lr, c.gamma, c.tau, c.batch_size, c.apsn, c.huber_delta) == (0.01, 0.95, 0.01, 1024, ApsnConfig(), 1.0)
    assert c.replay.recent == 128


def test_presets_are_plain_switch_dicts():
    assert set(PRESETS) == set(EXPECTED)
    for values in PRESETS.values():
        assert isinstance(values, dict)


def test_make_preset_overrides_nested_and_flat():
    a = make_preset("macph", replay={"recent": 64}, lr=0.001)
    b = make_preset("macph", **{"replay.recent": 64, "lr": 0.001})
    assert a == b and a.replay.kind == "composite" and a.replay.recent == 64 and a.lr == 0.001
    c = make_preset("map", apsn={"sigma0": 0.3}, **{"apsn.sigma_des": 0.05})
    assert c.apsn == ApsnConfig(sigma0=0.3, sigma_des=0.05)
    d = make_preset("maddpg", replay=ReplayConfig(kind="prioritised"))
    assert d.replay.kind == "prioritised"


def test_make_preset_errors():
    with pytest.raises(
        ValueError, match=r"unknown preset 'madpg'; valid presets: ddpg, maddpg, matd3, mac, map, mah, macph, macph-td3"
    ):
        make_preset("madpg")
    with pytest.raises(ValueError, match=r"unknown LearnerConfig field\(s\) \['learning_rate'\]"):
        make_preset("maddpg", learning_rate=0.1)
    with pytest.raises(ValueError, match=r"unknown ReplayConfig field\(s\) \['size'\]"):
        make_preset("maddpg", replay={"size": 10})
    with pytest.raises(ValueError, match=r"replay\.recent must be < batch_size"):
        make_preset("macph", batch_size=100)
