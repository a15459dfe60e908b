"""Benchmark: lockstep steps of the batched world vs. mpe2's simple_spread_v3 parallel env.

Run: ``python bench/env_speed.py [--quick]``. Timings include physics, observations, rewards and
resets (one reset every 25 steps). Prints a Markdown table.
"""

from __future__ import annotations

import argparse
import importlib
import time

import numpy as np

from macph.envs import make_vec_env


def bench_ours(scenario: str, W: int, min_time: float) -> float:
    """Seconds per lockstep step (all W worlds), resets included."""
    env = make_vec_env(scenario, W, seed=0)
    rng = np.random.default_rng(0)
    acts = rng.uniform(0, 1, (16, W, env.n_agents, env.act_dim)).astype(np.float32)
    env.reset()
    n, ep, t0 = 0, 0, time.perf_counter()
    while True:
        for _ in range(4):
            for t in range(env.episode_length):
                env.step(acts[t & 15])
            ep += 1
            env.reset(ep)
            n += env.episode_length
        el = time.perf_counter() - t0
        if el > min_time:
            return el / n


def bench_mpe2(module_name: str, min_time: float) -> float | None:
    """Seconds per step of one mpe2 parallel env (continuous actions), resets included."""
    try:
        module = importlib.import_module(f"mpe2.{module_name}")
    except ImportError:
        return None
    env = module.parallel_env(continuous_actions=True, max_cycles=25)
    env.reset(seed=0)
    rng = np.random.default_rng(0)
    names = env.possible_agents
    dims = {a: env.action_space(a).shape[0] for a in names}
    acts = [{a: rng.uniform(0, 1, dims[a]).astype(np.float32) for a in names} for _ in range(16)]
    n, t0 = 0, time.perf_counter()
    while True:
        for t in range(25):
            env.step(acts[t & 15])
        env.reset()
        n += 25
        el = time.perf_counter() - t0
        if el > min_time:
            return el / n


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__)
    ap.add_argument("--quick", action="store_true", help="shorter timing windows")
    ap.add_argument("--worlds", type=int, nargs="*", default=[1, 5, 64, 1024])
    args = ap.parse_args()
    min_time = 0.3 if args.quick else 1.5
    rows = []
    for scenario, mod in (("navigation", "simple_spread_v3"), ("communication", "simple_reference_v3")):
        ref = bench_mpe2(mod, min_time)
        if ref is not None:
            rows.append((f"mpe2 {mod}", 1, ref * 1e6, 1.0 / ref, 1.0))
        for W in args.worlds:
            s = bench_ours(scenario, W, min_time)
            ratio = (W / s) / (1.0 / ref) if ref else float("nan")
            rows.append((f"macph {scenario}", W, s * 1e6, W / s, ratio))
    print("| env | W | µs per lockstep step | world-steps/s | × mpe2 |")
    print("|---|---:|---:|---:|---:|")
    for name, W, us, sps, ratio in rows:
        print(f"| {name} | {W} | {us:,.1f} | {sps:,.0f} | {ratio:,.1f} |")


if __name__ == "__main__":
    main()
