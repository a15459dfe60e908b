"""The adaptation mechanisms' configs: defaults (off, the published values when on), validation messages
that name the field, the combinations refused, and how the presets' switches and labels see them."""

from __future__ import annotations

import pytest

from macph.configs import ConfigError
from macph.learner import (
    PRESETS,
    EreConfig,
    LearnerConfig,
    RedoConfig,
    ResetConfig,
    ShrinkPerturbConfig,
    WeightDecayConfig,
    make_preset,
)
from macph.learner.presets import preset_of, switches


def test_everything_is_off_by_default_with_the_published_values_ready():
    c = LearnerConfig()
    assert not (c.reset.enabled or c.shrink_perturb.enabled or c.redo.enabled or c.ere.enabled)
    assert not (c.critic_layer_norm or c.weight_decay.enabled) and c.redo.measure_every == 0
    assert c.reset == ResetConfig(False, 2000)
    assert c.shrink_perturb == ShrinkPerturbConfig(False, 2000, 0.4, 0.1)
    assert c.redo == RedoConfig(False, 1000, 0.025, 0)
    assert c.ere == EreConfig(False, 0.996, 5000, 10, True)
    assert c.weight_decay == WeightDecayConfig(False, 0.01, "decoupled")
    for name in PRESETS:  # no preset switches a mechanism on
        p = make_preset(name)
        assert (p.reset, p.shrink_perturb, p.redo, p.ere, p.weight_decay) == (
            c.reset,
            c.shrink_perturb,
            c.redo,
            c.ere,
            c.weight_decay,
        )


@pytest.mark.parametrize(
    "cls, kwargs, pattern",
    [
        (ResetConfig, {"every": 0}, r"ResetConfig\.every must be an int >= 1, got 0"),
        (ResetConfig, {"enabled": 1}, r"ResetConfig\.enabled must be a bool, got 1"),
        (ShrinkPerturbConfig, {"shrink": 1.5}, r"ShrinkPerturbConfig\.shrink must be in \[0, 1\], got 1\.5"),
        (ShrinkPerturbConfig, {"perturb": -0.1}, r"ShrinkPerturbConfig\.perturb must be a finite number >= 0"),
        (ShrinkPerturbConfig, {"every": 2.5}, r"ShrinkPerturbConfig\.every must be an int >= 1"),
        (RedoConfig, {"tau": -0.01}, r"RedoConfig\.tau must be a finite number >= 0, got -0\.01"),
        (RedoConfig, {"tau": float("nan")}, r"RedoConfig\.tau"),
        (RedoConfig, {"every": 0}, r"RedoConfig\.every must be an int >= 1"),
        (RedoConfig, {"measure_every": -1}, r"RedoConfig\.measure_every must be an int >= 0"),
        (EreConfig, {"eta0": 0.0}, r"EreConfig\.eta0 must be in \(0, 1\], got 0\.0"),
        (EreConfig, {"eta0": 1.2}, r"EreConfig\.eta0"),
        (EreConfig, {"c_min": 0}, r"EreConfig\.c_min must be an int >= 1, got 0"),
        (EreConfig, {"burst": 0}, r"EreConfig\.burst must be an int >= 1"),
        (EreConfig, {"anneal": "yes"}, r"EreConfig\.anneal must be a bool"),
        (WeightDecayConfig, {"coef": -1.0}, r"WeightDecayConfig\.coef must be a finite number >= 0"),
        (WeightDecayConfig, {"kind": "adamw"}, r"WeightDecayConfig\.kind must be 'decoupled' or 'l2', got 'adamw'"),
    ],
)
def test_bad_values_are_refused_naming_the_field(cls, kwargs, pattern):
    with pytest.raises(ValueError, match=pattern):
        cls(**kwargs)


def test_bad_values_through_the_overrides_name_the_dotted_field():
    with pytest.raises(ConfigError, match=r"ResetConfig\.every must be an int >= 1"):
        make_preset("maddpg", **{"reset.every": 0})
    with pytest.raises(
        ValueError, match=r"unknown ResetConfig field\(s\) \['interval'\] in 'reset'; valid: enabled, every"
    ):
        make_preset("maddpg", reset={"interval": 5})
    with pytest.raises(ValueError, match=r"unknown RedoConfig field\(s\) \['threshold'\]"):
        make_preset("maddpg", **{"redo.threshold": 0.1})
    with pytest.raises(
        ConfigError, match=r"LearnerConfig\.critic_layer_norm must be a bool|critic_layer_norm must be true or false"
    ):
        make_preset("maddpg", critic_layer_norm="yes")


def test_refused_combinations():
    with pytest.raises(ValueError, match=r"reset and LearnerConfig\.shrink_perturb are both enabled"):
        make_preset("maddpg", **{"reset.enabled": True, "shrink_perturb.enabled": True})
    for name in ("mac", "macph", "macph-td3"):  # composite replay
        with pytest.raises(ValueError, match=r"LearnerConfig\.ere needs replay\.kind='uniform', got 'composite'"):
            make_preset(name, **{"ere.enabled": True})
    with pytest.raises(ValueError, match=r"ere needs replay\.kind='uniform', got 'prioritised'"):
        make_preset("maddpg", **{"ere.enabled": True, "replay.kind": "prioritised"})
    with pytest.raises(ValueError, match=r"ere\.anneal reads the training's progress .* replay\.beta0 < 1"):
        make_preset("maddpg", **{"ere.enabled": True, "replay.beta0": 1.0})
    make_preset("maddpg", **{"ere.enabled": True, "ere.anneal": False, "replay.beta0": 1.0})
    for name in ("ddpg", "maddpg", "matd3", "map", "mah"):  # uniform-replay presets take ERE
        assert make_preset(name, **{"ere.enabled": True}).ere.enabled


def test_a_preset_with_a_mechanism_is_a_custom_configuration_under_its_label():
    cfg = make_preset("maddpg", **{"reset.enabled": True})
    assert switches(cfg)["reset.enabled"] is True and preset_of(switches(cfg)) is None
    assert preset_of(switches(make_preset("macph"))) == "macph"
    # a record written before the mechanisms existed has none of their keys: None, which reports fill in
    # from the label's switches (macph.experiments.report.trained_as)
    old = switches({"critic": "central", "replay": {"kind": "uniform"}})
    assert all(old[k] is None for k in ("reset.enabled", "ere.enabled", "critic_layer_norm", "weight_decay.enabled"))


def test_make_preset_does_not_write_into_the_callers_dicts():
    redo = {"enabled": True, "every": 2}
    cfg = make_preset("maddpg", redo=redo, **{"redo.every": 7})
    assert cfg.redo.every == 7 and redo == {"enabled": True, "every": 2}
