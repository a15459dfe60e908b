"""Compiled against eager: every statistic and parameter of a 30-update trajectory, same seed, same buffer.

Builds two learners with the same seed (``learner.compile`` false and true), fills one replay buffer with
random transitions (navigation shapes by default: N = 3, obs 18, one 5-way head, B = 1024, R = 5), and
runs ``--updates`` updates of each from its own copy of that buffer, so both sample with the same
generator and priorities. After every update it compares every returned statistic and, at the end, every
parameter, target, Adam moment and the exploration state, and prints the largest relative difference
``|a − b| / max(|b|, floor)`` of each (``floor`` keeps values near zero from dominating; default 1e-3).
The issue's bar is 1e-5.

Usage: ``python bench/compile_equivalence.py [--presets macph,maddpg,matd3] [--runs 5] [--updates 30]``.
"""

from __future__ import annotations

import argparse
import sys
import time
from pathlib import Path

import numpy as np
import torch

sys.path.insert(0, str(Path(__file__).resolve().parents[1]))

from macph.learner import Learner, make_preset  # noqa: E402
from macph.spec import EnvSpec  # noqa: E402

SPECS = {
    "navigation": EnvSpec(n_agents=3, obs_dim=18, act_heads=(5,)),
    "communication": EnvSpec(n_agents=2, obs_dim=21, act_heads=(5, 10)),
}


def filled_buffer(cfg, spec: EnvSpec, R: int, n: int, seed: int = 0):
    from macph.buffers.replay import make_buffer

    buf = make_buffer(
        cfg.replay, R, spec.n_agents, spec.obs_dim, spec.act_dim, seed, groups=cfg.agent_groups(spec.n_agents)
    )
    rng = np.random.default_rng(seed)
    N, od, ad = spec.n_agents, spec.obs_dim, spec.act_dim
    for _ in range(n):
        buf.add(
            rng.standard_normal((R, N, od), dtype=np.float32),
            rng.dirichlet(np.ones(ad), size=(R, N)).astype(np.float32),
            rng.standard_normal((R, N), dtype=np.float32),
            rng.standard_normal((R, N, od), dtype=np.float32),
            np.zeros((R, N), np.float32),
        )
    return buf


def rel(a: torch.Tensor, b: torch.Tensor, floor: float) -> float:
    a, b = a.detach().double(), b.detach().double()
    return float(((a - b).abs() / b.abs().clamp(min=floor)).max()) if a.numel() else 0.0


def flat_state(L: Learner) -> dict[str, torch.Tensor]:
    out = {}
    for name in ("actor", "critic", "actor_target", "critic_target"):
        for k, p in enumerate(getattr(L, name)):
            out[f"{name}[{k}]"] = p
    for oname in ("opt_actor", "opt_critic"):
        for k, st in enumerate(getattr(L, oname).state.values()):
            out[f"{oname}.exp_avg[{k}]"] = st["exp_avg"]
            out[f"{oname}.exp_avg_sq[{k}]"] = st["exp_avg_sq"]
    for k, v in L.exploration.state_dict().items():
        if isinstance(v, torch.Tensor):
            out[f"exploration.{k}"] = v
    return out


def compare(preset: str, scenario: str, R: int, updates: int, floor: float, batch: int, fill: int, **over) -> float:
    spec = SPECS[scenario]
    cfgs = [make_preset(preset, batch_size=batch, replay={"capacity": fill}, compile=c, **over) for c in (False, True)]
    bufs = [filled_buffer(cfgs[0], spec, R, fill) for _ in cfgs]  # two identical buffers (same seeds)
    learners = [Learner(c, spec, R, seed=7) for c in cfgs]
    t0 = time.perf_counter()
    worst_stat, worst_name = 0.0, ""
    for u in range(updates):
        stats = [L.update(b, 0.4 + 0.01 * u) for L, b in zip(learners, bufs)]
        for k in stats[0]:
            r = rel(stats[1][k].float(), stats[0][k].float(), floor)
            if r > worst_stat:
                worst_stat, worst_name = r, f"{k} (update {u})"
    s0, s1 = flat_state(learners[0]), flat_state(learners[1])
    worst_p, worst_pname = max(((rel(s1[k], s0[k], floor), k) for k in s0), default=(0.0, ""))
    comp = learners[1]._fns
    print(
        f"{preset:10s} {scenario:13s} R={R} {updates} updates: statistics max rel {worst_stat:.2e} ({worst_name}); "
        f"state max rel {worst_p:.2e} ({worst_pname}); compiled={comp.compiled} compile {comp.compile_seconds:.1f} s; "
        f"wall {time.perf_counter() - t0:.0f} s",
        flush=True,
    )
    return max(worst_stat, worst_p)


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--presets", default="macph")
    ap.add_argument("--scenarios", default="navigation")
    ap.add_argument("--runs", type=int, default=5)
    ap.add_argument("--updates", type=int, default=30)
    ap.add_argument("--batch", type=int, default=1024)
    ap.add_argument("--fill", type=int, default=5000)
    ap.add_argument("--floor", type=float, default=1e-3)
    ap.add_argument("--threads", type=int, default=1)
    a = ap.parse_args()
    torch.set_num_threads(a.threads)
    worst = 0.0
    for scenario in a.scenarios.split(","):
        for preset in a.presets.split(","):
            worst = max(worst, compare(preset, scenario, a.runs, a.updates, a.floor, a.batch, a.fill))
    print(f"largest relative difference: {worst:.2e} ({'within' if worst <= 1e-5 else 'OUTSIDE'} 1e-5)")


if __name__ == "__main__":
    main()
