"""Training: the loop joining a world, a learner and a schedule; checkpoints; run records."""

from macph.training.api import evaluate_run, load_trainer, render_run, resolve_train_config, run_training
from macph.training.config import TrainConfig, build_config, load_config

__all__ = [
    "TrainConfig",
    "build_config",
    "load_config",
    "run_training",
    "resolve_train_config",
    "evaluate_run",
    "render_run",
    "load_trainer",
]
