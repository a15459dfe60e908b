"""What the CLI and the experiment runner call: train, resume, evaluate and render runs."""

from __future__ import annotations

import sys
from collections.abc import Callable
from pathlib import Path
from typing import Any

import numpy as np

from macph.configs import ConfigError
from macph.envs.external import EXTERNAL, env_reference
from macph.outdir import RENDER_NAMES, check_out_text, output_folder
from macph.rundir import CONFIG, RunDirError
from macph.training.config import TrainConfig, build_config, expand_dotted, load_config, read_yaml, replace
from macph.training.loop import Trainer, make_env


def resolve_train_config(
    preset: str | None = None,
    scenario: str | None = None,
    runs: int | None = None,
    episodes: int | None = None,
    seed: int | None = None,
    config_file: str | Path | None = None,
    overrides: dict[str, object] | None = None,
    env: str | Callable[..., Any] | None = None,
) -> TrainConfig:
    """Build the config from (in rising precedence) the preset, a YAML file, flags and ``--set``.

    ``env``: a third-party PettingZoo ParallelEnv instead of a scenario, ``module:callable`` or an
    importable callable (recorded as ``module:qualname``); ``scenario`` is then ``external``."""
    for flag, value in (("--preset", preset), ("--scenario", scenario), ("--env", env)):
        if value is not None and isinstance(value, str) and not value.strip():
            raise ConfigError(f"{flag} must name a{'n' if flag == '--env' else ''} {flag[2:]}, got an empty string")
    if env is not None and scenario is not None:
        raise ConfigError(f"--env and --scenario exclude each other (got --scenario {scenario} and --env {env})")
    base = expand_dotted(read_yaml(config_file), f"config file {config_file}") if config_file else {}
    flags: dict[str, object] = {
        k: v for k, v in {"runs": runs, "episodes": episodes, "seed": seed}.items() if v is not None
    }
    merged = dict(flags)
    if env is not None:
        merged["env"] = env_reference(env)
    merged.update(overrides or {})
    named_env = merged.get("env", base.get("env")) is not None
    # a file's preset or scenario as given: an empty or null one is refused, not replaced by the default
    chosen_preset = preset if preset is not None else base.get("preset", "macph")
    chosen_scenario = (
        scenario if scenario is not None else base.get("scenario", EXTERNAL if named_env else "navigation")
    )
    if not isinstance(chosen_scenario, str):
        raise ConfigError(f"scenario must be a string, got {chosen_scenario!r}")
    return build_config(
        preset=chosen_preset,
        scenario=chosen_scenario,
        base={k: v for k, v in base.items() if k not in ("preset", "scenario")},
        overrides=merged,
    )


def run_training(
    preset: str | None = None,
    scenario: str | None = None,
    runs: int | None = None,
    episodes: int | None = None,
    seed: int | None = None,
    config_file: str | Path | None = None,
    overrides: dict[str, object] | None = None,
    out: str | Path | None = None,
    resume: str | Path | None = None,
    overwrite: bool = False,
    progress: bool = True,
    env: str | Callable[..., Any] | None = None,
) -> tuple[str, Path]:
    """Train (or resume) a run; returns ``(status, run_dir)``; status is done or interrupted.

    ``env``: train on a third-party PettingZoo ParallelEnv, ``"module:callable"`` (e.g.
    ``"mpe2.simple_spread_v4:parallel_env"``) or an importable callable; its keyword arguments go in
    ``overrides={"env_kwargs.KEY": VALUE}`` (see :mod:`macph.envs.external`).

    ``out`` must be a new path, an empty folder or this run's own directory; ``overwrite`` moves anything else
    there to a dated sibling first (:meth:`macph.training.run_dir.RunDirectory.claim`)."""
    out, resume = check_out_text("--out", out), check_out_text("--resume", resume)
    if resume is not None:
        if env is not None:
            raise ConfigError("--resume rebuilds the env its config.yaml records; do not give --env")
        run_dir = Path(resume)
        cfg_path = run_dir / CONFIG
        if not cfg_path.exists():
            raise RunDirError(f"--resume: {run_dir} holds no run (no config.yaml)")
        notes: list[str] = []
        cfg = load_config(cfg_path, notes)
        for note in notes:
            print(f"note: {note}", file=sys.stderr)
        if episodes is not None and episodes != cfg.episodes:
            if episodes < cfg.episodes:
                raise ConfigError(f"--episodes {episodes} is below the run's {cfg.episodes}; a resume only extends")
            cfg = replace(cfg, episodes=episodes)
        trainer = Trainer(cfg, run_dir, resume=True, progress=progress)
        if episodes is not None:  # keep the record in step with the extended length
            from macph.training.checkpoint import atomic_write_bytes
            from macph.training.config import dump_config

            atomic_write_bytes(cfg_path, dump_config(trainer.cfg).encode())
        if trainer.state.episode >= cfg.episodes:
            return trainer.finish(), run_dir
        return trainer.train(), run_dir
    cfg = resolve_train_config(preset, scenario, runs, episodes, seed, config_file, overrides, env)
    where = cfg.scenario if cfg.env is None else cfg.env.partition(":")[0].rsplit(".", 1)[-1]
    run_dir = Path(out) if out is not None else Path("runs") / f"{cfg.preset}-{where}"
    trainer = Trainer(cfg, run_dir, overwrite=overwrite, progress=progress)
    return trainer.train(), run_dir


def load_trainer(run_dir: str | Path) -> Trainer:
    """A :class:`Trainer` restored read-only from a run directory's checkpoint (for eval and render).

    The same rule as ``--resume``: the latest checkpoint, or ``.prev`` when the latest is missing or
    damaged (with a warning). Nothing in the run directory is written, so an eval during a training
    cannot touch its records."""
    run_dir = Path(run_dir)
    if not (run_dir / CONFIG).exists():
        raise RunDirError(f"{run_dir} holds no run (no config.yaml)")
    cfg = load_config(run_dir / CONFIG)
    warn = lambda msg: print(msg, file=sys.stderr) if msg.startswith("warning") else None  # noqa: E731
    return Trainer(cfg, run_dir, resume=True, progress=False, log=warn, readonly=True)


def _phase_episode(cfg: TrainConfig, phase: int | None, default: int) -> tuple[int, int]:
    """An episode index inside ``phase`` (and the phase index) for a config's schedule."""
    cps = cfg.resolved_change_points
    if phase is None:
        return default, int(np.searchsorted(cps, default, side="right"))
    if not 0 <= phase <= len(cps):
        raise ConfigError(f"--phase must be in 0..{len(cps)} for {cfg.scenario}, got {phase}")
    return (0 if phase == 0 else cps[phase - 1]), phase


def evaluate_run(run_dir: str | Path, episodes: int = 100, phase: int | None = None) -> dict[str, Any]:
    """Greedy team returns per run of a run directory's latest checkpoint."""
    trainer = load_trainer(run_dir)
    ep, ph = _phase_episode(trainer.cfg, phase, max(0, trainer.state.episode - 1))
    per_run = trainer.greedy_returns(episodes, phase_episode=ep)
    return {
        "per_run": per_run,
        "mean": float(per_run.mean()),
        "std": float(per_run.std()),
        "phase": ph,
        "checkpoint_episode": trainer.state.episode,
    }


def render_run(
    run_dir: str | Path, out_dir: str | Path, seed: int = 0, run_index: int = 0, overwrite: bool = False
) -> list[Path]:
    """GIFs of one greedy episode per phase of a run's checkpoint (``episode-phase<k>.gif``).

    ``out_dir`` must be new, empty, a run directory, or a folder render wrote before
    (:func:`macph.outdir.claim_output_folder`); ``overwrite`` moves anything else there to a dated sibling."""
    trainer = load_trainer(run_dir)
    cfg = trainer.cfg
    if not 0 <= run_index < cfg.runs:
        raise ConfigError(f"--run-index must be in 0..{cfg.runs - 1}, got {run_index}")
    out = check_out_text("--out", out_dir)
    assert out is not None
    log = lambda msg: print(msg, file=sys.stderr)  # noqa: E731
    with output_folder(out, "--out", RENDER_NAMES, overwrite, log=log, run_dirs=True) as written:
        render = _render_external if cfg.env is not None else _render
        written += render(trainer, out, seed, run_index)
    return written


def _render(trainer: Trainer, out_dir: Path, seed: int, run_index: int) -> list[Path]:
    """``episode-phase<k>.gif``: one greedy episode of a built-in scenario per phase."""
    from macph.envs.render import render_world, save_gif

    cfg = trainer.cfg
    out_dir.mkdir(parents=True, exist_ok=True)
    paths = []
    for ph in range(len(cfg.resolved_change_points) + 1):
        ep, _ = _phase_episode(cfg, ph, 0)
        env = make_env(cfg, num_worlds=cfg.runs, seed=seed)
        obs = env.reset(ep)
        frames = [render_world(env, world=run_index)]
        for _ in range(cfg.episode_length):
            obs, _, _ = env.step(trainer.learner.act(obs, explore=False))
            frames.append(render_world(env, world=run_index))
        path = out_dir / f"episode-phase{ph}.gif"
        save_gif(frames, path)
        paths.append(path)
    return paths


def _render_external(trainer: Trainer, out_dir: Path, seed: int, run_index: int) -> list[Path]:
    """``episode-phase<k>.gif``: one greedy episode of a third-party env per phase (one for a stationary
    env), drawn by its own ``render_mode="rgb_array"`` (only the shown copy is built with it); refused when
    it has none."""
    from macph.envs.render import save_gif

    cfg = trainer.cfg
    try:
        env = make_env(cfg, num_worlds=cfg.runs, seed=seed, render_mode="rgb_array", render_world=run_index)
    except ConfigError as exc:
        raise ConfigError(f"render: {cfg.env} cannot be built with render_mode='rgb_array' ({exc})") from None
    episodes = []
    try:
        for ph in range(len(cfg.resolved_change_points) + 1):
            ep, _ = _phase_episode(cfg, ph, 0)
            obs = env.reset_evaluation(0, phase_episode=ep)  # the same seeded episode in every phase
            frames = [env.render()]
            for _ in range(cfg.episode_length):
                obs, _, _ = env.step(trainer.learner.act(obs, explore=False))
                frames.append(env.render())
            episodes.append(frames)
    finally:
        env.close()
    out_dir.mkdir(parents=True, exist_ok=True)
    return [save_gif(frames, out_dir / f"episode-phase{ph}.gif") for ph, frames in enumerate(episodes)]
