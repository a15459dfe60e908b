"""Steps per second of a VMAS scenario through macph's ``vmas:<scenario>`` env against VMAS stepped alone.

Both sides step the same batch of W worlds (one VMAS ``Environment(num_envs=W)``) for whole episodes of
``max_steps`` steps, with actions drawn before the clock starts: VMAS alone takes them as its per-agent torch
tensors, macph's :class:`~macph.envs.vmas_env.VmasVecEnv` as the ``[W, N, act_dim]`` numpy array the trainer
hands it (and returns numpy observations, rewards and flags). Interleaved repeats, the median of each; the
ratio is macph's time over VMAS's (target: at most 1.5)::

    python bench/vmas_speed.py --scenario balance --worlds 10 100 1000 --episodes 4 --repeats 3
"""

from __future__ import annotations

import argparse
import json
import statistics
import time

import numpy as np
import torch


def _vmas_alone(scenario: str, worlds: int, steps: int, episodes: int, continuous: bool, kw: dict) -> float:
    import vmas

    env = vmas.make_env(
        scenario, num_envs=worlds, device="cpu", continuous_actions=continuous, max_steps=steps, seed=0, **kw
    )
    gen = torch.Generator().manual_seed(0)
    acts = []
    for agent in env.agents:
        space = env.get_agent_action_space(agent)
        if continuous:
            low, high = torch.as_tensor(space.low), torch.as_tensor(space.high)
            acts.append([low + (high - low) * torch.rand((worlds, len(low)), generator=gen) for _ in range(steps)])
        else:
            acts.append([torch.randint(0, int(space.n), (worlds,), generator=gen) for _ in range(steps)])
    t0 = time.perf_counter()
    for ep in range(episodes):
        env.reset(seed=ep)
        for t in range(steps):
            env.step([a[t] for a in acts])
    return time.perf_counter() - t0


def _macph(scenario: str, worlds: int, steps: int, episodes: int, continuous: bool, kw: dict) -> float:
    from macph.envs.vmas_env import VmasVecEnv

    env = VmasVecEnv(
        f"vmas:{scenario}", worlds, seed=0, env_kwargs={"max_steps": steps, "continuous_actions": continuous, **kw}
    )
    rng = np.random.default_rng(0)
    acts = rng.uniform(-1, 1, (steps, worlds, env.n_agents, env.act_dim)).astype(np.float32)
    t0 = time.perf_counter()
    for ep in range(episodes):
        env.reset(ep)
        for t in range(steps):
            env.step(acts[t])
    return time.perf_counter() - t0


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--scenario", default="balance", help="VMAS scenario (vmas.scenarios)")
    ap.add_argument("--worlds", type=int, nargs="+", default=[10, 100, 1000], help="batch sizes W")
    ap.add_argument("--steps", type=int, default=100, help="max_steps (BenchMARL's VMAS tasks: 100)")
    ap.add_argument("--episodes", type=int, default=4, help="episodes per timing")
    ap.add_argument("--repeats", type=int, default=3, help="interleaved repeats (median)")
    ap.add_argument("--discrete", action="store_true", help="continuous_actions=False")
    ap.add_argument("--threads", type=int, default=1, help="torch intra-op threads")
    ap.add_argument("--json", help="also write the numbers here")
    args = ap.parse_args()
    torch.set_num_threads(args.threads)
    cont, kw = not args.discrete, {}
    rows = []
    for W in args.worlds:
        alone, ours = [], []
        for _ in range(args.repeats):
            alone.append(_vmas_alone(args.scenario, W, args.steps, args.episodes, cont, kw))
            ours.append(_macph(args.scenario, W, args.steps, args.episodes, cont, kw))
        frames = W * args.steps * args.episodes
        a, o = statistics.median(alone), statistics.median(ours)
        row = {"worlds": W, "vmas_steps_per_s": frames / a, "macph_steps_per_s": frames / o, "ratio": o / a}
        rows.append(row)
        print(
            f"{args.scenario} W={W:5d}: VMAS alone {row['vmas_steps_per_s']:>10,.0f} world-steps/s, "
            f"macph vmas: {row['macph_steps_per_s']:>10,.0f} world-steps/s, time ratio {row['ratio']:.2f}",
            flush=True,
        )
    if args.json:
        with open(args.json, "w") as f:
            json.dump(
                {"scenario": args.scenario, "steps": args.steps, "threads": args.threads, "rows": rows}, f, indent=1
            )


if __name__ == "__main__":
    main()
