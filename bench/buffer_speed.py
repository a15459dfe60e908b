"""Benchmark: replay sampling, gathering and priority updates at paper scale.

Run: ``python bench/buffer_speed.py [--capacity 1000000] [--quick]``. Navigation shapes (N=3,
obs 18, act 5), B = 1024, |T| = 128, for each kind at R in {1, 5}. The buffer is filled to capacity
by writing the ring directly (a million ``add`` calls would take longer than the measurement),
priorities are random (so tree descents take varied paths), and ``add`` is timed separately.
Prints a Markdown table of milliseconds per call (median and min of repeats) and bytes per
transition. ``--threads 1`` (the default) gives the most stable numbers on a busy 2-core machine.
"""

from __future__ import annotations

import argparse
import time

import numpy as np
import torch

from macph.buffers import PrioritisedReplay, ReplayBuffer, ReplayConfig, make_buffer

N, OBS, ACT, B = 3, 18, 5, 1024


def fill(buf: ReplayBuffer, rng: np.random.Generator) -> None:
    """Fill the whole ring with random transitions and (for PER) random priorities."""
    C = buf.capacity
    step = 1 << 16  # in chunks, to keep the temporary small
    for s in range(0, C, step):
        e = min(C, s + step)
        buf._np[s:e] = rng.random((e - s,) + buf._np.shape[1:], dtype=np.float32)
    buf._size, buf._ptr = C, 0
    if isinstance(buf, PrioritisedReplay):
        buf._pending = 0
        buf.tree.set_leaves(rng.random((buf.num_trees, C)) + 1e-3)
        buf._max_p[:] = 2.0


def timed(fn, repeats: int) -> str:
    """ "median (min)" milliseconds per call over ``repeats`` calls (after one warm-up)."""
    fn()
    ts = []
    for _ in range(repeats):
        t0 = time.perf_counter()
        fn()
        ts.append(time.perf_counter() - t0)
    return f"{1e3 * float(np.median(ts)):.2f} ({1e3 * min(ts):.2f})"


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    ap.add_argument("--capacity", type=int, default=1_000_000)
    ap.add_argument("--quick", action="store_true", help="fewer repeats")
    ap.add_argument("--threads", type=int, default=1, help="torch threads (the gathers use them)")
    args = ap.parse_args()
    repeats = 5 if args.quick else 30
    torch.set_num_threads(args.threads)
    rng = np.random.default_rng(0)
    print(f"capacity {args.capacity:,}, N={N}, obs {OBS}, act {ACT}, B={B}, torch threads {torch.get_num_threads()}\n")
    print(
        "| kind | R | sample ms, median (min) | update_priorities ms | add us | bytes/transition/run | GB at capacity |"
    )
    print("|---|---|---|---|---|---|---|")
    for kind in ("uniform", "prioritised", "composite"):
        for R in (1, 5):
            buf = make_buffer(ReplayConfig(kind=kind, capacity=args.capacity), R, N, OBS, ACT, seed=0)
            obs = rng.random((R, N, OBS), dtype=np.float32)
            act = rng.random((R, N, ACT), dtype=np.float32)
            rew = rng.random((R, N), dtype=np.float32)
            done = np.zeros((R, N), dtype=np.float32)
            t0 = time.perf_counter()
            n_add = 2000
            for _ in range(n_add):
                buf.add(obs, act, rew, obs, done)
            add_us = 1e6 * (time.perf_counter() - t0) / n_add
            fill(buf, rng)
            sample_ms = timed(lambda buf=buf: buf.sample(B, 0.5), repeats)
            batch = buf.sample(B, 0.5)
            td = torch.rand(R, N, B)
            upd_ms = timed(lambda buf=buf, batch=batch, td=td: buf.update_priorities(batch.indices, td), repeats)
            print(
                f"| {kind} | {R} | {sample_ms} | {upd_ms} | {add_us:.1f} | "
                f"{buf.bytes_per_transition} | {buf.nbytes / 1e9:.2f} |"
            )
            del buf, batch


if __name__ == "__main__":
    main()
