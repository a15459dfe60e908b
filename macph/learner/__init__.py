"""The learner layer: batched networks, losses, exploration (Gumbel, APSN), the update, presets.

Public API: :class:`LearnerConfig`, :class:`ApsnConfig`, :class:`ActionNoiseConfig`, the adaptation mechanisms' configs (:class:`ResetConfig`,
:class:`ShrinkPerturbConfig`, :class:`RedoConfig`, :class:`EreConfig`, :class:`WeightDecayConfig`), :data:`PRESETS`,
:func:`make_preset`, :class:`Learner`. Imports only ``macph.buffers`` (its batch type and ``ReplayConfig``), ``macph.spec``
and torch.
"""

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
from macph.learner.learner import Learner
from macph.learner.presets import PRESETS, make_preset

__all__ = [
    "ActionNoiseConfig",
    "ApsnConfig",
    "EreConfig",
    "LearnerConfig",
    "Learner",
    "PRESETS",
    "RedoConfig",
    "ResetConfig",
    "ShrinkPerturbConfig",
    "WeightDecayConfig",
    "make_preset",
]
