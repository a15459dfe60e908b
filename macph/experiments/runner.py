"""Executes protocols: each job is one batched training, skipped when done, resumed when interrupted.

Locally jobs run one after another in this process (each job already batches its runs) or in a
process pool (``jobs > 1``); on a cluster the same job function is dispatched as Ray tasks.
"""

from __future__ import annotations

import contextlib
import json
import sys
from collections.abc import Callable, Iterable, Iterator, Sequence
from concurrent.futures import ProcessPoolExecutor
from dataclasses import dataclass
from pathlib import Path

from macph.experiments.protocols import PROTOCOLS, Job, Protocol, get_protocol
from macph.outdir import (
    REPORT_NAMES,
    check_out_text,
    claim_output_folder,
    folder_lock,
    is_moved_aside,
    move_aside,
    output_folder,
)
from macph.rundir import CONFIG, FINISHED, INTERRUPTED, RunDirError, has_checkpoint, read_status

GREEDY_EVAL_EPISODES = 10
"""Noise-free evaluation episodes per evaluation point in every protocol job (logged beside the
training returns; they never touch the training's worlds or random streams)."""


@dataclass(frozen=True)
class JobSpec:
    """A job resolved at a scale: everything a worker needs (plain data, picklable)."""

    run_dir: str
    """Where the job's run directory lives."""
    preset: str
    """Learner preset."""
    scenario: str
    """Scenario."""
    overrides: dict
    """Dotted config overrides, scale already applied."""
    progress: bool = False
    """Show a progress bar."""
    overwrite: bool = False
    """A job folder that holds something else is moved to a dated sibling instead of refused."""


def scaled_overrides(job: Job, protocol: Protocol, scale: float, runs: int, seed: int = 0) -> dict:
    """Config overrides for ``job`` at ``scale`` (episodes, change points, cadence, learning start)."""
    if not 0 < scale <= 1:
        raise ValueError(f"--scale must be in (0, 1], got {scale}")
    if runs <= 0:
        raise ValueError(f"--runs must be > 0, got {runs}")
    episodes = max(2, round(job.episodes * scale))
    eval_every = max(1, round(protocol.eval_every * scale))
    over = {
        "runs": runs * job.points,
        "episodes": episodes,
        "eval_every": eval_every,
        "seed": seed,
        "greedy_eval_episodes": GREEDY_EVAL_EPISODES,
        **job.overrides,
    }
    for key, values in job.grid.items():  # a batched grid: point p's value for its runs, point-major
        over[key] = [v for v in values for _ in range(runs)]
    over["checkpoint_every"] = max(eval_every, min(1000, episodes // 10 or 1))
    if job.change_points:
        cps: list[int] = []
        for c in job.change_points:
            v = max(1, round(c * scale))
            cps.append(max(v, cps[-1] + 1) if cps else v)
        over["change_points"] = cps
    if scale < 1:
        # the original starts learning after batch_size * 25 transitions; shrink it with the
        # protocol so a quick look still learns, but never below one batch
        over["learning_starts"] = max(1024, round(1024 * 25 * scale))
        # compiling the update takes about a minute the first time: it pays for a long job, not for a
        # quick look, so a shrunk job runs eager (the same arithmetic up to float32 rounding)
        over.pop("learner.compile", None)
    return over


def job_specs(
    protocol: Protocol,
    out: Path,
    scale: float,
    runs: int,
    progress: bool,
    save_buffers: bool = False,
    seed: int = 0,
    overwrite: bool = False,
) -> list[JobSpec]:
    """Resolve every job of ``protocol`` under ``out/<protocol>/`` (``save_buffers``: checkpoints hold the
    replay buffers, so an interrupted job resumes exactly; without, it starts again, :func:`run_job`;
    ``seed``: the base seed of every job, so a second ``out`` folder with another seed holds runs
    independent of the first, :func:`macph.experiments.records.merge_runs`)."""
    base = Path(out) / protocol.name
    extra = {"save_buffers": True} if save_buffers else {}
    return [
        JobSpec(
            str(base / job.name),
            job.preset,
            job.scenario,
            {**scaled_overrides(job, protocol, scale, runs, seed), **extra},
            progress,
            overwrite,
        )
        for job in protocol.jobs
    ]


def job_status(run_dir: Path) -> str:
    """done | partial | new, from the run directory's meta.json and checkpoint."""
    if read_status(run_dir) in FINISHED:
        return "done"
    return "partial" if has_checkpoint(run_dir) else "new"


def check_job_folder(spec: JobSpec) -> None:
    """Refuse (``RunDirError``) a job folder that holds something else than this job's run: files that are not
    a run, or another run (another --scale, --runs or reading?), unless ``spec.overwrite``. Writes nothing."""
    from macph.training import resolve_train_config
    from macph.training.run_dir import OutState, out_state

    if spec.overwrite:
        return
    run_dir = Path(spec.run_dir)
    state = out_state(run_dir, resolve_train_config(spec.preset, spec.scenario, overrides=spec.overrides))
    if state == OutState.OTHER_RUN:
        raise RunDirError(
            f"{run_dir} holds a run with a different config (another --scale, --runs or reading?); use another "
            f"--out, or --overwrite to move it to a dated sibling"
        )
    if state == OutState.FOREIGN:
        from macph.outdir import describe, listing

        raise RunDirError(
            f"{run_dir} is not empty and holds no run ({describe(listing(run_dir))}); use another --out, or "
            f"--overwrite to move its contents to a dated sibling"
        )


def run_job(spec: JobSpec, threads: int | None = None) -> tuple[str, str]:
    """Train one job to completion (skip if done, resume if partial); returns (run_dir, status)."""
    from macph.training import resolve_train_config, run_training
    from macph.training.config import load_config

    if threads:
        import torch

        torch.set_num_threads(threads)
    run_dir = Path(spec.run_dir)
    check_job_folder(spec)
    status = job_status(run_dir)
    if status != "new" and spec.overwrite:
        from macph.training.config import training_identity

        cfg = resolve_train_config(spec.preset, spec.scenario, overrides=spec.overrides)
        if training_identity(load_config(run_dir / CONFIG)) != training_identity(cfg):
            status = "other"
    if status == "done":
        return str(run_dir), "skipped"
    restart = status == "other"
    if status == "partial" and not load_config(run_dir / CONFIG).save_buffers:
        # its checkpoints hold no replay buffers: a resume would start them empty, which is not the protocol's
        # uninterrupted training (it changes results), so the job starts again
        print(
            f"note: {run_dir} was interrupted and its checkpoints hold no replay buffers: starting it again from "
            f"episode 0 (reproduce --save-buffers makes interrupted jobs resume exactly)",
            file=sys.stderr,
        )
        status, restart = "new", True
    if status == "partial":
        st, _ = run_training(resume=run_dir, progress=spec.progress)
    else:  # new, or started again: the old contents move to a dated sibling (never deleted)
        st, _ = run_training(
            spec.preset,
            spec.scenario,
            overrides=spec.overrides,
            out=run_dir,
            overwrite=restart or spec.overwrite,
            progress=spec.progress,
        )
    if st == "done":
        from macph.experiments.plots import draw_run_curve

        draw_run_curve(run_dir)
    return str(run_dir), st


RAY_RETRIES = 2
"""A Ray task whose worker dies is retried this often; the retry resumes the job from its last checkpoint."""


def run_jobs(
    specs: list[JobSpec], jobs: int = 1, use_ray: bool = False, ray_address: str | None = None
) -> list[tuple[str, str]]:
    """Run every spec: here, in a process pool, or as Ray tasks (one CPU each).

    With Ray, ``ray_address`` names an existing cluster (``ray://host:10001`` or ``auto``); None starts a
    local one unless this process is already connected. Each task writes its run directory at the path
    the spec names, on the node that runs it: on a cluster of several machines, ``--out`` must be a file
    system every node shares. A task whose worker dies is retried (:data:`RAY_RETRIES`) and resumes from
    its last checkpoint; a task that raises fails the call, and rerunning the same command skips the jobs
    that finished and resumes the others."""
    if use_ray:
        try:
            import ray
        except ImportError:
            raise ValueError("--ray needs Ray: pip install 'macph[ray]'") from None
        if not ray.is_initialized():
            ray.init(address=ray_address, log_to_driver=False)
        remote = ray.remote(num_cpus=1, max_retries=RAY_RETRIES)(run_job)
        return ray.get([remote.remote(s, 1) for s in specs])  # type: ignore[call-arg]
    if jobs <= 1:
        results = []
        for s in specs:  # a job stopped by Ctrl-C or SIGTERM stops the others too
            results.append(run_job(s))
            if results[-1][1] == INTERRUPTED:
                break
        return results
    import multiprocessing as mp

    with ProcessPoolExecutor(max_workers=jobs, mp_context=mp.get_context("spawn")) as pool:
        futures = [
            pool.submit(run_job, JobSpec(s.run_dir, s.preset, s.scenario, s.overrides, False, s.overwrite), 1)
            for s in specs
        ]
        return [f.result() for f in futures]


def write_report_folder(
    record_dirs: Sequence[Path],
    out: Path,
    overwrite: bool = False,
    log: Callable[[str], None] | None = None,
    **kwargs: object,
) -> list[Path]:
    """:func:`macph.experiments.report.write_report` into ``out`` under the output-folder rule
    (:func:`macph.outdir.claim_output_folder`: new, empty, or a folder a report was written to; ``overwrite``
    moves anything else there to a dated sibling), recording what it wrote in the folder's manifest."""
    from macph.experiments.report import write_report

    out = check_out_text("--out", out) or Path(out)
    with output_folder(out, "--out", REPORT_NAMES, overwrite, log=log) as written:
        written += write_report(record_dirs, out, **kwargs)  # type: ignore[arg-type]
    return written


class ReproduceInterrupted(KeyboardInterrupt):
    """A job of ``reproduce`` was stopped by Ctrl-C or SIGTERM (its training said so in one line)."""

    def __init__(self, signum: int) -> None:
        super().__init__(signum)
        self.signum, self.reported = signum, True


def _check_protocol_folder(proto_dir: Path, name: str, specs: Sequence[JobSpec], overwrite: bool) -> None:
    """Before any training: ``<out>/<protocol>`` must be (or become) a folder whose ``protocol.json`` (if any)
    is this protocol's, whose job folders hold nothing but these jobs' runs, and whose ``report/`` is a report
    folder; else refused naming it (``overwrite``: checked again, and moved aside, when written)."""
    flag = "--out"
    if proto_dir.exists() and not proto_dir.is_dir():
        raise RunDirError(f"{flag}: {proto_dir} is a file, not a folder")
    record = proto_dir / "protocol.json"
    if not overwrite:
        if record.exists() and _protocol_name(record) != name:
            raise RunDirError(
                f"{record} exists and is not macph's record of the {name} protocol; use another --out, or "
                f"--overwrite to move it to a dated sibling"
            )
        if (proto_dir / "report").exists():
            claim_output_folder(proto_dir / "report", flag, REPORT_NAMES, overwrite=False)
    for spec in specs:
        check_job_folder(spec)


@contextlib.contextmanager
def protocol_lock(proto_dir: Path) -> Iterator[None]:
    """Hold ``<out>/<protocol>/`` (the folder itself, ``flock``: nothing is written) exclusively: two
    ``reproduce --only`` calls of one protocol (two lanes of one study) then check and write its
    ``protocol.json`` and ``report/`` one after the other, each over one consistent set of finished jobs
    (``report/`` alone is also held by :func:`macph.outdir.output_folder` while it is written). Trainings run
    outside the lock."""
    with folder_lock(proto_dir):
        yield


def _protocol_name(path: Path) -> str | None:
    try:
        data = json.loads(path.read_text(encoding="utf-8"))
    except (OSError, ValueError):
        return None
    return data.get("name") if isinstance(data, dict) and isinstance(data.get("name"), str) else None


def reproduce(
    target: str,
    scale: float = 1.0,
    out: str | Path = "results",
    runs: int = 5,
    jobs: int = 1,
    use_ray: bool = False,
    progress: bool = True,
    only: Iterable[str] | None = None,
    ray_address: str | None = None,
    save_buffers: bool = False,
    seed: int = 0,
    overwrite: bool = False,
) -> list[Path]:
    """Run a paper target (or ``all``) and write its report; returns the report files.

    It writes ``out/<protocol>/``: ``protocol.json``, one run directory per job and ``report/``, each of which
    must be new, empty or the project's own (checked for every protocol before any training; ``overwrite``
    moves what is not to a dated sibling); nothing else in ``out`` is touched.

    ``seed`` is every job's base seed (default 0, the seeds of ``results/scale1``): more runs of a
    protocol go to another ``out`` folder with another seed, and ``macph claims --more-runs`` pools them.

    ``only`` keeps the jobs whose preset or job name is listed (e.g. ``("macph", "maddpg")``), so the
    configurations that matter most can be trained first; the report then covers the jobs that are
    done, and a later call without ``only`` skips them.
    """
    out = check_out_text("--out", out) or Path(out)
    if out.exists() and not out.is_dir():
        raise RunDirError(f"--out {out} is a file, not a folder")
    names = list(PROTOCOLS) if target == "all" else [get_protocol(target).name]
    if jobs <= 0:
        raise ValueError(f"--jobs must be > 0, got {jobs}")
    if isinstance(seed, bool) or not isinstance(seed, int) or seed < 0:
        raise ValueError(f"--seed must be an integer >= 0, got {seed!r}")
    wanted = set(only or ())
    if wanted:
        known = {j.preset for n in names for j in PROTOCOLS[n].jobs} | {
            j.name for n in names for j in PROTOCOLS[n].jobs
        }
        unknown = sorted(wanted - known)
        if unknown:
            raise ValueError(
                f"--only {', '.join(unknown)}: not a preset or job of {target}; choose from {', '.join(sorted(known))}"
            )
    chosen: dict[str, list[JobSpec]] = {}
    for name in names:  # every folder checked before the first training starts
        protocol = PROTOCOLS[name]
        show = progress and jobs == 1 and not use_ray
        specs = job_specs(protocol, out, scale, runs, show, save_buffers, seed, overwrite)
        if wanted:  # job_specs keeps the protocol's job order
            specs = [s for j, s in zip(protocol.jobs, specs) if j.preset in wanted or j.name in wanted]
            if not specs:
                continue
        with protocol_lock(out / name) if (out / name).is_dir() else contextlib.nullcontext():
            _check_protocol_folder(out / name, name, specs, overwrite)
        chosen[name] = specs
    files: list[Path] = []
    for name, specs in chosen.items():
        protocol = PROTOCOLS[name]
        results = run_jobs(specs, jobs=jobs, use_ray=use_ray, ray_address=ray_address)
        proto_dir = out / name
        proto_dir.mkdir(parents=True, exist_ok=True)
        with protocol_lock(proto_dir):
            files += _write_protocol_outputs(protocol, proto_dir, results, out, scale, runs, seed, overwrite)
    return files


def _write_protocol_outputs(
    protocol: Protocol,
    proto_dir: Path,
    results: list[tuple[str, str]],
    out: Path,
    scale: float,
    runs: int,
    seed: int,
    overwrite: bool,
) -> list[Path]:
    """After the trainings (under :func:`protocol_lock`): ``protocol.json`` and the report of every finished
    job of the protocol."""
    from macph.training.checkpoint import atomic_write_bytes

    name = protocol.name
    # the report covers every finished job of the protocol, also those an earlier --only call trained
    every = job_specs(protocol, out, scale, runs, False, seed=seed)
    done = {d for d, _ in results} | {s.run_dir for s in every if job_status(Path(s.run_dir)) == "done"}
    status = dict(results)
    record = {
        "name": name,
        "title": protocol.title,
        "window": protocol.window,
        "scale": scale,
        "runs": runs,
        "seed": seed,
        "jobs": [{"run_dir": s.run_dir, "status": status.get(s.run_dir, job_status(Path(s.run_dir)))} for s in every],
    }
    record_path = proto_dir / "protocol.json"
    if overwrite and record_path.exists() and _protocol_name(record_path) != name:
        print(f"note: moved the previous {record_path} to {move_aside(record_path)}", file=sys.stderr)
    atomic_write_bytes(record_path, json.dumps(record, indent=2).encode())
    stopped = [st for _, st in results if st == INTERRUPTED]
    if stopped:  # the job said so; the report waits for the rerun
        from macph.training.state import last_stop_signal

        raise ReproduceInterrupted(last_stop_signal() or 2)
    return write_report_folder(
        [Path(s.run_dir) for s in every if s.run_dir in done],
        proto_dir / "report",
        overwrite=overwrite,
        log=lambda msg: print(msg, file=sys.stderr),
        window=protocol.window,
        title=protocol.title,
        target=name,
    )


def find_run_dirs(paths: Iterable[str | Path]) -> list[Path]:
    """Run directories among ``paths`` or below them (a run directory holds config.yaml); below a path, the
    old contents that ``--overwrite`` or a restart moved to a dated sibling (``<name>.old-<date>``) are left
    out (name such a folder itself to include it)."""
    found: list[Path] = []
    for p in map(Path, paths):
        if not p.exists():
            raise ValueError(f"{p} does not exist")
        if (p / CONFIG).exists():
            found.append(p)
        else:
            below = (c.parent for c in p.rglob(CONFIG))
            found.extend(sorted(d for d in below if not any(is_moved_aside(Path(n)) for n in d.relative_to(p).parts)))
    return found
