"""Compiled against eager: the same update from the same state, and 30 updates each on its own.

Two checks, navigation shapes by default (N = 3, obs 18, one 5-way head, B = 1024, R = 5), one replay buffer
of random transitions per learner (built identically, so both sample the same batches while their priorities
agree):

1. **Same state, one update** (the equivalence of the arithmetic): before each of ``--updates`` updates, the
   compiled learner (and its buffer) is set to the eager learner's state, both run one update, and every
   statistic and every gradient (after clipping) is compared: the largest ``|a − b| / max |b|`` per tensor.
2. **Free running** (how far two float32 orders drift): both learners run ``--updates`` updates from the same
   start, each on its own; the parameters are compared at the end. Beside it, the same for two *eager* learners
   whose only difference is the orientation of the narrow matmuls (``macph.learner.kernels.NARROW``): any change
   of rounding drifts as far, because Adam's first steps are ±lr for every parameter whatever the size of its
   gradient, so a gradient that rounds to the other sign near 0 moves a weight by 2·lr.

Usage: ``python bench/compile_equivalence.py [--presets macph,maddpg] [--runs 5] [--updates 30]``.
"""

from __future__ import annotations

import argparse
import sys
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


def _max_rel(a: torch.Tensor, b: torch.Tensor) -> float:
    """``max |a − b| / max |b|`` (0 for an all-zero pair)."""
    a, b = a.detach().double(), b.detach().double()
    scale = float(b.abs().max()) if b.numel() else 0.0
    return float((a - b).abs().max()) / scale if scale > 0 else float((a - b).abs().max())


def same_state(
    preset: str, scenario: str, R: int, updates: int, batch: int, fill: int, pair: str
) -> tuple[float, float, float]:
    """Check 1: the largest relative difference of the statistics, the critic gradients and the actor gradients
    over ``updates`` updates, each from the same state, for ``pair`` (``compiled``: eager vs compiled;
    ``narrow``: eager vs eager with the narrow matmuls computed plainly, a pure rounding change). The actor's
    gradient is taken after the critic's Adam step, so it also carries that step's amplification of rounding."""
    from macph.learner import kernels

    spec = SPECS[scenario]
    cfgs = [
        make_preset(preset, batch_size=batch, replay={"capacity": fill}, compile=pair == "compiled" and k == 1)
        for k in range(2)
    ]
    bufs = [filled_buffer(cfgs[0], spec, R, fill) for _ in cfgs]
    a, b = (Learner(c, spec, R, seed=7) for c in cfgs)
    worst = [0.0, 0.0, 0.0]
    narrow = kernels.NARROW
    try:
        for u in range(updates):
            b.load_state_dict(a.state_dict())
            bufs[1].load_state_dict(bufs[0].state_dict())
            for p in a.critic + a.actor + b.critic + b.actor:  # compare this update's gradients only
                p.grad = None
            s0 = a.update(bufs[0], 0.4 + 0.01 * u)
            kernels.NARROW = 0 if pair == "narrow" else narrow
            s1 = b.update(bufs[1], 0.4 + 0.01 * u)
            kernels.NARROW = narrow
            worst[0] = max([worst[0]] + [_max_rel(s1[k].float(), s0[k].float()) for k in s0])
            for i, (pa, pb) in enumerate(((a.critic, b.critic), (a.actor, b.actor))):
                for p0, p1 in zip(pa, pb):
                    if p0.grad is not None and p1.grad is not None:
                        worst[1 + i] = max(worst[1 + i], _max_rel(p1.grad, p0.grad))
    finally:
        kernels.NARROW = narrow
    return worst[0], worst[1], worst[2]


def free_running(preset: str, scenario: str, R: int, updates: int, batch: int, fill: int, pair: str) -> float:
    """Check 2: the largest relative parameter difference after ``updates`` free updates of a pair of learners:
    ``compiled`` (eager vs compiled) or ``narrow`` (eager, narrow matmuls oriented vs plain)."""
    from macph.learner import kernels

    spec = SPECS[scenario]
    bufs = []
    learners = []
    for k in range(2):
        cfg = make_preset(preset, batch_size=batch, replay={"capacity": fill}, compile=pair == "compiled" and k == 1)
        bufs.append(filled_buffer(cfg, spec, R, fill))
        learners.append(Learner(cfg, spec, R, seed=7))
    narrow = kernels.NARROW
    try:
        for u in range(updates):
            for k, (L, b) in enumerate(zip(learners, bufs)):
                kernels.NARROW = 0 if pair == "narrow" and k == 1 else narrow
                L.update(b, 0.4 + 0.01 * u)
    finally:
        kernels.NARROW = narrow
    s0, s1 = flat_state(learners[0]), flat_state(learners[1])
    return max(_max_rel(s1[k], s0[k]) for k in s0)


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--presets", default="macph,maddpg,matd3")
    ap.add_argument("--scenarios", default="navigation")
    ap.add_argument("--runs", type=int, default=5)
    ap.add_argument("--updates", type=int, default=30)
    ap.add_argument("--batch", type=int, default=1024)
    ap.add_argument("--fill", type=int, default=5000)
    ap.add_argument("--threads", type=int, default=1)
    a = ap.parse_args()
    torch.set_num_threads(a.threads)
    print(f"R={a.runs}, B={a.batch}, {a.updates} updates, torch {torch.__version__}; max |a - b| / max |b| per tensor")
    print(
        "| preset | scenario | pair | same state: statistics | same state: critic gradients | same state: actor "
        "gradients | free running: parameters |"
    )
    print("|---|---|---|---|---|---|---|")
    worst = 0.0
    for scenario in a.scenarios.split(","):
        for preset in a.presets.split(","):
            for pair, label in (
                ("compiled", "compiled vs eager"),
                ("narrow", "eager: oriented vs plain narrow matmuls"),
            ):
                st, cg, ag = same_state(preset, scenario, a.runs, a.updates, a.batch, a.fill, pair)
                fr = free_running(preset, scenario, a.runs, a.updates, a.batch, a.fill, pair)
                if pair == "compiled":
                    worst = max(worst, st, cg)
                print(f"| {preset} | {scenario} | {label} | {st:.1e} | {cg:.1e} | {ag:.1e} | {fr:.1e} |", flush=True)
    verdict = "within" if worst <= 1e-5 else "OUTSIDE"
    print(f"\ncompiled, same state, statistics and critic gradients, largest: {worst:.1e} ({verdict} 1e-5)")


if __name__ == "__main__":
    main()
