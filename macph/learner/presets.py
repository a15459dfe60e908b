"""The algorithms as presets: each is a set of switch values over :class:`LearnerConfig`'s defaults.

MAC, MAP and MAH are the paper's ablations (MADDPG + one mechanism each); MACPH has all three.
``macph-td3`` applies the three mechanisms to MATD3 (an extension, not in the paper).
"""

from __future__ import annotations

import dataclasses
from collections.abc import Mapping
from typing import Any

from macph.learner.config import ApsnConfig, LearnerConfig

__all__ = ["PRESETS", "make_preset"]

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

_NESTED = ("replay", "apsn")


def _nest(flat: Mapping[str, Any]) -> dict[str, Any]:
    """Turn dotted keys (``"replay.recent": 64``) into nested dicts, merging with nested ones."""
    out: dict[str, Any] = {}
    for key, value in flat.items():
        if "." in key:
            head, tail = key.split(".", 1)
            if "." in tail:
                raise ValueError(f"override {key!r}: only one level of nesting (e.g. 'replay.recent')")
            sub = out.setdefault(head, {})
            if not isinstance(sub, dict):
                raise ValueError(f"override {key!r} conflicts with a whole-value override of {head!r}")
            sub[tail] = value
        elif isinstance(value, Mapping) and isinstance(out.get(key), dict):
            out[key].update(value)
        else:
            out[key] = dict(value) if isinstance(value, Mapping) else value
    return out


def _merge(base: dict[str, Any], over: Mapping[str, Any]) -> dict[str, Any]:
    out = dict(base)
    for k, v in over.items():
        if isinstance(v, Mapping) and isinstance(out.get(k), Mapping):
            out[k] = {**out[k], **v}
        else:
            out[k] = v
    return out


def make_preset(name: str, **overrides: Any) -> LearnerConfig:
    """The :class:`LearnerConfig` of preset ``name`` with ``overrides`` applied on top.

    Overrides are field values; ``replay`` and ``apsn`` take a config object, a partial dict
    (``replay={"recent": 64}``) or dotted keys (``**{"replay.recent": 64}``), merged over the preset.
    Unknown preset or field names raise ``ValueError`` naming the valid ones.
    """
    if name not in PRESETS:
        raise ValueError(f"unknown preset {name!r}; valid presets: {', '.join(PRESETS)}")
    values = _merge(_nest(PRESETS[name]), _nest(overrides))
    fields = {f.name for f in dataclasses.fields(LearnerConfig)}
    unknown = sorted(set(values) - fields)
    if unknown:
        raise ValueError(f"unknown LearnerConfig field(s) {unknown}; valid fields: {', '.join(sorted(fields))}")
    kwargs: dict[str, Any] = {}
    for key, value in values.items():
        if key in _NESTED and isinstance(value, Mapping):
            if key == "apsn":
                base: Any = ApsnConfig()
            else:
                from macph.learner.config import _default_replay  # noqa: PLC0415

                base = _default_replay()
            sub_fields = {f.name for f in dataclasses.fields(base)}
            bad = sorted(set(value) - sub_fields)
            if bad:
                raise ValueError(
                    f"unknown {type(base).__name__} field(s) {bad} in {key!r}; valid: {', '.join(sorted(sub_fields))}"
                )
            value = dataclasses.replace(base, **value)
        kwargs[key] = value
    return LearnerConfig(**kwargs)
