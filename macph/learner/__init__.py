"""The learner layer: batched networks, losses, exploration (Gumbel, APSN), the update, presets.

Public API: :class:`LearnerConfig`, :class:`ApsnConfig`, :data:`PRESETS`, :func:`make_preset`,
:class:`Learner`. Imports only ``macph.buffers`` (its batch type and ``ReplayConfig``), ``macph.spec``
and torch.
"""

from macph.learner.config import ApsnConfig, LearnerConfig
from macph.learner.learner import Learner
from macph.learner.presets import PRESETS, make_preset

__all__ = ["ApsnConfig", "LearnerConfig", "Learner", "PRESETS", "make_preset"]
