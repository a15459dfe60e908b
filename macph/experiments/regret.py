"""The stale policy's regret ρ of a change kind: how much a policy trained in the paper's world loses when
the world changes under it, on the scale from a reference for the new world down to random.

    ρ = (J_new(π_ref) − J_new(π_old)) / (J_new(π_ref) − J_new(π_rand))

``π_old``: each run of a MADDPG training on the paper's world (a run directory), acting greedily (no
exploration noise, as ``macph eval``); ``π_ref``: the scripted reference told the hidden change
(:mod:`macph.envs.reference`); ``π_rand``: :class:`~macph.envs.reference.RandomPolicy`. Every J is the mean
team return over ``episodes`` episodes of the changed world (a stationary schedule of the kind's phase) with
its 95 % Student-t interval; ρ is computed per run of ``π_old`` and summarised over runs (Student-t, as the
runs are few). ρ ≈ 0: the change costs a stale policy nothing; ρ = 1: it drops to random; ρ > 1: below.

The same numbers for the paper's world itself (``ρ_0``, the stale policy in the world it was trained in)
show how much of ρ is the policy's own gap to the reference rather than the change.

``python -m macph.experiments.regret --navigation RUN_DIR --communication RUN_DIR --out docs/suite.md``
writes the table of ``docs/suite.md`` and ``results/suite-rho/rho.json``.
"""

from __future__ import annotations

import argparse
import json
from pathlib import Path
from typing import Any

import numpy as np

from macph.envs import make_vec_env
from macph.envs.reference import RandomPolicy, ScriptedCommunication, ScriptedNavigation, evaluate, mean_ci
from macph.envs.schedule import Phase, Schedule
from macph.envs.suite import CHANGE_KINDS, RHO_GATE, ChangeKind

__all__ = ["policy_returns", "stale_regret", "regret_table", "check_run", "EVAL_SEED"]

EVAL_SEED = 4_242
"""World seed of the regret evaluation: the same episodes for π_old, π_ref and π_rand."""


def policy_returns(run_dir: str | Path, phase: Phase, episodes: int, seed: int = EVAL_SEED) -> np.ndarray:
    """Greedy team returns ``[R, episodes]`` of every run of a run directory's latest checkpoint in a world
    held in ``phase`` (R runs × ``episodes`` worlds stepped together; run r acts in its own worlds)."""
    from macph.training.api import load_trainer

    trainer = load_trainer(run_dir)
    cfg, learner = trainer.cfg, trainer.learner
    R = cfg.runs
    kwargs: dict[str, Any] = {"n_agents": cfg.n_agents} if cfg.base_scenario == "navigation" else {}
    env = make_vec_env(
        cfg.base_scenario, R * episodes, seed, convention=cfg.convention, schedule=Schedule.stationary(phase), **kwargs
    )
    obs = env.reset(0)
    total = np.zeros(R * episodes)
    for _ in range(env.episode_length):
        act = learner.act(obs.reshape(R, episodes, *obs.shape[1:]), explore=False)
        obs, rew, _ = env.step(act.reshape(R * episodes, *act.shape[2:]))
        total += rew.mean(axis=1, dtype=np.float64)
    return total.reshape(R, episodes)


def _reference(scenario: str) -> ScriptedNavigation | ScriptedCommunication:
    return ScriptedNavigation() if scenario == "navigation" else ScriptedCommunication()


def stale_regret(run_dir: str | Path, kind: ChangeKind | None, scenario: str, episodes: int = 1000) -> dict[str, Any]:
    """ρ of ``kind`` (None: the paper's world itself, ρ_0) for the runs of ``run_dir``: every J with its CI,
    ρ per run and over runs."""
    phase = Phase() if kind is None else kind.as_phase()
    sched = Schedule.stationary(phase)
    old = policy_returns(run_dir, phase, episodes)  # [R, episodes]
    ref = evaluate(_reference(scenario), scenario, episodes, EVAL_SEED, schedule=sched)
    rnd = evaluate(RandomPolicy(EVAL_SEED), scenario, episodes, EVAL_SEED, schedule=sched)
    j_old = old.mean(axis=1)
    rho = (ref["mean"] - j_old) / (ref["mean"] - rnd["mean"])
    return {
        "scenario": scenario,
        "kind": "paper world (no change)" if kind is None else kind.name,
        "phase": phase.to_dict(),
        "episodes": episodes,
        "eval_seed": EVAL_SEED,
        "policy_run": str(run_dir),
        "j_ref": {k: ref[k] for k in ("mean", "ci_low", "ci_high", "n")},
        "j_rand": {k: rnd[k] for k in ("mean", "ci_low", "ci_high", "n")},
        "j_old_per_run": [float(x) for x in j_old],
        "j_old_per_run_ci": [mean_ci(r) for r in old],
        "j_old": mean_ci(j_old),
        "rho_per_run": [float(x) for x in rho],
        "rho": mean_ci(rho),
    }


def _ci(d: dict[str, float], fmt: str = ".2f") -> str:
    return f"{d['mean']:{fmt}} [{d['ci_low']:{fmt}}, {d['ci_high']:{fmt}}]"


def regret_table(rows: list[dict[str, Any]]) -> str:
    """The Markdown table of ``docs/suite.md``."""
    lines = [
        "| scenario | change kind | J_new(π_ref) [95% CI] | J_new(π_old), mean of runs [95% CI] | J_new(π_rand) [95% CI] "
        "| ρ per run | ρ [95% CI over runs] | in the suite (ρ ≥ 0.5) |",
        "|---|---|---|---|---|---|---|---|",
    ]
    for r in rows:
        base = r["kind"].startswith("paper world")
        key = (r["scenario"], r["kind"])
        keep = "-" if base else ("yes" if CHANGE_KINDS[key].in_suite else "no")
        lines.append(
            f"| {r['scenario']} | {r['kind']} | {_ci(r['j_ref'])} | {_ci(r['j_old'])} | {_ci(r['j_rand'])} | "
            f"{', '.join(f'{x:.2f}' for x in r['rho_per_run'])} | {_ci(r['rho'])} | {keep} |"
        )
    return "\n".join(lines)


def check_run(run_dir: str | Path, scenario: str) -> None:
    """Refuse (:class:`ValueError`, one line) what cannot be the stale policy of ``scenario``: a path that is no
    run directory, a run without a checkpoint, a third-party env's run, or a run of another scenario. Reads
    the run's config only: nothing is built."""
    from macph.rundir import CONFIG, has_checkpoint
    from macph.training.config import load_config

    flag, path = f"--{scenario}", Path(run_dir)
    if not path.exists():
        raise ValueError(f"{flag} {path} does not exist")
    if not path.is_dir():
        raise ValueError(f"{flag} {path} is a file, not a run directory")
    if not (path / CONFIG).is_file():
        raise ValueError(f"{flag} {path} holds no run (no {CONFIG}): name the run directory of a MADDPG training")
    cfg = load_config(path / CONFIG)
    if cfg.env is not None:
        raise ValueError(f"{flag} {path} is a run of the third-party env {cfg.env}, not of the paper's {scenario}")
    if cfg.base_scenario != scenario:
        raise ValueError(f"{flag} {path} is a {cfg.base_scenario} run, not a {scenario} one")
    if not has_checkpoint(path):
        raise ValueError(f"{flag} {path} holds no checkpoint yet: there is no trained policy to evaluate")


def main(argv: list[str] | None = None) -> int:
    """The command; a bad input is one line ``error: ...`` on stderr and exit status 2, nothing written."""
    import sys

    from macph.rundir import RunDirError
    from macph.training.checkpoint import CheckpointError

    ap = argparse.ArgumentParser(prog="python -m macph.experiments.regret", description=__doc__.splitlines()[0])
    ap.add_argument("--navigation", help="run directory of a MADDPG training on the paper's navigation world")
    ap.add_argument("--communication", help="run directory of a MADDPG training on the paper's communication world")
    ap.add_argument("--episodes", type=int, default=1000)
    ap.add_argument("--json", default="results/suite-rho/rho.json")
    a = ap.parse_args(argv)
    runs = [(sc, d) for sc, d in (("navigation", a.navigation), ("communication", a.communication)) if d is not None]
    try:  # every input checked before the first ρ is computed or printed
        if not runs:
            raise ValueError("name at least one run: --navigation RUN_DIR and/or --communication RUN_DIR")
        if a.episodes < 1:
            raise ValueError(f"--episodes must be at least 1, got {a.episodes}")
        for scenario, run_dir in runs:
            check_run(run_dir, scenario)
        out = Path(a.json)
        if out.is_dir():
            raise ValueError(f"--json {out} is a folder; name the file to write")
        rows = []
        for scenario, run_dir in runs:
            rows.append(stale_regret(run_dir, None, scenario, a.episodes))
            for (sc, _), kind in CHANGE_KINDS.items():
                if sc == scenario:
                    rows.append(stale_regret(run_dir, kind, scenario, a.episodes))
                    print(f"{scenario} {kind.name}: rho {_ci(rows[-1]['rho'])}", flush=True)
        out.parent.mkdir(parents=True, exist_ok=True)
        cmd = "python -m macph.experiments.regret " + " ".join(argv if argv is not None else sys.argv[1:])
        out.write_text(json.dumps({"command": cmd, "rho_gate": RHO_GATE, "rows": rows}, indent=1) + "\n")
    except (ValueError, RunDirError, CheckpointError, OSError) as exc:  # ConfigError is a ValueError
        msg = f"{exc.strerror}: {exc.filename}" if isinstance(exc, OSError) and exc.strerror else str(exc)
        print(f"error: {' '.join(msg.split())}", file=sys.stderr)
        return 2
    print(regret_table(rows))
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
