"""What each adaptation mechanism adds to MADDPG's update (docs/readings.md, "Adaptation mechanisms").

Navigation shapes (N = 3, obs 18, one 5-way head), R = 5 runs, B = 1024, the paper's buffers filled with
random transitions (``bench/update_speed.py``'s), eager fp32. Every configuration is timed in the same call,
alternating, ``--rounds`` rounds of ``--iters`` updates each, and the median per update is reported with its
ratio to plain MADDPG's:

- ERE and LayerNorm + weight decay act at every update and are timed as they are;
- resets, shrink-and-perturb and ReDo act once every K updates (2,000, 2,000, 1,000): they are timed with
  ``every = 1`` so that every update pays the event, and the event's cost (that time minus plain MADDPG's)
  is amortised over the published interval.

Usage: ``python bench/mechanism_cost.py [--iters 20] [--rounds 3]`` (one thread; about a minute).
"""

from __future__ import annotations

import argparse
import statistics
import sys
import time
from pathlib import Path

import torch

sys.path.insert(0, str(Path(__file__).resolve().parents[1]))

from bench.update_speed import SPEC, make_filled_buffer  # noqa: E402
from macph.learner import Learner  # noqa: E402
from macph.training.config import build_config  # noqa: E402

R = 5
CONFIGS: dict[str, tuple[dict, int]] = {
    # name -> (learner overrides, the interval its event is amortised over; 1 = acts at every update)
    "maddpg": ({}, 1),
    "ere": ({"learner.ere.enabled": True}, 1),
    "lnwd": (
        {"learner.apsn.layer_norm": True, "learner.critic_layer_norm": True, "learner.weight_decay.enabled": True},
        1,
    ),
    "reset (every update)": ({"learner.reset.enabled": True, "learner.reset.every": 1}, 2000),
    "shrink_perturb (every update)": (
        {"learner.shrink_perturb.enabled": True, "learner.shrink_perturb.every": 1},
        2000,
    ),
    "redo (every update)": ({"learner.redo.enabled": True, "learner.redo.every": 1}, 1000),
}


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--iters", type=int, default=20)
    ap.add_argument("--rounds", type=int, default=3)
    args = ap.parse_args()
    torch.set_num_threads(1)
    learners, buffers = {}, {}
    for name, (over, _) in CONFIGS.items():
        cfg = build_config("maddpg", "navigation", overrides=over).learner
        learners[name] = Learner(cfg, SPEC, R, seed=0)
        key = (cfg.replay.kind, cfg.replay.recent)
        if key not in buffers:
            buffers[key] = make_filled_buffer(cfg.replay, R)
        learners[name]._bench_buffer = buffers[key]  # type: ignore[attr-defined]
    times: dict[str, list[float]] = {n: [] for n in CONFIGS}
    for _ in range(args.rounds):
        for name, L in learners.items():
            buf = L._bench_buffer  # type: ignore[attr-defined]
            L.update(buf, 0.5)  # warm-up
            for _ in range(args.iters):
                t = time.perf_counter()
                L.update(buf, 0.5)
                times[name].append((time.perf_counter() - t) * 1e3)
    base = statistics.median(times["maddpg"])
    print(f"MADDPG navigation, R = {R}, B = 1024, eager fp32, one thread; median of {args.rounds} x {args.iters}\n")
    print("| mechanism | ms per update (median) | event cost, ms | amortised ms per update | vs MADDPG |")
    print("|---|---|---|---|---|")
    for name, (_, every) in CONFIGS.items():
        med = statistics.median(times[name])
        if every == 1:
            print(f"| {name} | {med:.1f} | - | {med:.1f} | {med / base:.3f}× |")
        else:
            event = med - base  # below 0: the event costs less than the noise between configurations
            amort = base + max(event, 0.0) / every
            ev = f"{event:.1f}" if event > 0 else f"below noise ({event:.1f})"
            print(f"| {name.split(' ')[0]} (every {every:,}) | {med:.1f} | {ev} | {amort:.2f} | {amort / base:.3f}× |")


if __name__ == "__main__":
    main()
