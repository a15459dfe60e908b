"""Replay configuration: which buffer, how big, and the PER / CERB constants."""

from __future__ import annotations

from dataclasses import dataclass
from typing import Literal, get_args

__all__ = ["NewPriority", "RecentWeight", "ReplayConfig", "ReplayKind", "WeightNorm", "per_run", "PER_RUN_FIELDS"]

PER_RUN_FIELDS = (
    "learner.replay.recent",
    "learner.apsn.sigma0",
    "learner.apsn.sigma_des",
    # the responses to a change (macph.adapt.config.ADAPT_PER_RUN_FIELDS): the arms of a comparison in one job
    "adapt.reset",
    "adapt.replay",
    "adapt.warmup",
    "adapt.explore",
    "adapt.library",
)
"""Fields that take one value per run (a list as long as ``runs``) as well as one value for all: the
grid points of Figures 4 and 5, or the arms of a comparison of responses to a change, then train as the runs
of one batched job (docs/design-choices.md)."""


def per_run(value: float | tuple[float, ...], runs: int, name: str) -> tuple[float, ...]:
    """``value`` for each of ``runs`` runs: a scalar repeated, or a sequence that must be ``runs`` long."""
    if isinstance(value, (tuple, list)):
        if len(value) != runs:
            raise ValueError(f"{name} gives {len(value)} per-run values for {runs} runs; give one value or {runs}")
        return tuple(value)
    return (value,) * runs


ReplayKind = Literal["uniform", "prioritised", "composite"]
WeightNorm = Literal["batch", "buffer"]
RecentWeight = Literal["joint", "one", "mean"]
NewPriority = Literal["running_max", "tree_max"]


@dataclass(frozen=True)
class ReplayConfig:
    """How the learner replays experience. Read by ``make_buffer`` only.

    Defaults are MADDPG's (uniform, 1e6) and the PER paper's / baselines' constants; the MACPH
    presets switch ``kind`` to ``"composite"``.
    """

    kind: ReplayKind = "uniform"
    """``uniform`` (MADDPG), ``prioritised`` (proportional PER over the whole buffer) or
    ``composite`` (CERB: the ``recent`` newest transitions plus PER over the whole buffer)."""
    capacity: int = 1_000_000
    """Transitions kept per run (FIFO ring; the oldest is overwritten when full)."""
    recent: int | tuple[int, ...] = 128
    """|T|, the transition buffer of CERB: how many of the newest transitions every composite batch
    contains. Composite only; must be smaller than ``capacity`` and than the batch size. A list gives
    one |T| per run (as long as ``runs``; the batch size stays the same, so the prioritised part is
    ``B - |T|`` per run); not with ``staging``."""
    alpha: float = 0.6
    """Priority exponent in [0, 1]: P(i) = p_i^alpha / sum_k p_k^alpha (0 gives uniform sampling, 1 full
    prioritisation)."""
    beta0: float = 0.4
    """Initial importance-sampling exponent. The caller anneals beta from here to 1 over training
    (see ``beta_at``) and passes the current value to ``sample``."""
    eps: float = 1e-6
    """Added to |TD error| so no transition's priority is ever zero: p_i = |delta_i| + eps."""
    weight_norm: WeightNorm = "batch"
    """What the IS weights w = (len·P)^-beta are divided by: ``batch`` = the largest weight in the
    (run, agent)'s batch (the design's choice, Schaul et al.'s text), or ``buffer`` = the largest
    possible weight, (len·P_min)^-beta with P_min over the whole buffer (OpenAI baselines' code). With
    ``buffer`` the weights are smaller, and in a composite batch the recent part (weight 1) counts
    relatively more. ``buffer`` scans every stored priority per sample (≈ 1 ms per 1e5 stored
    transitions per tree): an option for probes, not for speed."""

    recent_weight: RecentWeight = "joint"
    """IS weight of the recent part T of a composite batch (docs/readings.md, R1): ``joint`` = T's raw
    weight 1 and D's raw weights (len·P)^-beta are divided together by the largest of them (the
    design's reading of Eq. 9: every j in B carries a weight normalised within the minibatch);
    ``one`` = T fixed at 1 beside D's weights divided by D's own maximum (the first reading; runs
    recorded before this field existed were trained under it); ``mean`` = T gets the mean of D's
    normalised weights."""
    staging: bool = False
    """Composite only (R3). False: a new transition enters T and D together (the design). True: T is a
    FIFO in front of D; a transition enters D only when it leaves T, carrying the priority of its last
    TD error (or the new-entry priority if it never was in a batch), and |D| = len - recent."""
    priority_clip: float = 0.0
    """Clip |TD error| at this value before adding eps (R5); 0 = off (the design, PER defaults)."""
    new_priority: NewPriority = "running_max"
    """Priority given to a transition entering the sum-tree (R5): ``running_max`` = the largest priority
    ever seen by that tree (OpenAI baselines), ``tree_max`` = the largest priority stored in it now
    (Schaul et al.'s max_i p_i; scans the leaves at each flush)."""

    def __post_init__(self) -> None:
        kinds = get_args(ReplayKind)
        if self.kind not in kinds:
            raise ValueError(f"replay.kind must be one of {', '.join(kinds)}, got {self.kind!r}")
        for name, value in (("capacity", self.capacity), *(("recent", v) for v in self.recent_values)):
            if isinstance(value, bool) or not isinstance(value, int):
                raise ValueError(f"replay.{name} must be an int, got {value!r}")
            if value <= 0:
                raise ValueError(f"replay.{name} must be > 0, got {value}")
        if isinstance(self.recent, (tuple, list)) and not self.recent:
            raise ValueError("replay.recent must be an int or a non-empty list of ints (one per run), got []")
        if not 0 <= self.alpha <= 1:  # also rejects NaN; above 1 the priorities p**alpha overflow soon
            raise ValueError(f"replay.alpha must be a number in [0, 1] (PER's range), got {self.alpha}")
        if not 0 <= self.beta0 <= 1:
            raise ValueError(f"replay.beta0 must be in [0, 1], got {self.beta0}")
        if not self.eps > 0:
            raise ValueError(f"replay.eps must be > 0, got {self.eps}")
        if self.weight_norm not in get_args(WeightNorm):
            raise ValueError(f"replay.weight_norm must be 'batch' or 'buffer', got {self.weight_norm!r}")
        if self.recent_weight not in get_args(RecentWeight):
            raise ValueError(f"replay.recent_weight must be one of joint, one, mean, got {self.recent_weight!r}")
        if not isinstance(self.staging, bool):
            raise ValueError(f"replay.staging must be a bool, got {self.staging!r}")
        if not (self.priority_clip >= 0 and self.priority_clip < float("inf")):
            raise ValueError(f"replay.priority_clip must be a finite number >= 0 (0 = off), got {self.priority_clip}")
        if self.new_priority not in get_args(NewPriority):
            raise ValueError(f"replay.new_priority must be 'running_max' or 'tree_max', got {self.new_priority!r}")
        if self.kind == "composite" and self.recent_max >= self.capacity:
            raise ValueError(
                f"replay.recent must be < replay.capacity for composite replay, "
                f"got recent={self.recent}, capacity={self.capacity}"
            )
        if self.staging and len(set(self.recent_values)) > 1:
            raise ValueError(
                f"replay.staging takes one |T| for every run, got per-run recent={list(self.recent_values)}"
            )

    @property
    def recent_values(self) -> tuple[int, ...]:
        """``recent`` as a tuple: the per-run values, or the one value."""
        return tuple(self.recent) if isinstance(self.recent, (tuple, list)) else (self.recent,)

    @property
    def recent_max(self) -> int:
        """The largest |T| of any run."""
        return max(self.recent_values)

    def beta_at(self, progress: float) -> float:
        """The linearly annealed IS exponent at training ``progress`` in [0, 1] (clipped):
        ``beta0 + progress * (1 - beta0)``, baselines' ``LinearSchedule``."""
        p = min(max(float(progress), 0.0), 1.0)
        return self.beta0 + p * (1.0 - self.beta0)

    def progress_at(self, beta: float) -> float:
        """The training progress in [0, 1] whose :meth:`beta_at` is ``beta`` (its inverse, clipped): how a learner
        reads the progress from the β the training loop passes to every update. 0 when ``beta0`` is 1 (the
        schedule is flat, so β says nothing)."""
        if not self.beta0 < 1:
            return 0.0
        return min(max((float(beta) - self.beta0) / (1.0 - self.beta0), 0.0), 1.0)
