"""Responses to a change of the world: resets, replay handling, warm-up, exploration, a library of past worlds'
learners, applied per run of a lockstep batch at the change points (``TrainConfig.adapt``; docs/readings.md,
"Responses to a change")."""

from macph.adapt.config import ADAPT_PER_RUN_FIELDS, AdaptConfig
from macph.adapt.hook import AdaptHook, make_hook, world_ids

__all__ = ["ADAPT_PER_RUN_FIELDS", "AdaptConfig", "AdaptHook", "make_hook", "world_ids"]
