"""Batched grid against separate jobs: CPU time of Figure 5's grid points trained as one job.

Figure 5 trains MACPH at nine (σ_0, σ_des) points; ``macph reproduce fig5`` runs
``GRID_POINTS_PER_JOB`` points as the runs of one job (``docs/design-choices.md``, batched grids). This
benchmark trains the same points both ways, in one invocation, each configuration in its own
subprocess, and compares the **CPU time** (user + system of the subprocess: less sensitive than the wall
clock to other work on a shared machine) of a stretch in the learning regime:

- batched: one job of ``points × runs`` runs, per-run σ_0 / σ_des lists;
- separate: ``points`` jobs of ``runs`` runs each, one after another.

Each stretch: ``--fill`` episodes without updates (learning starts after ``--fill × 25`` transitions),
then ``--timed`` episodes with the paper's cadence (one update of every agent every 100 steps, B = 1024).
Only the timed episodes are counted. The ratio separate / batched is what ``docs/speed.md`` reports.

Usage::

    python bench/grid_speed.py                  # navigation, 3 points x 5 runs, fill 250, timed 200
    python bench/grid_speed.py --scenario communication --points 3 --runs 5 --timed 300
"""

from __future__ import annotations

import argparse
import json
import os
import resource
import subprocess
import sys
import tempfile
import time
from pathlib import Path

ROOT = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(ROOT))

POINTS = ((0.1, 0.05), (0.1, 0.1), (0.1, 0.2), (0.2, 0.05), (0.2, 0.1), (0.2, 0.2), (0.3, 0.05), (0.3, 0.1), (0.3, 0.2))


def _cpu() -> float:
    r = resource.getrusage(resource.RUSAGE_SELF)
    return r.ru_utime + r.ru_stime


def child(args: argparse.Namespace) -> None:
    os.environ.setdefault("OMP_NUM_THREADS", "1")
    from macph.training import resolve_train_config
    from macph.training.loop import Trainer

    points = json.loads(args.child)
    runs = args.runs * len(points)
    over = {
        "runs": runs,
        "episodes": args.fill + args.timed,
        "learning_starts": args.fill * 25,
        "eval_every": 50,
        "checkpoint_every": 100_000,
        "tensorboard": False,
        "learner.replay.capacity": 200_000,
        "learner.apsn.sigma0": [s0 for s0, _ in points for _ in range(args.runs)],
        "learner.apsn.sigma_des": [sd for _, sd in points for _ in range(args.runs)],
    }
    cfg = resolve_train_config("macph", args.scenario, overrides=over)
    with tempfile.TemporaryDirectory() as tmp:
        tr = Trainer(cfg, Path(tmp) / "run", progress=False, lock=False)
        tr.train(until=args.fill)
        c0, w0 = _cpu(), time.perf_counter()
        tr.train()
        print(json.dumps({"cpu_s": _cpu() - c0, "wall_s": time.perf_counter() - w0, "runs": runs}))


def run(points: list, args: argparse.Namespace) -> dict:
    cmd = [sys.executable, __file__, "--child", json.dumps(points)]
    cmd += ["--scenario", args.scenario, "--runs", str(args.runs), "--fill", str(args.fill), "--timed", str(args.timed)]
    out = subprocess.run(cmd, check=True, capture_output=True, text=True, cwd=ROOT).stdout
    return json.loads(out.strip().splitlines()[-1])


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("--scenario", default="navigation")
    ap.add_argument("--points", type=int, default=3, help="grid points per batched job")
    ap.add_argument("--runs", type=int, default=5, help="runs per grid point")
    ap.add_argument("--fill", type=int, default=250, help="episodes before learning starts")
    ap.add_argument("--timed", type=int, default=200, help="timed episodes in the learning regime")
    ap.add_argument("--child", default=None, help=argparse.SUPPRESS)
    args = ap.parse_args()
    if args.child is not None:
        child(args)
        return
    pts = [list(p) for p in POINTS[: args.points]]
    batched = run(pts, args)
    separate = [run([p], args) for p in pts]
    cpu_sep = sum(s["cpu_s"] for s in separate)
    wall_sep = sum(s["wall_s"] for s in separate)
    print(
        f"{args.scenario}: {args.points} grid points x {args.runs} runs, {args.timed} timed episodes (learning regime)"
    )
    print(f"  batched  (1 job of {batched['runs']} runs): CPU {batched['cpu_s']:.1f} s, wall {batched['wall_s']:.1f} s")
    print(f"  separate ({args.points} jobs of {args.runs} runs): CPU {cpu_sep:.1f} s, wall {wall_sep:.1f} s")
    print(f"  separate / batched: CPU {cpu_sep / batched['cpu_s']:.2f}x, wall {wall_sep / batched['wall_s']:.2f}x")


if __name__ == "__main__":
    main()
