"""The adaptation responses' config: what happens to a run's learner and replay when its world changes.

``TrainConfig.adapt`` (:class:`AdaptConfig`) is read in :mod:`macph.adapt.hook` only. Every response but
the trigger takes one value for all runs or one value per run (a list as long as ``runs``), so the arms of
a comparison train as the runs of one lockstep job (reports split them back: ``split_per_run``).
docs/readings.md, "Responses to a change", gives what each response does and why.
"""

from __future__ import annotations

from dataclasses import dataclass, field
from typing import Literal, get_args

__all__ = [
    "AdaptConfig",
    "DetectConfig",
    "Reset",
    "ReplayResponse",
    "Trigger",
    "ADAPT_PER_RUN_FIELDS",
    "per_run_values",
]

Trigger = Literal["none", "oracle", "detector"]
Reset = Literal["none", "all", "actor", "critic"]
ReplayResponse = Literal["keep", "empty"]

ADAPT_PER_RUN_FIELDS = ("adapt.reset", "adapt.replay", "adapt.warmup", "adapt.explore", "adapt.library")
"""The adapt fields that take one value per run as well as one for all."""


def per_run_values(value: object, runs: int, name: str) -> tuple:
    """``value`` for each of ``runs`` runs: a scalar repeated, or a sequence that must be ``runs`` long."""
    if isinstance(value, (tuple, list)):
        if len(value) != runs:
            raise ValueError(f"{name} gives {len(value)} per-run values for {runs} runs; give one value or {runs}")
        return tuple(value)
    return (value,) * runs


@dataclass(frozen=True)
class DetectConfig:
    """The change detector of ``adapt.trigger=detector`` (:mod:`macph.adapt.detect`; docs/readings.md, "The
    change detector", where the threshold's calibration on stationary training is written down)."""

    kind: Literal["page_hinkley"] = "page_hinkley"
    """page_hinkley: a one-sided Page–Hinkley test for a drop of the mean team return."""
    block: int = 10
    """Episodes per mean the test reads."""
    calibrate_from: int = 2_000
    """Episodes after a run's (re)start before its calibration window begins (early learning is left out)."""
    arm_at: int = 5_000
    """Episodes after a run's (re)start at which its σ is measured (from the window's block means) and the test
    is armed; no alarm before."""
    drift: float = 0.5
    """δ, in σ: the per-block allowance that keeps slow noise from accumulating."""
    threshold: float = 9.0
    """λ, in σ: the excursion M − m that raises an alarm (calibrated on stationary training: docs/readings.md)."""

    def __post_init__(self) -> None:
        for name in ("block", "calibrate_from", "arm_at"):
            if getattr(self, name) < 0 or (name == "block" and self.block < 1):
                raise ValueError(f"adapt.detect.{name} must be > 0, got {getattr(self, name)}")
        if (self.arm_at - self.calibrate_from) < 3 * self.block:
            raise ValueError(
                f"adapt.detect: the calibration window (arm_at - calibrate_from = {self.arm_at - self.calibrate_from} "
                f"episodes) must hold at least 3 blocks of {self.block}"
            )
        if self.calibrate_from % self.block or self.arm_at % self.block:
            raise ValueError("adapt.detect: calibrate_from and arm_at must be multiples of block")
        if not (self.drift >= 0 and self.threshold > 0):
            raise ValueError(f"adapt.detect: drift must be >= 0 and threshold > 0, got {self.drift}, {self.threshold}")


@dataclass(frozen=True)
class AdaptConfig:
    """Responses to a change of the world, and what triggers them (docs/readings.md, "Responses to a change").

    With ``trigger = none`` (the default) nothing here is read and the training is bit for bit what it was
    before these responses existed."""

    trigger: Trigger = "none"
    """What calls the responses: none (never), oracle (the schedule's own change points, told to the learner at
    the first episode of each new phase: the upper bound of any change detector), or detector (a run's own alarm,
    ``adapt.detect``, at the episode after it: nobody tells the learner anything)."""
    detect: DetectConfig = field(default_factory=DetectConfig)
    """The change detector (read only with trigger=detector)."""
    reset: Reset | tuple[Reset, ...] = "none"
    """At a response: draw the networks anew (all = actors, critics and their targets; actor or critic = that
    network and its target only), with a fresh Adam for what is drawn anew (zero moments, its own step count
    from 0). One value or one per run."""
    replay: ReplayResponse | tuple[ReplayResponse, ...] = "keep"
    """At a response: keep the replay, or empty it (what was stored is never sampled again by that run; it
    samples from what it stores afterwards and waits for one batch of it). One value or one per run."""
    warmup: bool | tuple[bool, ...] = False
    """At a response: restart the warm-up (the run is not updated until learning_starts transitions were stored
    after the response, acting with its current policy and noise, as a fresh learner). One value or one per run."""
    explore: bool | tuple[bool, ...] = False
    """At a response: restart the exploration state (APSN's σ back to σ_0; Gumbel exploration has none). One value
    or one per run."""
    library: bool | tuple[bool, ...] = False
    """Keep a snapshot of the learner (networks, targets, Adam, exploration state) for each world when the world
    changes, and when a known world comes back restore its snapshot instead of the reset, warm-up and explore
    responses (replay as set). Worlds are known by their phase's settings (oracle). One value or one per run."""

    def __post_init__(self) -> None:
        if self.trigger not in get_args(Trigger):
            raise ValueError(f"adapt.trigger must be one of {', '.join(get_args(Trigger))}, got {self.trigger!r}")
        for name, allowed in (("reset", get_args(Reset)), ("replay", get_args(ReplayResponse))):
            value = getattr(self, name)
            for v in value if isinstance(value, (tuple, list)) else (value,):
                if v not in allowed:
                    raise ValueError(f"adapt.{name} must be one of {', '.join(allowed)}, got {v!r}")
        for name in ("warmup", "explore", "library"):
            value = getattr(self, name)
            for v in value if isinstance(value, (tuple, list)) else (value,):
                if not isinstance(v, bool):
                    raise ValueError(f"adapt.{name} must be true or false (or one per run), got {v!r}")
        if self.trigger == "detector" and any(self.library if isinstance(self.library, tuple) else (self.library,)):
            raise ValueError(
                "adapt.library with adapt.trigger=detector: a detector says that the world changed, not which world "
                "it is, so no snapshot can be chosen yet; use trigger=oracle for the library's bound"
            )
        for name in ("reset", "replay", "warmup", "explore", "library"):
            value = getattr(self, name)
            if isinstance(value, (tuple, list)) and not value:
                raise ValueError(f"adapt.{name}: an empty list; give one value or one per run")

    @property
    def active(self) -> bool:
        """Whether any response can ever happen."""
        return self.trigger != "none"

    def for_runs(self, runs: int) -> dict[str, tuple]:
        """Every per-run response as a tuple of ``runs`` values."""
        return {
            name: per_run_values(getattr(self, name), runs, f"adapt.{name}")
            for name in ("reset", "replay", "warmup", "explore", "library")
        }
