"""BenchMARL's MADDPG and macph's on the very same VMAS task (issue 27, item 4): learning and time per 100k frames.

One command per side, the same task (VMAS ``simple_spread``, 3 agents, ``max_steps`` 100, BenchMARL's
``conf/task/vmas/simple_spread.yaml``), the same frames, seeds 0..runs-1; each side writes one JSON of per-run
episode returns (the mean over agents of each agent's summed reward, as ``returns.npy``) against frames, and its
wall clock; ``compare`` reads both and prints the final-window means with 95 % CIs, the difference's CI, and the
time per 100k frames::

    # macph (this checkout's Python; vmas installed):
    python bench/benchmarl_vmas_compare.py macph --runs 5 --frames 3000000 --out /tmp/macph.json
    # BenchMARL (a separate venv: bench/benchmarl_reference.py says how to make it), same sitting:
    /tmp/benchmarl/bin/python bench/benchmarl_vmas_compare.py benchmarl --runs 5 --frames 3000000 --out /tmp/bm.json
    python bench/benchmarl_vmas_compare.py compare /tmp/macph.json /tmp/bm.json

macph's side is ``macph train --env vmas:simple_spread`` with BenchMARL's MADDPG defaults
(``conf/experiment/base_experiment.yaml``, ``conf/algorithm/maddpg.yaml``, ``MlpConfig``) wherever macph has the
setting (:data:`MACPH_MATCHED`). What remains different (list it with the numbers):

- Adam's ε: BenchMARL 1e-6, macph 1e-8 (fixed).
- gradient clipping: BenchMARL clips each network's global norm to 5, macph each parameter tensor's norm to 5.
- the target action: TorchRL's DDPG loss (``delay_actor=False``) takes a' from the *online* actor, macph from
  the target actor (MADDPG's).
- exploration noise: BenchMARL σ 0.8 -> 0.01 over a third of the frames in env units; macph the same schedule
  in half-ranges of VMAS's ``Box(-1, 1)`` (equal here), counted in lockstep steps (frames / 10 worlds).
- initialisation: TorchRL's ``nn.Linear`` default (Kaiming uniform) against macph's Glorot uniform, random targets.
- runs: BenchMARL trains one experiment per seed, macph the 5 runs in lockstep as a batch.
- evaluation: the final window is read from the training episodes on both sides (BenchMARL's collected batches).
"""

from __future__ import annotations

import argparse
import json
import os
import subprocess
import sys
import tempfile
import time
from pathlib import Path

import numpy as np

TASK = {"scenario": "simple_spread", "max_steps": 100, "n_agents": 3}
"""BenchMARL's ``vmas/simple_spread`` task."""

ENVS = 10
"""BenchMARL's ``off_policy_n_envs_per_worker``: worlds collected in parallel."""
FRAMES_PER_BATCH = 6000
"""``off_policy_collected_frames_per_batch``: 600 lockstep steps of 10 worlds."""
UPDATES_PER_BATCH = 1000
"""``off_policy_n_optimizer_steps``."""

MACPH_MATCHED = {
    "learner.share_params": True,  # share_policy_params, share_param_critic
    "learner.gamma": 0.99,
    "learner.lr": 5e-5,
    "learner.tau": 0.005,  # polyak_tau
    "learner.batch_size": 128,  # off_policy_train_batch_size
    "learner.replay.capacity": 1_000_000,  # off_policy_memory_size
    "learner.hidden": 256,  # MlpConfig num_cells [256, 256]
    "learner.n_layers": 2,
    "learner.activation": "tanh",  # MlpConfig activation_class Tanh
    "learner.actor_reg": 0.0,  # no logit penalty
    "learner.grad_clip": 5.0,  # clip_grad_val
    "learner.action_noise.sigma": 0.8,  # exploration_eps_init
    "learner.action_noise.sigma_end": 0.01,  # exploration_eps_end
    "envs_per_run": ENVS,
    "update_every": FRAMES_PER_BATCH // ENVS,  # one round per collected batch
    "updates_per_round": UPDATES_PER_BATCH,
    "learning_starts": FRAMES_PER_BATCH,  # training starts after the first batch (init_random_frames 0)
    "env_kwargs.max_steps": TASK["max_steps"],
    "env_kwargs.n_agents": TASK["n_agents"],
    "tensorboard": False,
}
"""macph's settings that are BenchMARL's defaults."""


def macph_side(runs: int, frames: int, out: Path, workdir: Path) -> dict:
    episodes = frames // (TASK["max_steps"] * ENVS)  # per run: one episode of macph = ENVS parallel episodes
    sets = {**MACPH_MATCHED, "learner.action_noise.decay_steps": max(1, frames // 3 // ENVS), "eval_every": 1}
    cmd = [sys.executable, "-m", "macph.cli", "train", "--preset", "maddpg", "--env", f"vmas:{TASK['scenario']}"]
    cmd += ["--runs", str(runs), "--episodes", str(episodes), "--seed", "0", "--out", str(workdir / "macph")]
    for k, v in sets.items():
        cmd += ["--set", f"{k}={v}"]
    print(" ".join(cmd), flush=True)
    t0 = time.perf_counter()
    subprocess.run(cmd, check=True)
    wall = time.perf_counter() - t0
    returns = np.load(workdir / "macph" / "returns.npy")  # [runs, episodes]: each the mean of ENVS episodes
    per_frame = TASK["max_steps"] * ENVS
    return {
        "side": "macph",
        "frames": [(k + 1) * per_frame for k in range(returns.shape[1])],
        "returns": returns.tolist(),
        "wall_s": wall,
        "frames_total": frames * runs,
        "command": cmd,
    }


def benchmarl_side(runs: int, frames: int, threads: int) -> dict:  # pragma: no cover - needs BenchMARL
    import torch
    from benchmarl.algorithms import MaddpgConfig
    from benchmarl.environments import VmasTask
    from benchmarl.experiment import Experiment, ExperimentConfig
    from benchmarl.experiment.callback import Callback
    from benchmarl.models.mlp import MlpConfig

    torch.set_num_threads(threads)
    per_run, walls = [], []
    for seed in range(runs):
        curve: list[tuple[int, float]] = []
        seen = [0]

        class Returns(Callback):
            """Per collected batch: the frames so far and the mean return of the episodes that ended in it."""

            def on_batch_collected(self, batch):
                seen[0] += batch.numel()
                done = batch.get(("next", "done")).squeeze(-1)  # [envs, steps]: VMAS's done is per world
                ret = batch.get(("next", "agents", "episode_reward")).mean(dim=-2).squeeze(-1)  # mean over agents
                if bool(done.any()):
                    curve.append((seen[0], float(ret[done].mean())))

        cfg = ExperimentConfig.get_from_yaml()
        cfg.sampling_device = cfg.train_device = cfg.buffer_device = "cpu"
        cfg.max_n_frames = frames
        cfg.evaluation = False
        cfg.loggers = []
        cfg.checkpoint_interval = 0
        cfg.create_json = False
        cfg.render = False
        cfg.save_folder = tempfile.mkdtemp(prefix="benchmarl-")
        task = VmasTask.SIMPLE_SPREAD.get_from_yaml()
        t0 = time.perf_counter()
        Experiment(
            task=task,
            algorithm_config=MaddpgConfig.get_from_yaml(),
            model_config=MlpConfig.get_from_yaml(),
            critic_model_config=MlpConfig.get_from_yaml(),
            seed=seed,
            config=cfg,
            callbacks=[Returns()],
        ).run()
        walls.append(time.perf_counter() - t0)
        per_run.append(curve)
    n = min(len(c) for c in per_run)
    return {
        "side": "benchmarl",
        "frames": [f for f, _ in per_run[0][:n]],
        "returns": [[r for _, r in c[:n]] for c in per_run],
        "wall_s": sum(walls),
        "frames_total": frames * runs,
    }


def compare(a_path: Path, b_path: Path, fraction: float) -> None:
    from macph.metrics.intervals import compare as ci_compare

    a, b = json.loads(a_path.read_text()), json.loads(b_path.read_text())
    finals = []
    for side in (a, b):
        r = np.asarray(side["returns"], dtype=np.float64)
        k = max(1, int(round(r.shape[1] * fraction)))
        finals.append(r[:, -k:].mean(axis=1))
        per100k = side["wall_s"] / side["frames_total"] * 1e5
        print(
            f"{side['side']}: final-window mean {finals[-1].mean():.2f} (runs {np.round(finals[-1], 2)}), "
            f"{per100k:.1f} s per 100k frames"
        )
    print(f"{a['side']} - {b['side']}:", ci_compare(finals[0], finals[1]))


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    sub = ap.add_subparsers(dest="cmd", required=True)
    for name in ("macph", "benchmarl"):
        p = sub.add_parser(name)
        p.add_argument("--runs", type=int, default=5)
        p.add_argument("--frames", type=int, default=3_000_000, help="frames per run (BenchMARL's max_n_frames)")
        p.add_argument("--threads", type=int, default=1)
        p.add_argument("--out", required=True)
    c = sub.add_parser("compare")
    c.add_argument("a")
    c.add_argument("b")
    c.add_argument("--fraction", type=float, default=1 / 3, help="final window: this last fraction of the curve")
    args = ap.parse_args()
    if args.cmd == "compare":
        compare(Path(args.a), Path(args.b), args.fraction)
        return
    if args.cmd == "macph":
        os.environ.setdefault("OMP_NUM_THREADS", str(args.threads))
        work = Path(tempfile.mkdtemp(prefix="macph-vs-benchmarl-"))
        got = macph_side(args.runs, args.frames, Path(args.out), work)
    else:
        got = benchmarl_side(args.runs, args.frames, args.threads)
    Path(args.out).write_text(json.dumps(got))
    print(f"wrote {args.out}")


if __name__ == "__main__":
    main()
