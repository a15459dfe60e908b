"""End-to-end training speed: the real ``Trainer`` loop, paper schedule, timed after learning starts.

What it measures (each configuration in its own subprocess, so peak memory and thread settings are
per configuration):

- ``Trainer.train()`` of ``preset`` on ``scenario`` with R runs, the paper's schedule (Table 1: one
  update of every agent every 100 lockstep steps, B = 1024, |D| = 1e6, learning starts after
  1024 episodes = 25,600 transitions per run). The first ``--fill`` episodes fill the buffer (no
  updates); the next ``--timed`` episodes are the *learning regime* that is timed.
- the wall clock split by phase: the loop's own ``Trainer.timer`` (world, acting, buffer_add,
  update, logging), with ``update`` split further by wrapping the buffer's ``sample`` and
  ``update_priorities`` (so: sampling, the learner's arithmetic, priority updates). Checkpoints are
  timed separately and projected at the paper's cadence (one per 1000 episodes), because the timed
  stretch always ends with one.
- the projection to the paper's episode count (navigation 60k, communication 30k):
  ``1024 × fill s/episode + (episodes − 1024) × learning s/episode + checkpoints``.
- peak memory (``ru_maxrss`` of the subprocess) and what a *full* buffer would cost at
  |D| = 1e6 (``buffer.bytes_per_transition × R × 1e6``; the ring is mapped lazily, so a short run
  only touches what it filled).

``--compare`` (default on) also trains the same 5 seeds one after another (5 × R = 1) and prints
the ratio sequential / lockstep, measured in the same invocation. ``--benchmarl`` times the
configuration matching BenchMARL's MADDPG defaults (see docs/speed.md) and reports seconds per
100,000 frames beside BenchMARL's: ``--benchmarl-ref`` takes BenchMARL's own time measured in the same
sitting (a number of seconds per 100k frames, or the ``--json`` file of ``bench/benchmarl_reference.py``);
without it, the 171 s measured when this benchmark was written.

Timings are wall clock on a machine shared with other processes: every configuration is run
``--repeat`` times and min and median are printed; compare ratios measured in the same invocation.

Usage::

    python bench/train_speed.py                       # everything (about 10 minutes on 2 cores)
    python bench/train_speed.py --quick               # shorter fill and stretch, MACPH only
    python bench/train_speed.py --presets macph --scenarios navigation --runs 5 --repeat 3
    python bench/train_speed.py --only-benchmarl      # just the BenchMARL-shaped config
    python bench/train_speed.py --prefill 1000000     # also MACPH nav R=5 with full |D| = 1e6 buffers
    python bench/train_speed.py --threads 1 --update-threads 2   # thread settings (see docs/speed.md)
    python bench/train_speed.py --device cuda --quick            # networks and batches on a GPU (replay on the host)
    python bench/train_speed.py --presets macph --scenarios navigation --runs 5 --precision fp32,bf16 --no-benchmarl
                                                                 # learner.precision side by side, one call

Results and their discussion: docs/speed.md.
"""

from __future__ import annotations

import argparse
import json
import os
import resource
import statistics
import subprocess
import sys
import tempfile
import time
from pathlib import Path

ROOT = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(ROOT))

PAPER_EPISODES = {"navigation": 60_000, "communication": 30_000}
PAPER_FILL = 1024  # episodes before the first update (batch 1024 × 25 steps)
TARGET_MIN = 10  # speed issue, round 2: MACPH navigation, 5 runs x 60k episodes, projected minutes
TARGET_UPDATE_MS = 25  # ... and one MACPH update at R = 5
BENCHMARL_REF_S = 171.0  # BenchMARL MADDPG on VMAS simple_spread, 2-core machine, s per 100k frames


# ---------------------------------------------------------------------------------------- one run
def _overrides(args: dict) -> dict:
    ov = {
        "runs": args["runs"],
        "seed": args["seed"],
        "episodes": args["fill"] + args["timed"],
        "tensorboard": False,
        "threads": args["threads"],
        "device": args.get("device", "cpu"),
        "learning_starts": max(1024, args["fill"] * args.get("episode_length", 25)),
    }
    if args.get("update_threads"):
        ov["learner.update_threads"] = args["update_threads"]
    ov.update(args.get("extra", {}))
    return ov


def measure_one(args: dict) -> dict:
    """Train one configuration in this process and return its timings (called in a subprocess)."""
    import numpy as np
    import torch

    from macph.training.config import build_config
    from macph.training.loop import Trainer

    cfg = build_config(args["preset"], args["scenario"], overrides=_overrides(args))
    clock = time.perf_counter
    with tempfile.TemporaryDirectory() as tmp:
        tr = Trainer(cfg, Path(tmp) / "run", progress=False, log=lambda m: None)
        torch.set_num_threads(args["threads"])  # the Trainer sets cfg.threads; keep it explicit
        learner, buffer = tr.learner, tr.buffer
        if args.get("prefill"):
            prefill_buffer(buffer, args["prefill"])
        sub = {"sample": 0.0, "priorities": 0.0, "ckpt": 0.0}
        marks: dict = {}
        n_upd = [0]
        n_ckpt = [0]

        def wrap(obj, name, key):
            fn = getattr(obj, name)

            def timed(*a, **k):
                t = clock()
                try:
                    return fn(*a, **k)
                finally:
                    sub[key] += clock() - t

            setattr(obj, name, timed)

        wrap(buffer, "sample", "sample")
        wrap(buffer, "update_priorities", "priorities")
        upd = learner.update

        def update(*a, **k):
            # The learning regime is timed from the second update on. The first one also pays a
            # one-off cost, writing the max-priority leaves of every transition stored before
            # learning (25,600 per tree at the paper's settings: 0.3-1 s). It stays in the fill
            # phase, where the projection counts it once, instead of being spread over the few
            # dozen updates of the timed stretch as if every update paid it.
            if n_upd[0] == 1 and not marks:
                marks.update(t=clock(), steps=tr.state.steps, timer=dict(tr.timer), sub=dict(sub))
            n_upd[0] += 1
            return upd(*a, **k)

        learner.update = update
        ckpt = tr.checkpoint

        def checkpoint():
            t = clock()
            ckpt()
            sub["ckpt"] += clock() - t
            n_ckpt[0] += 1

        tr.checkpoint = checkpoint
        t0 = clock()
        tr.train()
        t_end = clock()
        if not marks:
            raise RuntimeError("no update happened: the timed stretch is too short")
        steps = tr.state.steps - marks["steps"]
        E = cfg.envs_per_run
        L = cfg.episode_length
        learn = {k: tr.timer[k] - marks["timer"][k] for k in tr.timer}
        for k in ("sample", "priorities", "ckpt"):
            learn[k] = sub[k] - marks["sub"][k]
        ck_learn = learn.pop("ckpt")
        learn["logging"] -= ck_learn  # the stretch's final checkpoint is projected separately
        learn["update"] -= learn["sample"] + learn["priorities"]
        learn_wall = sum(learn.values())
        fill_wall = sum(marks["timer"].values()) - marks["sub"]["ckpt"]
        fill_steps = marks["steps"]
        out = {
            "preset": args["preset"],
            "scenario": args["scenario"],
            "runs": cfg.runs,
            "threads": args["threads"],
            "update_threads": args.get("update_threads", 0),
            "seed": args["seed"],
            "fill_s_per_step": fill_wall / max(1, fill_steps),
            "learn_s_per_step": learn_wall / steps,
            "learn_split_s_per_step": {k: v / steps for k, v in learn.items()},
            "updates": n_upd[0],
            "update_rounds_timed": steps // cfg.update_every,
            "ckpt_s": sub["ckpt"] / max(1, n_ckpt[0]),
            "episode_length": L,
            "envs_per_run": E,
            "update_every": cfg.update_every,
            "updates_per_round": cfg.updates_per_round,
            "maxrss_mb": resource.getrusage(resource.RUSAGE_SELF).ru_maxrss / 1024,
            "buffer_bytes_per_transition": buffer.bytes_per_transition,
            "buffer_full_gb": buffer.bytes_per_transition * cfg.runs * cfg.learner.replay.capacity / 1e9,
            "capacity": cfg.learner.replay.capacity,
            "wall_total_s": t_end - t0,
            "mean_return": float(np.nanmean(tr.returns[:, -min(100, args["timed"]) :])),
        }
        # update time per update (arithmetic + sampling + priorities), from the learning regime
        u = learn["update"] + learn["sample"] + learn["priorities"]
        out["update_ms"] = 1e3 * u / max(1, n_upd[0] - 1)
        out["collect_s_per_step"] = (learn["world"] + learn["acting"] + learn["buffer_add"] + learn["logging"]) / steps
    return out


def prefill_buffer(buffer, n: int, chunk: int = 50_000) -> None:
    """Write ``n`` synthetic transitions straight into the ring (timing only: realistic fill levels
    for the gathers and sum-trees without simulating 1e6 steps). Prioritised buffers give them the
    max priority, as ``add`` would."""
    import numpy as np

    rng = np.random.default_rng(0)
    n = min(n, buffer.capacity)
    for a in range(0, n, chunk):
        b = min(n, a + chunk)
        buffer._np[a:b] = rng.random((b - a, buffer.num_runs, buffer.row_width), dtype=np.float32)
    buffer._size, buffer._ptr = n, n % buffer.capacity
    if hasattr(buffer, "_pending"):
        buffer._pending = n
        buffer.flush()


def run_sub(args: dict, tree: str | None = None) -> dict:
    """Run :func:`measure_one` in a fresh interpreter (own peak memory, own thread pool); ``tree``: another
    checkout of the project (its own ``bench/train_speed.py`` and package, e.g. the code before a change)."""
    env = dict(os.environ)
    env.setdefault("OMP_NUM_THREADS", str(max(args["threads"], args.get("update_threads") or 0)))
    script, cwd = (__file__, ROOT) if tree is None else (str(Path(tree) / "bench" / "train_speed.py"), tree)
    p = subprocess.run(
        [sys.executable, script, "--one", json.dumps(args)], capture_output=True, text=True, env=env, cwd=cwd
    )
    if p.returncode != 0:
        raise RuntimeError(f"measurement failed for {args}:\n{p.stderr[-3000:]}")
    return json.loads(p.stdout.strip().splitlines()[-1])


# ---------------------------------------------------------------------------------------- projection
def project(r: dict, episodes: int, fill: int = PAPER_FILL, ckpt_every: int = 1000) -> float:
    """Projected wall clock (s) of a paper-length training from one measurement."""
    L = r["episode_length"]
    return (
        fill * L * r["fill_s_per_step"]
        + (episodes - fill) * L * r["learn_s_per_step"]
        + (episodes // ckpt_every) * r["ckpt_s"]
    )


def fmt_split(r: dict) -> str:
    s = r["learn_split_s_per_step"]
    tot = sum(s.values())
    keys = ("world", "acting", "buffer_add", "sample", "update", "priorities", "logging")
    return " ".join(f"{100 * s[k] / tot:>5.1f}" for k in keys)


def median_min(xs: list[float]) -> tuple[float, float]:
    return statistics.median(xs), min(xs)


# ---------------------------------------------------------------------------------------- main
def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    ap.add_argument("--one", help=argparse.SUPPRESS)
    ap.add_argument("--presets", default="ddpg,maddpg,matd3,macph")
    ap.add_argument("--scenarios", default="navigation,communication")
    ap.add_argument("--runs", default="1,5")
    ap.add_argument("--fill", type=int, default=PAPER_FILL, help="episodes before learning (paper: 1024)")
    ap.add_argument("--timed", type=int, default=300, help="episodes timed in the learning regime")
    ap.add_argument("--repeat", type=int, default=1, help="repetitions of each configuration (min and median)")
    ap.add_argument("--threads", type=int, default=1, help="TrainConfig.threads (torch intra-op threads)")
    ap.add_argument("--update-threads", type=int, default=0, help="learner.update_threads (0: same as --threads)")
    ap.add_argument("--device", default="cpu", help="TrainConfig.device: cpu, cuda, cuda:N, mps")
    ap.add_argument(
        "--precision", default="fp32", help="learner.precision values for the table, comma-separated (fp32,bf16)"
    )
    ap.add_argument(
        "--baseline",
        help="another checkout (e.g. `git worktree add /tmp/base <commit>`): its default (fp32, eager) is timed "
        "first in every configuration, so ratios against it come from the same sitting",
    )
    ap.add_argument("--no-compare", action="store_true", help="skip 5 runs lockstep vs one after another")
    ap.add_argument("--no-benchmarl", action="store_true", help="skip the BenchMARL-shaped configuration")
    ap.add_argument("--only-benchmarl", action="store_true")
    ap.add_argument("--benchmarl-compile", action="store_true", help="the BenchMARL-shaped runs with learner.compile")
    ap.add_argument("--benchmarl-iterations", type=int, default=2, help="timed BenchMARL iterations (6000 frames each)")
    ap.add_argument(
        "--benchmarl-ref",
        default=str(BENCHMARL_REF_S),
        help="BenchMARL's s per 100k frames measured beside this run: a number, or the --json file of "
        "bench/benchmarl_reference.py (its median)",
    )
    ap.add_argument("--quick", action="store_true", help="fill 200, timed 200, MACPH only")
    ap.add_argument(
        "--prefill",
        type=int,
        default=0,
        help="also time MACPH navigation R=5 with the buffer prefilled to this many transitions "
        "(e.g. 1000000: a full |D|; measures sampling at a realistic fill and the peak memory)",
    )
    ap.add_argument("--json", help="also write all measurements to this file")
    args = ap.parse_args()
    if args.one:
        print(json.dumps(measure_one(json.loads(args.one))))
        return
    if args.quick:
        args.fill, args.timed, args.presets = 200, 200, "macph"
    precisions = [p.strip() for p in args.precision.split(",") if p.strip()]
    valid = ("fp32", "bf16", "fp32+compile", "bf16+compile")
    if not precisions or any(p not in valid for p in precisions):
        ap.error(f"--precision takes {', '.join(valid)}, got {args.precision!r}")
    if args.baseline:
        precisions = ["baseline", *precisions]
    base = dict(
        fill=args.fill,
        timed=args.timed,
        threads=args.threads,
        update_threads=args.update_threads,
        seed=0,
        device=args.device,
    )
    import torch

    print(
        f"# train_speed: torch {torch.__version__}, {os.cpu_count()} CPUs, threads {args.threads}"
        f"{f' (update {args.update_threads})' if args.update_threads else ''}, fill {args.fill} ep, "
        f"timed {args.timed} ep, repeat {args.repeat}; {time.strftime('%Y-%m-%d %H:%M')}"
    )
    results: dict = {"args": vars(args), "table": [], "compare": None, "benchmarl": None, "prefill": None}

    if not args.only_benchmarl:
        rows = []
        for scen in args.scenarios.split(","):
            for preset in args.presets.split(","):
                for R in (int(x) for x in args.runs.split(",")):
                    per_precision = {p: [] for p in precisions}
                    for k in range(args.repeat):  # precisions interleaved, so both see the same machine load
                        for prec in precisions:
                            tree = args.baseline if prec == "baseline" else None
                            kind, _, comp = ("fp32" if tree else prec).partition("+")
                            extra = {"learner.precision": kind, **({"learner.compile": True} if comp else {})}
                            r = run_sub({**base, "preset": preset, "scenario": scen, "runs": R, "extra": extra}, tree)
                            r["precision"] = prec
                            per_precision[prec].append(r)
                            print(
                                f"  {preset} {scen} R={R} {prec} rep {k}: {1e6 * r['learn_s_per_step']:.0f} us/step",
                                file=sys.stderr,
                                flush=True,
                            )
                    for reps in per_precision.values():
                        rows.append(reps)
                        results["table"].append(reps)
        print("\n## Training speed, paper schedule (learning regime; projected to the paper's episodes)\n")
        print(
            "| preset | scenario | R | precision | us/step learn (med, min) | update ms | projected min (med, min) "
            "| split % world acting add sample update prio log | peak RSS MB | full |D|=1e6 GB |"
        )
        print("|---|---|---|---|---|---|---|---|---|---|")
        for reps in rows:
            r0 = reps[0]
            med, mn = median_min([r["learn_s_per_step"] for r in reps])
            pm, pmin = median_min([project(r, PAPER_EPISODES[r["scenario"]]) for r in reps])
            best = min(reps, key=lambda r: r["learn_s_per_step"])
            print(
                f"| {r0['preset']} | {r0['scenario']} | {r0['runs']} | {r0['precision']} | {1e6 * med:.0f}, {1e6 * mn:.0f} "
                f"| {statistics.median(r['update_ms'] for r in reps):.1f} | {pm / 60:.1f}, {pmin / 60:.1f} "
                f"| {fmt_split(best)} | {max(r['maxrss_mb'] for r in reps):.0f} | {r0['buffer_full_gb']:.2f} |"
            )
        tgt = [
            reps
            for reps in rows
            if reps[0]["preset"] == "macph" and reps[0]["scenario"] == "navigation" and reps[0]["runs"] == 5
        ]
        for reps in tgt:
            pm = statistics.median(project(r, 60_000) for r in reps)
            um = statistics.median(r["update_ms"] for r in reps)
            print(
                f"\nTargets ({reps[0]['precision']}): MACPH navigation, 5 runs, 60k episodes <= {TARGET_MIN} min: "
                f"projected {pm / 60:.1f} min ({'meets' if pm <= TARGET_MIN * 60 else 'misses'}); the R = 5 update "
                f"<= {TARGET_UPDATE_MS} ms: {um:.1f} ms ({'meets' if um <= TARGET_UPDATE_MS else 'misses'}); "
                f"full buffers {reps[0]['buffer_full_gb']:.2f} GB + the process (peak RSS here "
                f"{reps[0]['maxrss_mb']:.0f} MB with {args.fill + args.timed} episodes stored)"
            )

    if args.prefill and not args.only_benchmarl:
        reps = [
            run_sub(
                {**base, "preset": "macph", "scenario": "navigation", "runs": 5, "fill": 0, "prefill": args.prefill}
            )
            for _ in range(args.repeat)
        ]
        ref = [
            reps_
            for reps_ in results["table"]
            if reps_[0]["preset"] == "macph" and reps_[0]["scenario"] == "navigation" and reps_[0]["runs"] == 5
        ]
        results["prefill"] = reps
        med, mn = median_min([r["learn_s_per_step"] for r in reps])
        print(f"\n## MACPH navigation R=5 with the buffer prefilled to {args.prefill:,} transitions per run\n")
        print(
            "| us/step learn (med, min) | update ms (incl. sample+prio) | split % world acting add sample update prio log "
            "| peak RSS MB | projected min, 60k episodes |"
        )
        print("|---|---|---|---|---|")
        if ref:  # the fill phase rate comes from the ordinary run (prefilled runs skip it)
            fill_rate = statistics.median(r["fill_s_per_step"] for r in ref[0])
        else:
            fill_rate = statistics.median(
                r["learn_s_per_step"] - r["update_ms"] / 1e3 / r["update_every"] for r in reps
            )
        proj = [project({**r, "fill_s_per_step": fill_rate}, 60_000) for r in reps]
        best = min(reps, key=lambda r: r["learn_s_per_step"])
        print(
            f"| {1e6 * med:.0f}, {1e6 * mn:.0f} | {statistics.median(r['update_ms'] for r in reps):.1f} "
            f"| {fmt_split(best)} | {max(r['maxrss_mb'] for r in reps):.0f} | {statistics.median(proj) / 60:.1f} |"
        )
        print(
            "(a paper-length navigation run holds min(steps, 1e6) transitions: 0.67e6 on average over its "
            "1.5M steps, full from episode 40,000 on; peak RSS here includes the full 1e6 ring and trees)"
        )

    if not args.no_compare and not args.only_benchmarl:
        preset = "macph" if "macph" in args.presets else args.presets.split(",")[0]
        scen = args.scenarios.split(",")[0]
        variant = [p for p in precisions if p != "baseline"][-1]  # the last variant listed
        kind, _, comp = variant.partition("+")
        cmp_extra = {"learner.precision": kind, **({"learner.compile": True} if comp else {})}
        ratios, lock_t, seq_t = [], [], []
        for k in range(args.repeat):
            lock = project(
                run_sub({**base, "preset": preset, "scenario": scen, "runs": 5, "extra": cmp_extra}),
                PAPER_EPISODES[scen],
            )
            seq = sum(
                project(
                    run_sub({**base, "preset": preset, "scenario": scen, "runs": 1, "seed": s, "extra": cmp_extra}),
                    PAPER_EPISODES[scen],
                )
                for s in range(5)
            )
            ratios.append(seq / lock)
            lock_t.append(lock)
            seq_t.append(seq)
            print(f"  compare rep {k}: lockstep {lock / 60:.1f} min, sequential {seq / 60:.1f} min", file=sys.stderr)
        results["compare"] = {"ratios": ratios, "lockstep_s": lock_t, "sequential_s": seq_t}
        print(
            f"\n## 5 runs in lockstep vs the same 5 runs one after another ({preset}, {scen}, {variant}, projected)\n"
        )
        print("| | lockstep R=5 (min) | 5 × R=1 sequential (min) | ratio (med, min) |")
        print("|---|---|---|---|")
        print(
            f"| {preset} {scen} | {statistics.median(lock_t) / 60:.1f} | {statistics.median(seq_t) / 60:.1f} "
            f"| {statistics.median(ratios):.2f}×, {min(ratios):.2f}× |"
        )
        print(f"Target >= 3×: {'meets' if statistics.median(ratios) >= 3 else 'misses'}")

    if not args.no_benchmarl or args.only_benchmarl:
        print_benchmarl(args, results)

    if args.json:
        Path(args.json).write_text(json.dumps(results, indent=1))


BENCHMARL_OVERRIDES = {
    # BenchMARL MADDPG defaults (benchmarl/conf/algorithm/maddpg.yaml, experiment/base_experiment.yaml)
    "envs_per_run": 10,  # off_policy_n_envs_per_worker: 10
    "episode_length": 100,  # max_n_frames per episode (VMAS max_steps 100)
    "update_every": 600,  # off_policy_collected_frames_per_batch 6000 = 10 envs x 600 steps
    "updates_per_round": 1000,  # off_policy_n_optimizer_steps
    "learner.batch_size": 128,  # off_policy_train_batch_size
    "learner.hidden": 256,  # mlp num_cells [256, 256]
    "learner.activation": "tanh",  # layer_class Linear, activation_class Tanh
    "learner.gamma": 0.99,
    "learner.tau": 0.005,  # polyak_tau
    "learner.lr": 5e-5,
    "learner.replay.capacity": 1_000_000,  # replay_buffer_memory_size
}


def benchmarl_args(args, iterations: int, shared: bool = False) -> dict:
    frames_per_iter = 6000
    steps_per_iter = frames_per_iter // BENCHMARL_OVERRIDES["envs_per_run"]
    ep_len = BENCHMARL_OVERRIDES["episode_length"]
    # fill = one iteration (6000 frames), then `iterations` timed iterations
    fill_ep = steps_per_iter // ep_len
    extra = {**BENCHMARL_OVERRIDES, "learning_starts": frames_per_iter, "checkpoint_every": 10**6, "eval_every": 10}
    if shared:  # BenchMARL's defaults share_policy_params / share_param_critic: True
        extra["learner.share_params"] = True
    if getattr(args, "benchmarl_compile", False):
        extra["learner.compile"] = True
    return dict(
        preset="maddpg",
        scenario="navigation",
        runs=1,
        seed=0,
        threads=args.threads,
        update_threads=args.update_threads,
        fill=fill_ep,
        timed=iterations * steps_per_iter // ep_len,
        episode_length=ep_len,
        extra=extra,
    )


BENCHMARL_VARIANTS = (
    ("independent networks (the paper's MADDPG)", False),
    ("shared actor and critic (BenchMARL's default; learner.share_params=true)", True),
)


def benchmarl_ref(value: str) -> float:
    """BenchMARL's seconds per 100k frames: a number, or the --json file of bench/benchmarl_reference.py."""
    try:
        return float(value)
    except ValueError:
        with open(value) as f:
            return float(json.load(f)["s_per_100k_frames_median"])


def print_benchmarl(args, results) -> None:
    frames = 100_000
    ref = benchmarl_ref(args.benchmarl_ref)
    rows, results["benchmarl"] = [], {}
    for label, shared in BENCHMARL_VARIANTS:
        reps = []
        for k in range(args.repeat):
            reps.append(run_sub(benchmarl_args(args, args.benchmarl_iterations, shared)))
            print(
                f"  benchmarl {'shared' if shared else 'independent'} rep {k}: {reps[-1]['update_ms']:.2f} ms/update",
                file=sys.stderr,
                flush=True,
            )
        per = []
        for r in reps:
            E = r["envs_per_run"]
            steps = frames / E
            updates = frames / (E * r["update_every"]) * r["updates_per_round"]
            per.append(steps * r["collect_s_per_step"] + updates * r["update_ms"] / 1e3)
        r = min(reps, key=lambda r: r["update_ms"])
        results["benchmarl"]["shared" if shared else "independent"] = {"reps": reps, "s_per_100k_frames": per}
        med, mn = median_min(per)
        coll = frames / r["envs_per_run"] * r["collect_s_per_step"]
        rows.append(
            f"| {label} | {med:.1f}, {mn:.1f} | {statistics.median(x['update_ms'] for x in reps):.2f} "
            f"| {coll:.1f} | {ref / med:.2f}× less |"
        )
        if shared:
            verdict = "meets" if ref / med >= 3 else "misses"
    print(
        "\n## BenchMARL MADDPG-shaped work (10 envs, 100-step episodes, 6000 frames/iteration, 1000 steps "
        "of batch 128, 256x256 tanh, |D| 1e6)\n"
    )
    print(f"threads {args.threads}, update threads {args.update_threads or args.threads}\n")
    print(
        f"| macph maddpg | s per 100k frames (med, min) | update ms | collection s per 100k frames | vs BenchMARL {ref:.0f} s |"
    )
    print("|---|---|---|---|---|")
    for row in rows:
        print(row)
    print(f"Target >= 3× less than BenchMARL's {ref:.0f} s on the same (shared-parameter) work: {verdict}")


if __name__ == "__main__":
    main()
