"""BenchMARL's MADDPG and macph's on the very same VMAS task: learning and time per 100k frames (docs/speed.md,
"BenchMARL's MADDPG and macph's on the same VMAS task").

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

Both sides can be spread over sittings. BenchMARL's side writes ``--out`` after every seed and, run again with
the same ``--out`` and ``--frames``, trains only the seeds it lacks (``--seeds 2,3`` picks some); commit the
JSON between sittings. Two lanes may train different seeds into the same ``--out`` at once (``--seeds``): each
merges its seed into the file under a lock when it finishes.

macph's side trains its runs as one lockstep batch in ``--work`` (a folder that is kept);
run again with the same ``--work``, it resumes that training from its last checkpoint (within a sitting: the
checkpoints hold no replay buffers unless ``--save-buffers``, so a resume is inexact and is recorded as such in
the JSON, whose wall clock then covers the last sitting only).

macph's side is ``macph train --env vmas:simple_spread`` with BenchMARL's MADDPG defaults
(``conf/experiment/base_experiment.yaml``, ``conf/algorithm/maddpg.yaml``, ``MlpConfig``) wherever macph has the
setting (:data:`MACPH_MATCHED`). What remains different (list it with the numbers):

- Adam's ε: BenchMARL 1e-6, macph 1e-8 (fixed).
- gradient clipping: BenchMARL clips each network's global norm to 5, macph each parameter tensor's norm to 5.
- the target action: TorchRL's DDPG loss (``delay_actor=False``) takes a' from the *online* actor, macph from
  the target actor (MADDPG's).
- exploration noise: BenchMARL σ 0.8 -> 0.01 over a third of the frames in env units; macph the same schedule
  in half-ranges of VMAS's ``Box(-1, 1)`` (equal here), counted in lockstep steps (frames / 10 worlds).
- initialisation: TorchRL's ``nn.Linear`` default (Kaiming uniform) against macph's Glorot uniform; BenchMARL's
  targets start as copies of the online networks, macph's from their own random draws (the original MADDPG's).
- runs: BenchMARL trains one experiment per seed, macph the 5 runs in lockstep as a batch.
- evaluation: the final window is read from the training episodes on both sides: macph one point per 1,000 frames
  (10 worlds' episodes), BenchMARL one per collected batch of 6,000 frames (the episodes that ended in it).

Run on 2026-12-18 at 300k frames per run: docs/speed.md, "BenchMARL's MADDPG and macph's on the same VMAS task".
"""

from __future__ import annotations

import argparse
import contextlib
import fcntl
import json
import os
import subprocess
import sys
import tempfile
import time
from collections.abc import Iterator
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


def macph_side(runs: int, frames: int, workdir: Path, save_buffers: bool = False) -> dict:
    episodes = frames // (TASK["max_steps"] * ENVS)  # per run: one episode of macph = ENVS parallel episodes
    sets = {**MACPH_MATCHED, "learner.action_noise.decay_steps": max(1, frames // 3 // ENVS), "eval_every": 1}
    run_dir = workdir / "macph"
    resumed = (run_dir / "checkpoint.pt").is_file()
    cmd = [sys.executable, "-m", "macph.cli", "train"]
    if resumed:  # an earlier sitting's training: continue it (the same settings are in its config.yaml)
        cmd += ["--resume", str(run_dir)]
    else:
        cmd += ["--preset", "maddpg", "--env", f"vmas:{TASK['scenario']}", "--runs", str(runs)]
        cmd += ["--episodes", str(episodes), "--seed", "0", "--out", str(run_dir)]
        for k, v in sets.items():
            cmd += ["--set", f"{k}={v}"]
        if save_buffers:
            cmd += ["--set", "save_buffers=true"]
    print(" ".join(cmd), flush=True)
    t0 = time.perf_counter()
    subprocess.run(cmd, check=True)
    wall = time.perf_counter() - t0
    returns = np.load(run_dir / "returns.npy")  # [runs, episodes]: each the mean of ENVS episodes
    meta = json.loads((run_dir / "meta.json").read_text())
    per_frame = TASK["max_steps"] * ENVS
    return {
        "side": "macph",
        "frames_per_run": frames,
        "frames": [(k + 1) * per_frame for k in range(returns.shape[1])],
        "returns": returns.tolist(),
        "wall_s": wall,
        "frames_total": frames * runs,
        "resumed": resumed,
        "inexact_resumes": meta.get("inexact_resumes", []),
        "command": cmd,
    }


def _write_json(path: Path, data: dict) -> None:
    """``path`` replaced whole or not at all (a sitting may end at any moment)."""
    tmp = path.with_name(path.name + ".tmp")
    tmp.write_text(json.dumps(data))
    os.replace(tmp, path)


@contextlib.contextmanager
def _locked(path: Path) -> Iterator[None]:
    """An exclusive lock beside ``path`` (``<path>.lock``), held while a seed is merged into it."""
    with open(path.with_name(path.name + ".lock"), "a") as fh:
        fcntl.flock(fh, fcntl.LOCK_EX)
        try:
            yield
        finally:
            fcntl.flock(fh, fcntl.LOCK_UN)


def _load_benchmarl(path: Path, frames: int) -> dict:
    """The seeds an earlier sitting finished into ``path`` (none if it does not exist); refused when they ran
    another number of frames."""
    if not path.is_file():
        return {"side": "benchmarl", "frames_per_run": frames, "runs": {}}
    data = json.loads(path.read_text())
    if data.get("side") != "benchmarl" or "runs" not in data:
        raise SystemExit(f"error: {path} is not this script's BenchMARL record; use another --out")
    if data.get("frames_per_run") != frames:
        raise SystemExit(
            f"error: {path} holds seeds trained for {data.get('frames_per_run')} frames, not --frames {frames}"
        )
    return data


def _returns_callback(base: type) -> type:
    """BenchMARL's callback that records, per collected batch, the frames so far and the mean return of the
    episodes that ended in it. A module-level class (BenchMARL pickles its callbacks), made on first use so
    that this script imports without BenchMARL."""
    if "Returns" not in globals():

        class Returns(base):  # type: ignore[misc, valid-type]
            def __init__(self) -> None:
                super().__init__()
                self.curve: list[tuple[int, float]] = []
                self.seen = 0

            def on_batch_collected(self, batch):
                self.seen += batch.numel()
                done = batch.get(("next", "done")).squeeze(-1)  # [envs, steps]: VMAS's done is per world
                ret = batch.get(("next", "agents", "episode_reward")).mean(dim=-2).squeeze(-1)  # mean over agents
                if bool(done.any()):
                    self.curve.append((self.seen, float(ret[done].mean())))

        Returns.__qualname__ = "Returns"
        globals()["Returns"] = Returns  # where pickle looks it up
    return globals()["Returns"]


def benchmarl_side(  # pragma: no cover - needs BenchMARL
    seeds: list[int], frames: int, threads: int, out: Path
) -> dict:
    import torch
    from benchmarl.algorithms import MaddpgConfig
    from benchmarl.environments import VmasTask
    from benchmarl.experiment import Experiment, ExperimentConfig
    from benchmarl.experiment.callback import Callback
    from benchmarl.models.mlp import MlpConfig

    torch.set_num_threads(threads)
    data = _load_benchmarl(out, frames)
    for seed in seeds:
        if str(seed) in data["runs"]:
            print(f"seed {seed}: in {out} already", flush=True)
            continue
        returns = _returns_callback(Callback)()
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
            callbacks=[returns],
        ).run()
        run = {
            "frames": [f for f, _ in returns.curve],
            "returns": [r for _, r in returns.curve],
            "wall_s": time.perf_counter() - t0,
        }
        with _locked(out):  # two lanes may train other seeds into the same --out: merge, never clobber
            data = _load_benchmarl(out, frames)
            data["runs"][str(seed)] = run
            _write_json(out, data)  # after every seed: the next sitting trains only what is missing
        print(f"seed {seed}: done, wrote {out}", flush=True)
    return data


def _curves(side: dict) -> tuple[np.ndarray, float, int]:
    """A side's returns ``[runs, points]`` (BenchMARL's seeds cut to the shortest), wall seconds, frames."""
    if "runs" not in side:  # macph: one lockstep batch
        return np.asarray(side["returns"], dtype=np.float64), side["wall_s"], side["frames_total"]
    runs = [side["runs"][k] for k in sorted(side["runs"], key=int)]
    n = min(len(r["returns"]) for r in runs)
    returns = np.asarray([r["returns"][:n] for r in runs], dtype=np.float64)
    return returns, sum(r["wall_s"] for r in runs), side["frames_per_run"] * len(runs)


def _frames(side: dict, points: int) -> np.ndarray:
    """The frames (per run) at which a side's curve points were recorded (BenchMARL: its first seed's)."""
    if "runs" not in side:
        return np.asarray(side["frames"][:points], dtype=np.float64)
    first = side["runs"][min(side["runs"], key=int)]
    return np.asarray(first["frames"][:points], dtype=np.float64)


def random_reference(episodes: int = 500, seed: int = 123) -> tuple[float, float]:
    """Mean and standard deviation over episodes of the return (mean over agents of the summed rewards) of
    actions drawn uniformly from VMAS's ``Box(-1, 1, (2,))`` on the task, through macph's ``vmas:`` env."""
    from macph.envs.external import random_returns

    kwargs = {"max_steps": TASK["max_steps"], "n_agents": TASK["n_agents"]}
    got = random_returns(f"vmas:{TASK['scenario']}", episodes, seed, TASK["max_steps"], kwargs)
    return float(got.mean()), float(got.std(ddof=1))


def compare(a_path: Path, b_path: Path, fraction: float, plot: Path | None = None, random_episodes: int = 0) -> None:
    from macph.metrics.intervals import compare as ci_compare
    from macph.metrics.intervals import interval

    a, b = json.loads(a_path.read_text()), json.loads(b_path.read_text())
    finals, per100k, curves = [], [], []
    for side in (a, b):
        r, wall, frames_total = _curves(side)
        curves.append((side["side"], _frames(side, r.shape[1]), r))
        k = max(1, int(round(r.shape[1] * fraction)))
        finals.append(r[:, -k:].mean(axis=1))
        per100k.append(wall / frames_total * 1e5)
        ci = interval(finals[-1]) if len(finals[-1]) >= 2 else None
        print(
            f"{side['side']}: final-window mean {finals[-1].mean():.2f}"
            + (f" [{ci.low:.2f}, {ci.high:.2f}] (95 % CI)" if ci is not None else "")
            + f" (runs {np.round(finals[-1], 2)}, last {k} of {r.shape[1]} points), {per100k[-1]:.1f} s per 100k frames"
        )
    print(f"time per 100k frames, {b['side']} / {a['side']}: {per100k[1] / per100k[0]:.2f}x")
    rand = random_reference(random_episodes) if random_episodes else None
    if rand is not None:
        print(f"uniform random actions: {rand[0]:.2f} +- {rand[1]:.2f} (mean, sd over {random_episodes} episodes)")
    if plot is not None:
        _plot(curves, plot, None if rand is None else rand[0])
        print(f"wrote {plot}")
    if min(len(f) for f in finals) < 2:
        print(f"{a['side']} - {b['side']}: needs at least 2 runs per side for a CI (train the missing seeds)")
        return
    c = ci_compare(finals[0], finals[1])
    print(
        f"{a['side']} - {b['side']}: {c.difference} (95 % CI of the difference of means), Welch p = {c.p_value:.3g}; "
        f'"{a["side"]} above {b["side"]}": {c.verdict}'
    )


def _plot(curves: list[tuple[str, np.ndarray, np.ndarray]], path: Path, random: float | None) -> None:
    """Each side's mean curve over its runs, with the runs' range shaded, against frames per run."""
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    fig, ax = plt.subplots(figsize=(6.4, 4.0))
    for name, frames, r in curves:
        (line,) = ax.plot(frames, r.mean(axis=0), label=f"{name} (mean of {r.shape[0]} runs)")
        ax.fill_between(frames, r.min(axis=0), r.max(axis=0), color=line.get_color(), alpha=0.2, lw=0)
    if random is not None:
        ax.axhline(random, color="grey", ls="--", lw=1, label="uniform random actions")
    ax.set_xlabel("frames per run")
    ax.set_ylabel("episode return (mean over agents)")
    ax.set_title(f"VMAS {TASK['scenario']}, MADDPG (shaded: min to max over runs)")
    ax.legend()
    fig.tight_layout()
    fig.savefig(path, dpi=120)
    plt.close(fig)


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    sub = ap.add_subparsers(dest="cmd", required=True)
    for name in ("macph", "benchmarl"):
        p = sub.add_parser(name)
        p.add_argument("--runs", type=int, default=5)
        p.add_argument("--frames", type=int, default=3_000_000, help="frames per run (BenchMARL's max_n_frames)")
        p.add_argument("--threads", type=int, default=1)
        p.add_argument("--out", required=True)
        if name == "macph":
            p.add_argument("--work", help="the training's folder, kept for a resume (default: a new temporary one)")
            p.add_argument("--save-buffers", action="store_true", help="checkpoints with replay buffers: exact resume")
        else:
            p.add_argument("--seeds", help="comma-separated seeds to train (default 0..runs-1); finished ones skipped")
    c = sub.add_parser("compare")
    c.add_argument("a")
    c.add_argument("b")
    c.add_argument("--fraction", type=float, default=1 / 3, help="final window: this last fraction of the curve")
    c.add_argument("--plot", help="also write both sides' learning curves to this PNG")
    c.add_argument("--random-episodes", type=int, default=0, help="also measure uniform random actions on the task")
    args = ap.parse_args()
    if args.cmd == "compare":
        compare(Path(args.a), Path(args.b), args.fraction, Path(args.plot) if args.plot else None, args.random_episodes)
        return
    if args.cmd == "macph":
        os.environ.setdefault("OMP_NUM_THREADS", str(args.threads))
        work = Path(args.work) if args.work else Path(tempfile.mkdtemp(prefix="macph-vs-benchmarl-"))
        work.mkdir(parents=True, exist_ok=True)
        _write_json(Path(args.out), macph_side(args.runs, args.frames, work, args.save_buffers))
    else:
        seeds = [int(x) for x in args.seeds.split(",")] if args.seeds else list(range(args.runs))
        benchmarl_side(seeds, args.frames, args.threads, Path(args.out))
    print(f"wrote {args.out}")


if __name__ == "__main__":
    main()
