"""The algorithms as presets: each is a set of switch values over :class:`LearnerConfig`'s defaults.

MAC, MAP and MAH are the paper's ablations (MADDPG + one mechanism each); MACPH has all three.
``macph-td3`` applies the three mechanisms to MATD3 (an extension, not in the paper).
"""

from __future__ import annotations

import copy
import dataclasses
import functools
from collections.abc import Mapping
from typing import Any

from macph.buffers import ReplayConfig
from macph.configs import from_dict, merge, set_dotted, to_dict
from macph.learner.config import (
    ActionNoiseConfig,
    ApsnConfig,
    EreConfig,
    LearnerConfig,
    RedoConfig,
    ResetConfig,
    ShrinkPerturbConfig,
    WeightDecayConfig,
)

__all__ = ["PRESETS", "SWITCH_KEYS", "make_preset", "preset_of", "switches"]

_MATD3 = {"twin_critics": True, "policy_delay": 2, "target_noise": 0.2, "target_noise_clip": 0.5}
_CERB = {"replay": {"kind": "composite"}}
_APSN = {"exploration": "param_noise"}
_HUBER = {"critic_loss": "huber"}

PRESETS: dict[str, dict[str, Any]] = {
    "ddpg": {"critic": "local"},
    "maddpg": {},
    "matd3": dict(_MATD3),
    "mac": dict(_CERB),
    "map": dict(_APSN),
    "mah": dict(_HUBER),
    "macph": {**_CERB, **_APSN, **_HUBER},
    "macph-td3": {**_MATD3, **_CERB, **_APSN, **_HUBER},
}
"""Preset name -> switch values (nested dicts for ``replay`` / ``apsn``); nothing else."""


def make_preset(name: str, **overrides: Any) -> LearnerConfig:
    """The :class:`LearnerConfig` of preset ``name`` with ``overrides`` applied on top.

    Overrides are field values; ``replay`` and ``apsn`` take a config object, a partial dict
    (``replay={"recent": 64}``) or dotted keys (``**{"replay.recent": 64}``), merged over the preset.
    The overrides go through the one override mechanism of every config (``macph.configs``: dotted keys,
    a recursive merge, then ``from_dict``'s key and type checks). Unknown preset or field names raise
    ``ValueError`` naming the valid ones.
    """
    if name not in PRESETS:
        raise ValueError(f"unknown preset {name!r}; valid presets: {', '.join(PRESETS)}")
    data: dict[str, Any] = {}
    for layer in (PRESETS[name], overrides):
        nested: dict[str, Any] = {}
        for key, value in layer.items():
            # a copy: a later dotted key of the same section must not write into the caller's dict
            set_dotted(nested, key, to_dict(value) if dataclasses.is_dataclass(value) else copy.deepcopy(value))
        data = merge(data, nested)
    _check_names(data)
    return from_dict(LearnerConfig, data, "LearnerConfig")


def _check_names(data: Mapping[str, Any]) -> None:
    """Unknown field names, with the valid ones listed (before ``from_dict``, whose message names one key)."""
    fields = {f.name: f for f in dataclasses.fields(LearnerConfig)}
    unknown = sorted(set(data) - set(fields))
    if unknown:
        raise ValueError(f"unknown LearnerConfig field(s) {unknown}; valid fields: {', '.join(sorted(fields))}")
    for key, sub in (
        ("replay", ReplayConfig),
        ("apsn", ApsnConfig),
        ("action_noise", ActionNoiseConfig),
        ("reset", ResetConfig),
        ("shrink_perturb", ShrinkPerturbConfig),
        ("redo", RedoConfig),
        ("ere", EreConfig),
        ("weight_decay", WeightDecayConfig),
    ):
        if isinstance(data.get(key), Mapping):
            valid = {f.name for f in dataclasses.fields(sub)}
            bad = sorted(set(data[key]) - valid)
            if bad:
                raise ValueError(f"unknown {sub.__name__} field(s) {bad} in {key!r}; valid: {', '.join(sorted(valid))}")


SWITCH_KEYS = (
    "critic",
    "twin_critics",
    "policy_delay",
    "target_noise",
    "target_noise_clip",
    "replay.kind",
    "exploration",
    "critic_loss",
    "reset.enabled",
    "shrink_perturb.enabled",
    "redo.enabled",
    "ere.enabled",
    "critic_layer_norm",
    "weight_decay.enabled",
)
"""The learner switches that tell the algorithms apart (dotted ``LearnerConfig`` fields; the presets set nothing else).
The last six are the adaptation mechanisms (docs/readings.md, "Adaptation mechanisms"): no preset sets them, so a
preset with one of them on is a custom configuration under the preset's label, reported with that difference
(``macph.experiments.report``)."""


def switches(cfg: LearnerConfig | Mapping[str, Any]) -> dict[str, Any]:
    """``{switch: value}`` of a learner config (or its plain data) for every :data:`SWITCH_KEYS` entry."""
    data = to_dict(cfg) if dataclasses.is_dataclass(cfg) else cfg
    out: dict[str, Any] = {}
    for key in SWITCH_KEYS:
        node: Any = data
        for part in key.split("."):
            node = node.get(part) if isinstance(node, Mapping) else None
        out[key] = node
    return out


@functools.cache
def _preset_switch_items(name: str) -> tuple[tuple[str, Any], ...]:
    return tuple(switches(make_preset(name)).items())


def preset_of(values: Mapping[str, Any], prefer: str | None = None) -> str | None:
    """The preset whose switches are ``values`` (``{switch: value}``, as :func:`switches` gives; ``prefer``
    first when it is one of them), or None: a custom learner."""
    mine = tuple((k, values.get(k)) for k in SWITCH_KEYS)
    for name in (prefer, *PRESETS) if prefer in PRESETS else PRESETS:
        if mine == _preset_switch_items(name):
            return name
    return None
