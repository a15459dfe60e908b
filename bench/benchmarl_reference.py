"""Time BenchMARL's own MADDPG on VMAS simple_spread with its defaults, for the side-by-side comparison
with ``bench/train_speed.py --only-benchmarl`` (docs/speed.md, "BenchMARL comparison").

BenchMARL is not a dependency of macph: run this with the Python of a separate virtual environment on
the same machine, and run macph's side in the same sitting::

    python -m venv /tmp/benchmarl
    /tmp/benchmarl/bin/pip install torch==2.13.0          # the CPU build; pin it
    echo torch==2.13.0 > /tmp/c.txt && /tmp/benchmarl/bin/pip install -c /tmp/c.txt benchmarl vmas
    OMP_NUM_THREADS=2 /tmp/benchmarl/bin/python bench/benchmarl_reference.py --iterations 3 --threads 2

Every iteration is BenchMARL's default off-policy iteration: 6,000 collected frames (10 envs x 600
steps of VMAS's ``max_steps`` 100 episodes) and 1,000 optimiser steps of batch 128. One interval is
timed from one collected batch to the next (training on a batch plus collecting the next); the first is
left out (start-up). The script prints seconds per iteration and the projection to 100k frames.
"""

from __future__ import annotations

import argparse
import json
import statistics
import tempfile
import time

from benchmarl.experiment.callback import Callback

STAMPS: list[float] = []


class Stamp(Callback):
    """Records the wall clock once per iteration, when a batch has been collected."""

    def on_batch_collected(self, batch):
        STAMPS.append(time.perf_counter())


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--iterations", type=int, default=3, help="timed iterations (6,000 frames each)")
    ap.add_argument("--threads", type=int, default=2, help="torch intra-op threads")
    ap.add_argument("--independent", action="store_true", help="no parameter sharing (the paper's MADDPG)")
    ap.add_argument("--json", help="also write the measurements here")
    args = ap.parse_args()

    import torch
    from benchmarl.algorithms import MaddpgConfig
    from benchmarl.environments import VmasTask
    from benchmarl.experiment import Experiment, ExperimentConfig
    from benchmarl.models.mlp import MlpConfig

    torch.set_num_threads(args.threads)
    stamps = STAMPS
    cfg = ExperimentConfig.get_from_yaml()
    frames = cfg.off_policy_collected_frames_per_batch
    cfg.sampling_device = cfg.train_device = cfg.buffer_device = "cpu"
    cfg.max_n_frames = frames * (args.iterations + 2)
    cfg.evaluation = False
    cfg.loggers = []
    cfg.checkpoint_interval = 0
    cfg.create_json = False
    cfg.render = False
    cfg.save_folder = tempfile.mkdtemp(prefix="benchmarl-")  # BenchMARL writes its experiment folder there
    if args.independent:
        cfg.share_policy_params = False
    algo = MaddpgConfig.get_from_yaml()
    if args.independent:
        algo.share_param_critic = False
    exp = Experiment(
        task=VmasTask.SIMPLE_SPREAD.get_from_yaml(),
        algorithm_config=algo,
        model_config=MlpConfig.get_from_yaml(),
        critic_model_config=MlpConfig.get_from_yaml(),
        seed=0,
        config=cfg,
        callbacks=[Stamp()],
    )
    t0 = time.perf_counter()
    exp.run()
    total = time.perf_counter() - t0
    # stamps[i+1] - stamps[i] = training on batch i + collecting batch i+1; the first interval is left out
    per_iter = [b - a for a, b in zip(stamps[1:], stamps[2:])]
    med = statistics.median(per_iter)
    out = {
        "benchmarl": __import__("benchmarl").__version__ if hasattr(__import__("benchmarl"), "__version__") else "?",
        "threads": args.threads,
        "independent": args.independent,
        "frames_per_iteration": frames,
        "seconds_per_iteration": per_iter,
        "s_per_100k_frames_median": med * 100_000 / frames,
        "s_per_100k_frames_min": min(per_iter) * 100_000 / frames,
        "total_s": total,
    }
    print(
        f"BenchMARL MADDPG simple_spread ({'independent' if args.independent else 'shared'} parameters, "
        f"{args.threads} threads): {', '.join(f'{x:.2f}' for x in per_iter)} s per {frames}-frame iteration; "
        f"{out['s_per_100k_frames_median']:.1f} s per 100k frames (median), {out['s_per_100k_frames_min']:.1f} (min)"
    )
    if args.json:
        with open(args.json, "w") as f:
            json.dump(out, f, indent=1)


if __name__ == "__main__":
    main()
