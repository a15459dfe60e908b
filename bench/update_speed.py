"""Milliseconds per batched learner update, for every preset, at R = 1 and R = 5 runs.

Navigation shapes (N = 3, obs 18, one 5-way head), B = 1024, real buffers from ``macph.buffers``
filled with random transitions to capacity 50,000; the timed update includes ``buffer.sample`` and
``buffer.update_priorities``.

Besides wall time, the script counts the update's floating-point operations in matrix products
(``torch.utils.flop_counter`` over one update: forward and backward bmm/baddbmm, the bulk of the
arithmetic; elementwise work is not counted) and divides them by this machine's measured
``torch.bmm`` rate on the update's own layer shapes. ``ideal ms`` is what the update would take if
it ran only its matmuls at that rate; ``eff`` = ideal / median says how much of the time goes into
the arithmetic (the rest: elementwise ops, gathers in sampling, sum-tree work, Python and dispatch).

Timings are wall-clock on whatever else the machine runs: with 2 cores shared, intra-op threads
that get descheduled make single updates many times slower, so read ``min ms`` as the undisturbed
cost and ``median ms`` as the typical one, and rerun when they differ a lot.

Usage: ``python bench/update_speed.py [--threads T] [--iters K] [--presets a,b] [--runs 1,5]``.
Target (docs/speed.md): MACPH update at R = 5 <= 60 ms.
"""

from __future__ import annotations

import argparse
import dataclasses
import platform
import statistics
import sys
import time
from pathlib import Path

import numpy as np
import torch
from torch.utils.flop_counter import FlopCounterMode

sys.path.insert(0, str(Path(__file__).resolve().parents[1]))

from macph.learner import PRESETS, Learner, make_preset  # noqa: E402
from macph.spec import EnvSpec  # noqa: E402

SPEC = EnvSpec(n_agents=3, obs_dim=18, act_heads=(5,))
CAPACITY = 50_000
B = 1024


def make_filled_buffer(replay_cfg, R: int, seed: int = 0):
    from macph.buffers.replay import make_buffer

    buf = make_buffer(replay_cfg, R, SPEC.n_agents, SPEC.obs_dim, SPEC.act_dim, seed)
    rng = np.random.default_rng(seed)
    N, od, ad = SPEC.n_agents, SPEC.obs_dim, SPEC.act_dim
    chunk = 1000
    for _ in range(0, CAPACITY, chunk):
        obs = rng.standard_normal((chunk, R, N, od), dtype=np.float32)
        act = rng.dirichlet(np.ones(ad), size=(chunk, R, N)).astype(np.float32)
        rew = rng.standard_normal((chunk, R, N), dtype=np.float32)
        nxt = rng.standard_normal((chunk, R, N, od), dtype=np.float32)
        done = np.zeros((R, N), np.float32)
        for k in range(chunk):
            buf.add(obs[k], act[k], rew[k], nxt[k], done)
    return buf


def matmul_rate(R: int, reps: int = 30) -> float:
    """GFLOP/s of torch.bmm on the update's layer shapes (G = R·N groups), flop-weighted mix.

    Each shape's time is its fastest call: on a shared machine the minimum is the least disturbed
    estimate of what the hardware can do.
    """
    G = R * SPEC.n_agents
    shapes = [  # (rows, fan_in, fan_out)
        (B, 69, 64),
        (B, 64, 64),
        (B, 64, 1),  # critic on [obs, act]
        (3 * B, 18, 64),
        (3 * B, 64, 64),
        (3 * B, 64, 5),  # target actors on every batch's next obs
        (B, 18, 64),
        (B, 64, 5),  # actor
    ]
    total_flops, total_t = 0.0, 0.0
    for rows, fi, fo in shapes:
        x, w = torch.randn(G, rows, fi), torch.randn(G, fi, fo)
        for _ in range(3):
            torch.bmm(x, w)
        best = float("inf")
        for _ in range(reps):
            t = time.perf_counter()
            torch.bmm(x, w)
            best = min(best, time.perf_counter() - t)
        total_t += best
        total_flops += 2.0 * G * rows * fi * fo
    return total_flops / total_t / 1e9


def update_flops(learner: Learner, buf) -> float:
    """Matmul FLOPs of one update, averaged over a policy-delay cycle (MATD3 steps its actors every 2nd)."""
    k = learner.cfg.policy_delay
    with FlopCounterMode(display=False) as fc:
        for _ in range(k):
            learner.update(buf, 0.5)
    return float(fc.get_total_flops()) / k


def bench(name: str, R: int, buffers: dict, iters: int, precision: str = "fp32") -> dict:
    """``precision``: ``fp32`` or ``bf16``, with ``+compile`` for ``learner.compile=true`` (its compile is in the
    warm-up, not in the timed updates)."""
    kind, _, comp = precision.partition("+")
    cfg = make_preset(name, replay={"capacity": CAPACITY}, precision=kind, compile=bool(comp))
    key = (cfg.replay.kind, R)
    if key not in buffers:
        buffers[key] = make_filled_buffer(cfg.replay, R)
    buf = buffers[key]
    learner = Learner(cfg, SPEC, R, seed=0)
    for _ in range(3):  # warm-up (allocator, priorities away from their initial max)
        learner.update(buf, 0.5)
    # matmul FLOPs from an eager twin: a dispatch mode around compiled code would count nothing (or recompile)
    flops = update_flops(learner if not comp else Learner(dataclasses.replace(cfg, compile=False), SPEC, R, 0), buf)
    times = []
    for _ in range(iters * cfg.policy_delay):  # whole policy-delay cycles
        t = time.perf_counter()
        learner.update(buf, 0.5)
        times.append(time.perf_counter() - t)
    # the buffer's share: sample + priority update alone
    bt = []
    for _ in range(max(3, iters // 2)):
        t = time.perf_counter()
        b = buf.sample(B, 0.5)
        buf.update_priorities(b.indices, torch.rand(b.indices.shape))
        bt.append(time.perf_counter() - t)
    return {
        "median_ms": 1e3 * statistics.median(times),
        "min_ms": 1e3 * min(times),
        "buffer_ms": 1e3 * statistics.median(bt),
        "gflop": flops / 1e9,
    }


def act_us(R: int, name: str, explore: bool, calls: int = 2000) -> float:
    """Microseconds per ``Learner.act`` call on one observation per run ``[R, N, obs]`` (best of 3)."""
    learner = Learner(make_preset(name), SPEC, R, seed=0)
    obs = np.random.default_rng(0).standard_normal((R, SPEC.n_agents, SPEC.obs_dim)).astype(np.float32)
    for _ in range(200):
        learner.act(obs, explore)
    best = float("inf")
    for _ in range(3):
        t = time.perf_counter()
        for _ in range(calls):
            learner.act(obs, explore)
        best = min(best, (time.perf_counter() - t) / calls)
    return best * 1e6


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    ap.add_argument("--threads", type=int, default=0, help="torch intra-op threads (0: torch's default)")
    ap.add_argument("--iters", type=int, default=15)
    ap.add_argument("--presets", default=",".join(PRESETS))
    ap.add_argument("--runs", default="1,5")
    ap.add_argument(
        "--precision",
        default="fp32",
        help="variants to time side by side: fp32, bf16, fp32+compile, bf16+compile (learner.compile=true)",
    )
    args = ap.parse_args()
    if args.threads:
        torch.set_num_threads(args.threads)
    runs = [int(r) for r in args.runs.split(",")]
    print(f"torch {torch.__version__}, {torch.get_num_threads()} threads, {platform.processor() or platform.machine()}")
    print(f"N=3 obs=18 act=5 B={B} capacity={CAPACITY}; update includes sample + update_priorities\n")
    # The matmul rate is re-measured beside every timed configuration and the best value is used:
    # a single measurement taken while another process runs would make every ideal time wrong.
    rates = {R: 0.0 for R in runs}
    rows = []
    buffers: dict = {}
    precisions = args.precision.split(",")
    for name in args.presets.split(","):
        for R in runs:
            for prec in precisions:  # side by side, so their ratio is measured under the same load
                rates[R] = max(rates[R], matmul_rate(R, reps=10))
                r = bench(name, R, buffers, args.iters, prec)
                rates[R] = max(rates[R], matmul_rate(R, reps=10))
                label = name if prec == "fp32" else f"{name}/{prec}"
                rows.append((label, R, r))
                print(f"  {label} R={R}: median {r['median_ms']:.1f} ms", file=sys.stderr, flush=True)
    for R in runs:
        print(f"best measured bmm rate at R={R} (G={3 * R} groups): {rates[R]:.1f} GFLOP/s")
    print()
    print(
        f"{'preset':<12} {'R':>2} {'median ms':>10} {'min ms':>8} {'buffer ms':>10} {'GFLOP':>7} {'ideal ms':>9} {'eff':>5}"
    )
    for name, R, r in rows:
        ideal = r["gflop"] / rates[R] * 1e3
        print(
            f"{name:<12} {R:>2} {r['median_ms']:>10.1f} {r['min_ms']:>8.1f} {r['buffer_ms']:>10.1f} "
            f"{r['gflop']:>7.2f} {ideal:>9.1f} {ideal / r['median_ms']:>5.0%}"
        )
    print("\nacting (Learner.act, one world per run), best of 3 x 2000 calls:")
    for R in runs:
        g = act_us(R, "maddpg", True)
        p = act_us(R, "macph", True)
        greedy = act_us(R, "maddpg", False)
        print(f"  R={R}: Gumbel {g:.1f} us, APSN {p:.1f} us, greedy {greedy:.1f} us")
    target = [r for name, R, r in rows if name == "macph" and R == 5]
    if target:
        ok = "meets" if target[0]["median_ms"] <= 60 else "misses"
        print(f"\nMACPH at R=5: {target[0]['median_ms']:.1f} ms median, {ok} the 60 ms target (docs/speed.md)")


if __name__ == "__main__":
    main()
