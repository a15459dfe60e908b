"""The teammate change's regret ρ: one agent of a trained team replaced, hidden, by a partner the team never
trained with (docs/suite.md, "The teammate change").

    ρ = (J(π_ref ∘ partner) − J(π_old ∘ partner)) / (J(π_ref ∘ partner) − J(π_rand))

in the paper's world, ``∘ partner`` meaning agent i's actions come from the partner: a uniform random agent
(:class:`~macph.envs.reference.RandomPolicy`), the scripted reference's own agent i, or agent i of another run
of the same training (another seed: a partner trained for the same role with other teammates). π_old is each
run of a MADDPG training on the paper's world acting greedily (as :mod:`macph.experiments.regret`); π_ref the
scripted reference for the other agents, told who the partner is only in that it keeps acting beside it (its
landmark assignment is the paper's); π_rand the uniform random team. ρ_0 (the same team unchanged) is the
regret tool's first row. Every J: the mean team return over ``episodes`` episodes of one evaluation seed.

``python -m macph.experiments.teammate --navigation RUN_DIR --communication RUN_DIR`` prints the table of
docs/suite.md and writes ``results/suite-rho/teammate.json``.
"""

from __future__ import annotations

import argparse
import json
from pathlib import Path
from typing import Any

import numpy as np

from macph.envs.reference import Policy, RandomPolicy, ScriptedCommunication, ScriptedNavigation, evaluate, mean_ci
from macph.envs.vec_env import VecEnv

__all__ = ["LearnedTeam", "Swapped", "PARTNERS", "teammate_regret"]

EVAL_SEED = 4_242
"""The regret tool's evaluation seed (:data:`macph.experiments.regret.EVAL_SEED`)."""
PARTNERS = ("random", "scripted", "other seed")
"""The partners a teammate change puts in agent i's place."""


class LearnedTeam(Policy):
    """Run ``run`` of a trained learner acting greedily on the observations (every run acts; run ``run``'s kept)."""

    name = "learned"

    def __init__(self, learner: Any, run: int) -> None:
        self.learner, self.run = learner, int(run)

    def act(self, env: VecEnv, obs: np.ndarray | None = None) -> np.ndarray:
        assert obs is not None
        R = self.learner.R
        a = self.learner.act(np.broadcast_to(obs, (R, *obs.shape)).copy(), explore=False)  # [R, W, N, A]
        return np.ascontiguousarray(a[self.run])


class Swapped(Policy):
    """``team``'s actions with agent ``agent``'s taken from ``partner``."""

    name = "swapped"

    def __init__(self, team: Policy, partner: Policy, agent: int) -> None:
        self.team, self.partner, self.agent = team, partner, int(agent)

    def reset(self, env: VecEnv) -> None:
        self.team.reset(env)
        self.partner.reset(env)

    def act(self, env: VecEnv, obs: np.ndarray | None = None) -> np.ndarray:
        a = np.array(self.team.act(env, obs), dtype=np.float32, copy=True)
        a[:, self.agent] = self.partner.act(env, obs)[:, self.agent]
        return a


def _scripted(scenario: str) -> Policy:
    return ScriptedNavigation() if scenario == "navigation" else ScriptedCommunication()


def teammate_regret(run_dir: str | Path, scenario: str, episodes: int = 1000) -> list[dict[str, Any]]:
    """ρ of every (partner, agent) for the runs of ``run_dir`` (a MADDPG training on ``scenario``'s paper world)."""
    from macph.training.api import load_trainer

    trainer = load_trainer(run_dir)
    learner, R, N = trainer.learner, trainer.cfg.runs, trainer.spec.n_agents
    kw: dict[str, Any] = {"n_agents": N} if scenario == "navigation" else {}

    def j(policy: Policy) -> float:
        return float(evaluate(policy, scenario, episodes, EVAL_SEED, **kw)["mean"])

    rand = j(RandomPolicy(EVAL_SEED))
    rows = []
    for partner in PARTNERS:
        for i in range(N):
            old, ref = [], []
            for r in range(R):
                if partner == "random":
                    p: Policy = RandomPolicy(EVAL_SEED + 1)
                elif partner == "scripted":
                    p = _scripted(scenario)
                else:
                    p = LearnedTeam(learner, (r + 1) % R)  # agent i of another run: another seed's partner
                old.append(j(Swapped(LearnedTeam(learner, r), p, i)))
                ref.append(j(Swapped(_scripted(scenario), p, i)))
            o, f = np.array(old), np.array(ref)
            rho = (f - o) / (f - rand)
            rows.append(
                {
                    "scenario": scenario,
                    "partner": partner,
                    "agent": i,
                    "j_ref_per_run": f.tolist(),
                    "j_old_per_run": o.tolist(),
                    "j_rand": rand,
                    "rho_per_run": rho.tolist(),
                    "rho": mean_ci(rho),
                    "episodes": episodes,
                    "eval_seed": EVAL_SEED,
                    "policy_run": str(run_dir),
                }
            )
            print(f"{scenario} partner={partner} agent={i}: rho {rows[-1]['rho']['mean']:.2f}", flush=True)
    return rows


def table(rows: list[dict[str, Any]], rho0: dict[str, float], gate: float = 0.5) -> str:
    """The Markdown table of docs/suite.md: ρ, ρ − ρ_0 and whether the change's own cost passes the gate."""
    lines = [
        "| scenario | partner | agent | J(π_ref ∘ partner), mean of runs | J(π_old ∘ partner), mean of runs | J(π_rand) "
        "| ρ per run | ρ [95% CI over runs] | ρ − ρ_0 | in the suite (ρ − ρ_0 ≥ 0.5) |",
        "|---|---|---|---|---|---|---|---|---|---|",
    ]
    for r in rows:
        rho = r["rho"]
        own = rho["mean"] - rho0[r["scenario"]]
        lines.append(
            f"| {r['scenario']} | {r['partner']} | {r['agent']} | {np.mean(r['j_ref_per_run']):.2f} | "
            f"{np.mean(r['j_old_per_run']):.2f} | {r['j_rand']:.2f} | {', '.join(f'{x:.2f}' for x in r['rho_per_run'])} | "
            f"{rho['mean']:.2f} [{rho['ci_low']:.2f}, {rho['ci_high']:.2f}] | {own:.2f} | {'yes' if own >= gate else 'no'} |"
        )
    return "\n".join(lines)


def main(argv: list[str] | None = None) -> int:
    ap = argparse.ArgumentParser(prog="python -m macph.experiments.teammate", description=__doc__.splitlines()[0])
    ap.add_argument("--navigation", help="run directory of a MADDPG training on the paper's navigation world")
    ap.add_argument("--communication", help="run directory of a MADDPG training on the paper's communication world")
    ap.add_argument("--episodes", type=int, default=1000)
    ap.add_argument("--rho", default="results/suite-rho/rho.json", help="the regret tool's JSON (for ρ_0)")
    ap.add_argument("--json", default="results/suite-rho/teammate.json")
    a = ap.parse_args(argv)
    if a.episodes < 1:
        ap.error(f"--episodes must be >= 1, got {a.episodes}")
    rho0 = {
        r["scenario"]: r["rho"]["mean"]
        for r in json.loads(Path(a.rho).read_text())["rows"]
        if r["kind"].startswith("paper world")
    }
    rows = []
    for scenario, run_dir in (("navigation", a.navigation), ("communication", a.communication)):
        if run_dir is not None:
            rows += teammate_regret(run_dir, scenario, a.episodes)
    cmd = "python -m macph.experiments.teammate " + " ".join(argv if argv is not None else __import__("sys").argv[1:])
    Path(a.json).parent.mkdir(parents=True, exist_ok=True)
    Path(a.json).write_text(json.dumps({"command": cmd, "rho0": rho0, "rows": rows}, indent=1) + "\n")
    print(table(rows, rho0))
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
