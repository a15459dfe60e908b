"""What a training is built of, before its run directory is touched: the world, the learner, the replay and the
responses to a change (:func:`build_parts`), each refusing what cannot run here (a third-party env's spaces, memory,
threads, a device the machine lacks)."""

from __future__ import annotations

from collections.abc import Callable
from typing import Any

import torch

from macph.adapt import make_hook
from macph.buffers import make_buffer
from macph.configs import ConfigError
from macph.envs import make_vec_env
from macph.envs.external import make_external
from macph.envs.schedule import Schedule, paper_schedule
from macph.learner import Learner
from macph.learner.actions import head_kinds
from macph.learner.learner import action_mask
from macph.training.config import TrainConfig, replace
from macph.training.memory import check_memory, check_threads, logical_cores

__all__ = ["build_parts", "make_env", "resolve_device"]


def make_env(cfg: TrainConfig, num_worlds: int | None = None, seed: int | None = None, **external: Any):
    """The batched world for ``cfg`` (one world per run unless ``num_worlds`` says otherwise): a
    :class:`~macph.envs.vec_env.VecEnv`, or with ``cfg.env`` an :class:`~macph.envs.external.ExternalVecEnv`
    (``external``: its ``render_mode``, ``render_world``, ``log``)."""
    num_worlds = cfg.runs * cfg.envs_per_run if num_worlds is None else num_worlds
    seed = cfg.seed if seed is None else seed
    if cfg.env is not None:  # vmas:<scenario>: one batched VMAS simulation; else PettingZoo copies
        return make_external(
            cfg.env,
            num_worlds=num_worlds,
            seed=seed,
            episode_length=cfg.episode_length,
            env_kwargs=cfg.env_kwargs,
            reward=cfg.reward,
            phases=cfg.env_phases,  # a non-stationary env: kwargs per phase, or env_change, at change_points
            change_points=cfg.resolved_change_points,
            env_change=cfg.env_change,
            **external,
        )
    kwargs: dict[str, Any] = {}
    if cfg.base_scenario == "navigation":
        kwargs["n_agents"] = cfg.n_agents
    if cfg.non_stationary:
        # cfg.phases, or the paper's phases (none, two obstacles, none); more change points keep alternating
        kwargs["schedule"] = Schedule(
            cfg.resolved_change_points, cfg.resolved_phases, paper_schedule(cfg.scenario).seed
        )
    return make_vec_env(
        cfg.scenario,
        num_worlds=num_worlds,
        seed=seed,
        convention=cfg.convention,
        episode_length=cfg.episode_length,
        **kwargs,
    )


def resolve_device(name: str, readonly: bool, log: Callable[[str], None]) -> torch.device:
    """``TrainConfig.device`` on this machine: refused when it is missing here, except for a restore only
    (eval, render of a run trained elsewhere), which falls back to the CPU with a note."""
    device = torch.device(name)
    missing = (device.type == "cuda" and not torch.cuda.is_available()) or (
        device.type == "mps" and not torch.backends.mps.is_available()
    )
    if missing and readonly:
        log(f"note: the run was trained on {name}, which this machine lacks; evaluating on the cpu")
        return torch.device("cpu")
    if missing:
        raise ConfigError(f"device {name} is not available on this machine (torch {torch.__version__}); use device=cpu")
    if device.type == "cuda" and device.index is not None and device.index >= torch.cuda.device_count():
        raise ConfigError(f"device {name}: this machine has {torch.cuda.device_count()} CUDA device(s)")
    return device


def build_parts(cfg: TrainConfig, log: Callable[[str], None], readonly: bool) -> tuple[TrainConfig, Any, Any, Any, Any]:
    """``(cfg, env, learner, buffer, adapt hook)`` of a training. A third-party env is built (its spaces checked)
    first: its sizes are only known from it, and the returned config records its real agent count; then what
    cannot fit or run here is refused; then the rest is built, still before any file is written."""
    if cfg.non_stationary and cfg.change_points is None:
        cfg = replace(cfg, change_points=cfg.resolved_change_points)
    external = make_env(cfg, log=log) if cfg.env is not None else None
    if external is not None:  # padded actions and a shared actor: refused here, not in the learner
        action_mask(external.spec, cfg.runs, cfg.learner.agent_groups(external.spec.n_agents))
        try:  # learner.action against the env's spaces (tanh for a Discrete agent): a user's error, said now
            head_kinds(cfg.learner.action, external.spec)
        except ValueError as exc:
            raise ConfigError(str(exc)) from None
        if cfg.n_agents != external.spec.n_agents:  # the record shows the env's real agent count
            cfg = replace(cfg, n_agents=external.spec.n_agents)
    check_memory(cfg, None if external is None else external.spec)
    if not readonly:  # a restore only (eval, render) of a run trained on a bigger machine uses what is here
        check_threads(cfg)
    device = resolve_device(cfg.device, readonly, log)
    torch.set_num_threads(min(cfg.threads, logical_cores()))
    env = make_env(cfg) if external is None else external
    spec = env.spec
    learner = Learner(cfg.learner, spec, cfg.runs, seed=cfg.seed, device=device)
    groups = cfg.learner.agent_groups(spec.n_agents)
    buffer = make_buffer(
        cfg.learner.replay, cfg.runs, spec.n_agents, spec.obs_dim, spec.act_dim, seed=cfg.seed, groups=groups
    )
    return cfg, env, learner, buffer, make_hook(cfg, learner, buffer, log)
