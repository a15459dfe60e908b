"""The ``macph`` command: train, eval, render, report, reproduce, demo.

Every user error (unknown preset, scenario or key, bad value, unusable run directory, damaged
checkpoint, a file that cannot be written) is one line on stderr starting with ``error:`` and exit
status 2; nothing already written is touched. Ctrl-C and SIGTERM stop a training at the next episode
boundary with a checkpoint and one line (exit status 130 and 143: 128 + the signal).
"""

from __future__ import annotations

import functools
import signal
import sys
from pathlib import Path
from typing import NoReturn

import typer
from typer.core import TyperCommand

app = typer.Typer(
    add_completion=False,
    no_args_is_help=True,
    rich_markup_mode=None,
    pretty_exceptions_enable=False,
    help="Cooperative multi-agent RL in non-stationary worlds with unknown change points (MACPH).",
)

USER_ERRORS: tuple[type[BaseException], ...] = (ValueError, FileNotFoundError)


def _fail(msg: object) -> NoReturn:
    typer.echo(f"error: {_one_line(msg)}", err=True)
    raise typer.Exit(2)


def _one_line(msg: object) -> str:
    """An exception's message on one line (OSError: its reason and file)."""
    if isinstance(msg, OSError) and msg.strerror:
        return f"{msg.strerror}: {msg.filename}" if msg.filename else msg.strerror
    return " ".join(str(msg).split())


def _user_errors() -> tuple[type[BaseException], ...]:
    """The exceptions that are the user's to fix. Evaluated while an exception propagates, an interruption
    inside ``import torch`` included, so it imports nothing: an error of a module is one of its classes,
    so that module is loaded already."""
    found = []
    for module, name in (("macph.rundir", "RunDirError"), ("macph.training.checkpoint", "CheckpointError")):
        cls = getattr(sys.modules.get(module), name, None)
        if cls is not None:
            found.append(cls)
    return (*USER_ERRORS, *found, OSError)


def _out(flag: str, value: str | None) -> Path | None:
    """A path option's value; an empty one is refused (it would be the working directory)."""
    if value is not None and not value.strip():
        _fail(f"{flag} is empty: name a folder (an empty value would be the working directory)")
    return None if value is None else Path(value)


def _interrupted_status() -> int:
    """The exit status of a training a signal stopped: 128 + the signal (130 Ctrl-C, 143 SIGTERM)."""
    from macph.training.state import last_stop_signal

    return 128 + (last_stop_signal() or signal.SIGINT)


def _print_result(status: str, out_dir: Path) -> None:
    """The final status line and, for a finished run, its summary."""
    typer.echo(f"{status}: {out_dir}")
    summary = out_dir / "summary.md"
    if status == "done" and summary.exists():
        typer.echo(summary.read_text())


def _config_help() -> str:
    """Every config field with its default, for ``macph train --help``."""
    from macph.configs import field_docs
    from macph.training.config import TrainConfig

    rows = field_docs(TrainConfig)
    lines = [
        "Config fields (set with --set KEY=VALUE or a YAML file; learner.* defaults shown for the macph preset):",
        "",
    ]
    for name, default, doc in rows:
        lines.append(f"  {name} = {default}")
        if doc:
            lines.append(f"      {doc}")
    return "\n".join(lines)


def _parse_sets(items: list[str]) -> dict[str, object]:
    from macph.configs import parse_value

    out: dict[str, object] = {}
    for item in items:
        if "=" not in item:
            _fail(f"--set expects KEY=VALUE, got {item!r}")
        key, _, text = item.partition("=")
        out[key.strip()] = parse_value(text.strip())
    return out


TRAIN_HELP = "Train R runs of a preset in lockstep; writes a run directory (config, returns, evals, TensorBoard, checkpoints, plot)."


class _TrainCommand(TyperCommand):
    """``macph train --help`` ends with every config field, its default and meaning (built on demand)."""

    def format_epilog(self, ctx, formatter) -> None:  # noqa: ANN001
        formatter.write("\n" + _config_help() + "\n")


@app.command(help=TRAIN_HELP, cls=_TrainCommand)
def train(
    preset: str | None = typer.Option(
        None, help="ddpg | maddpg | matd3 | mac | map | mah | macph | macph-td3 [default: macph]"
    ),
    scenario: str | None = typer.Option(
        None, help="navigation | communication | navigation-ns | communication-ns [default: navigation]"
    ),
    env: str | None = typer.Option(
        None,
        help="Train on your own PettingZoo ParallelEnv instead of a scenario: module:callable returning it "
        "(e.g. mpe2.simple_tag_v4:parallel_env); its keyword arguments with --set env_kwargs.KEY=VALUE.",
    ),
    runs: int | None = typer.Option(None, help="Independent runs trained as one batch [default: 1]."),
    episodes: int | None = typer.Option(None, help="Training episodes per run [default: 60000]."),
    seed: int | None = typer.Option(None, help="Base seed [default: 0]."),
    config: Path | None = typer.Option(None, help="YAML file of config fields (nested or dotted keys)."),
    set_: list[str] = typer.Option(
        [], "--set", help="Override a config field: KEY=VALUE (dotted keys, e.g. learner.lr=0.005). Repeatable."
    ),
    out_: str | None = typer.Option(
        None,
        "--out",
        help="Run directory [default: runs/<preset>-<scenario>]: a new path, an empty folder, or this run's own.",
    ),
    resume_: str | None = typer.Option(
        None, "--resume", help="Continue the run in this directory from its checkpoint (--episodes may extend it)."
    ),
    overwrite: bool = typer.Option(
        False, help="Train into --out although it holds something else: its contents move to a dated sibling."
    ),
    progress: bool = typer.Option(True, help="Show a progress bar."),
) -> None:
    out, resume = _out("--out", out_), _out("--resume", resume_)
    if resume is not None:
        given = [
            flag
            for flag, value in (
                ("--preset", preset),
                ("--scenario", scenario),
                ("--env", env),
                ("--runs", runs),
                ("--seed", seed),
                ("--config", config),
                ("--set", set_),
                ("--out", out),
                ("--overwrite", overwrite),
            )
            if value
        ]
        if given:
            _fail(
                f"--resume continues the run recorded in {resume}; {', '.join(given)} would change it "
                f"(only --episodes may extend it); train a new run with --out instead"
            )
    if env is not None and scenario is not None:
        _fail(f"--env and --scenario exclude each other: train either {env} or the scenario {scenario}")
    try:
        from macph.training import run_training

        status, out_dir = run_training(
            preset=preset,
            scenario=scenario,
            runs=runs,
            episodes=episodes,
            seed=seed,
            config_file=config,
            overrides=_parse_sets(set_),
            out=out,
            resume=resume,
            overwrite=overwrite,
            progress=progress,
            env=env,
        )
    except _user_errors() as exc:
        _fail(exc)
    if status == "failed":
        raise typer.Exit(3)
    if status == "interrupted":  # the training said so in one line
        raise typer.Exit(_interrupted_status())
    if status == "done":
        from macph.experiments.plots import draw_run_curve

        draw_run_curve(out_dir, warn=lambda msg: typer.echo(msg, err=True))
    _print_result(status, out_dir)


@app.command(help="List every config field with its default and meaning.")
def fields() -> None:
    typer.echo(_config_help())


@app.command(help="List the algorithm presets and their switches.")
def presets() -> None:
    from macph.learner import PRESETS

    for name, switches in PRESETS.items():
        desc = ", ".join(f"{k}={v}" for k, v in switches.items()) or "(defaults)"
        typer.echo(f"{name:10s} {desc}")


@app.command(name="eval", help="Greedy episodes (no exploration noise) of a run's checkpoint, in a chosen phase.")
def eval_(
    run: Path = typer.Argument(..., help="Run directory."),
    episodes: int = typer.Option(100, help="Greedy episodes per run."),
    phase: int | None = typer.Option(
        None, help="Phase index of the schedule (0 = before the first change) [default: the phase at the checkpoint]."
    ),
) -> None:
    try:
        from macph.training import evaluate_run

        if episodes <= 0:
            raise ValueError(f"--episodes must be > 0, got {episodes}")
        result = evaluate_run(run, episodes=episodes, phase=phase)
    except _user_errors() as exc:
        _fail(exc)
    typer.echo(
        f"greedy team return over {episodes} episodes, phase {result['phase']} (episode {result['checkpoint_episode']} checkpoint):"
    )
    for r, v in enumerate(result["per_run"]):
        typer.echo(f"  run {r}: {v:.3f}")
    typer.echo(f"  mean: {result['mean']:.3f}  std across runs: {result['std']:.3f}")


@app.command(help="Write a GIF of a greedy episode of a run's checkpoint (one per phase for -ns scenarios).")
def render(
    run: Path = typer.Argument(..., help="Run directory."),
    out_: str | None = typer.Option(
        None,
        "--out",
        help="Output folder [default: the run directory]: new, empty, a run directory, or one render wrote.",
    ),
    seed: int = typer.Option(0, help="Seed of the rendered episode."),
    run_index: int = typer.Option(0, "--run-index", help="Which run of the batch to show."),
    overwrite: bool = typer.Option(
        False, help="Write into --out although it holds other files: they move to a dated sibling first."
    ),
) -> None:
    out = _out("--out", out_)
    try:
        from macph.training import render_run

        paths = render_run(run, out or run, seed=seed, run_index=run_index, overwrite=overwrite)
    except _user_errors() as exc:
        _fail(exc)
    for p in paths:
        typer.echo(str(p))


@app.command(help="Run directories -> the paper's tables (Markdown, beside the paper's numbers) and figures.")
def report(
    runs: list[Path] = typer.Argument(..., help="Run directories (or folders that contain run directories)."),
    out_: str = typer.Option("report", "--out", help="Output folder: new, empty, or one a report was written to."),
    overwrite: bool = typer.Option(
        False, help="Write into --out although it holds other files: they move to a dated sibling first."
    ),
) -> None:
    out = _out("--out", out_)
    assert out is not None
    try:
        from macph.experiments.runner import find_run_dirs, write_report_folder

        dirs = find_run_dirs(runs)
        if not dirs:
            raise ValueError(f"no run directories found under {', '.join(map(str, runs))}")
        files = write_report_folder(dirs, out, overwrite=overwrite, log=lambda msg: typer.echo(msg, err=True))
    except _user_errors() as exc:
        _fail(exc)
    for f in files:
        typer.echo(str(f))


@app.command(
    help="Compare two finished runs (or configurations): both means with 95% CIs, the difference with its CI, Welch's p and the verdict of 'A above B'."
)
def compare(
    run_a: Path = typer.Argument(..., help="Run directory A."),
    run_b: Path = typer.Argument(..., help="Run directory B (same scenario and protocol)."),
    window: int | None = typer.Option(
        None, help="Evaluation points in the final window M (default: the paper's, 40 navigation / 20 communication)."
    ),
    reps: int = typer.Option(2000, help="Bootstrap resamples."),
    also_a: list[Path] = typer.Option(
        [],
        "--also-a",
        help="More runs of A's configuration trained with another base seed (`macph reproduce --seed`), "
        "pooled with A's. Repeatable.",
    ),
    also_b: list[Path] = typer.Option([], "--also-b", help="The same for B."),
) -> None:
    try:
        from macph.experiments.compare import all_scores, compare_scores, format_comparison, load_pooled_record

        if reps < 100:
            raise ValueError(f"--reps must be >= 100, got {reps}")
        if window is not None and window < 1:
            raise ValueError(f"--window must be at least 1 evaluation point, got {window}")
        rec_a = load_pooled_record([run_a, *also_a])  # both sides read first: a missing B is named as such
        rec_b = load_pooled_record([run_b, *also_b])
        a, b = all_scores(rec_a, window), all_scores(rec_b, window)
        if rec_a.scenario != rec_b.scenario:
            raise ValueError(f"{run_a} is {rec_a.scenario} and {run_b} is {rec_b.scenario}: not comparable")
        name_a = " + ".join(str(p) for p in (run_a, *also_a)) + (f" ({rec_a.runs} runs)" if also_a else "")
        name_b = " + ".join(str(p) for p in (run_b, *also_b)) + (f" ({rec_b.runs} runs)" if also_b else "")
        text = format_comparison(name_a, name_b, compare_scores(a, b, reps))
    except _user_errors() as exc:
        _fail(exc)
    try:  # pooled sides: every directory's code revisions, not only the first's
        from macph.experiments.compare import revision_note
        from macph.experiments.records import load_record

        recs_a = [rec_a] if not also_a else [load_record(p) for p in (run_a, *also_a)]
        recs_b = [rec_b] if not also_b else [load_record(p) for p in (run_b, *also_b)]
        note = revision_note(str(run_a), recs_a, str(run_b), recs_b)
    except _user_errors() as exc:
        _fail(exc)
    if note is not None:
        typer.echo(note, err=True)
    for path, rec in ((run_a, rec_a), (run_b, rec_b)):
        if rec.resumed_without_buffers:
            typer.echo(
                f"note: {path} was resumed from a checkpoint without its replay buffers: not an uninterrupted "
                "training, so not comparable with one as the same configuration",
                err=True,
            )
    typer.echo(text)


@app.command(
    help="REPRODUCTION.md: every claim of the paper with our numbers, 95% CIs, a verdict and the command behind it."
)
def claims(
    results: Path = typer.Argument(
        Path("results/scale1"), help="Folder of the scale-1 protocol runs (table2/, table3/, ...)."
    ),
    first_readings: Path | None = typer.Option(
        Path("results/scale1-readings-v1"), help="Runs under the first readings, for the readings table."
    ),
    out_: str = typer.Option(
        "REPRODUCTION.md",
        "--out",
        help="File to (re)write: new, or one holding the generated marker (its text above the marker is kept).",
    ),
    overwrite: bool = typer.Option(
        False, help="Write --out although it lacks the generated marker: the old file moves to a dated sibling."
    ),
    more_runs: list[Path] = typer.Option(
        [],
        "--more-runs",
        help="A folder of the same protocols trained with another base seed (`macph reproduce --seed`); "
        "its runs are pooled with RESULTS' in a section of their own. Repeatable.",
    ),
) -> None:
    try:
        from macph.experiments.reproduction import write_reproduction

        if not results.is_dir():
            raise ValueError(f"{results} is not a folder of protocol runs")
        for m in more_runs:
            if not m.is_dir():
                raise ValueError(f"--more-runs {m}: not a folder")
            if m.resolve() == results.resolve():
                raise ValueError(f"--more-runs {m} is RESULTS itself: its runs would be counted twice")
        out = _out("--out", out_)
        assert out is not None
        v1 = first_readings if first_readings is not None and first_readings.is_dir() else None
        path = write_reproduction(
            out, results, v1, more_runs, overwrite=overwrite, log=lambda msg: typer.echo(msg, err=True)
        )
    except _user_errors() as exc:
        _fail(exc)
    typer.echo(str(path))


def _check_study_runs(results: Path) -> None:
    """``results`` must hold at least one run of the adaptation study's protocols (a job directory with its
    readable record under suite-navigation/ or suite-communication/); else a report would be all "not run yet"."""
    from macph.experiments.protocols import PROTOCOLS
    from macph.experiments.records import load_record
    from macph.rundir import CONFIG

    names = [n for n in ("suite-navigation", "suite-communication") if n in PROTOCOLS]
    for path in (results / n / job.name for n in names for job in PROTOCOLS[n].jobs):
        if (path / CONFIG).is_file():
            try:
                load_record(path)
                return
            except ValueError:
                continue
    raise ValueError(
        f"{results} holds no runs of the adaptation study (no job of {' or '.join(f'{n}/' for n in names)} "
        f"there): run them first, e.g. macph reproduce suite-navigation --out {results}, or name the folder "
        f"that holds them"
    )


@app.command(
    help="ADAPTATION.md: the adaptation study on the change suite, every method's metrics with 95% CIs, verdicts "
    "against MADDPG and the command behind each row."
)
def adaptation(
    results: Path = typer.Argument(
        Path("results/scale1"), help="Folder holding the suite-navigation/ and suite-communication/ protocol runs."
    ),
    out_: str = typer.Option(
        "ADAPTATION.md",
        "--out",
        help="File to (re)write: new, or one holding the generated marker (its text above the marker is kept).",
    ),
    overwrite: bool = typer.Option(
        False, help="Write --out although it lacks the generated marker: the old file moves to a dated sibling."
    ),
) -> None:
    out = _out("--out", out_)
    assert out is not None
    try:
        from macph.experiments.adaptation_claims import MARKER, write_adaptation
        from macph.outdir import claim_output_file

        if not results.is_dir():
            raise ValueError(f"{results} is not a folder of protocol runs")
        _check_study_runs(results)
        claim_output_file(out, "--out", MARKER, overwrite, log=lambda msg: typer.echo(msg, err=True))
        path = write_adaptation(out, results)
    except _user_errors() as exc:
        _fail(exc)
    typer.echo(str(path))


@app.command(
    help="Run a paper protocol (table2..table5, fig4, fig5, all) and then its report; completed work is skipped."
)
def reproduce(
    target: str = typer.Argument(
        ...,
        help="table2 | table3 | table4 | table5 | fig4 | fig5 | readings-navigation | readings-communication | "
        "precision-navigation | compile-navigation | suite-navigation | suite-communication "
        "| all (macph.experiments.protocols)",
    ),
    scale: float = typer.Option(
        1.0, help="Shrink episodes and change points by this factor for a quick look (0 < scale <= 1)."
    ),
    out_: str = typer.Option(
        "results",
        "--out",
        help="Folder for the run directories and the report (it writes <out>/<target>/: protocol.json, one run "
        "directory per job, report/).",
    ),
    overwrite: bool = typer.Option(
        False,
        help="Where a job's folder, the report folder or protocol.json holds something else, move it to a dated "
        "sibling instead of refusing.",
    ),
    runs: int = typer.Option(5, help="Runs per configuration (the paper: 5)."),
    jobs: int = typer.Option(1, help="Configurations trained at once in a local process pool."),
    ray: bool = typer.Option(
        False, "--ray", help="Dispatch configurations as Ray tasks (needs `pip install macph[ray]`)."
    ),
    progress: bool = typer.Option(True, help="Show progress bars."),
    ray_address: str | None = typer.Option(
        None, "--ray-address", help="With --ray: an existing cluster (ray://host:10001 or auto); default: a local one."
    ),
    only: str = typer.Option(
        "",
        help="Comma-separated presets or job names to train now (e.g. macph,maddpg); the rest wait for a later call. "
        "A preset selects every job of that preset, also its variants with other settings (a suite's "
        "navigation-rot180-maddpg-ere is a maddpg job): name jobs to pick one.",
    ),
    save_buffers: bool = typer.Option(
        False,
        "--save-buffers",
        help="Checkpoints hold the replay buffers (GBs per job), so an interrupted job resumes exactly; "
        "without them an interrupted job starts again.",
    ),
    seed: int = typer.Option(
        0,
        help="Base seed of every job. More runs of a protocol: another --out with another seed "
        "(e.g. --out results/scale1-seed1000 --seed 1000), pooled by `macph claims --more-runs`.",
    ),
) -> None:
    out = _out("--out", out_)
    try:
        from macph.experiments.runner import reproduce as run_reproduce

        wanted = [w.strip() for w in only.split(",") if w.strip()] or None
        if ray_address is not None and not ray:
            raise ValueError("--ray-address needs --ray")
        files = run_reproduce(
            target,
            scale=scale,
            out=out or Path("results"),  # never None: --out has a default
            runs=runs,
            jobs=jobs,
            use_ray=ray,
            progress=progress,
            only=wanted,
            ray_address=ray_address,
            save_buffers=save_buffers,
            seed=seed,
            overwrite=overwrite,
        )
    except _user_errors() as exc:
        _fail(exc)
    for f in files:
        typer.echo(str(f))


@app.command(
    help="The small default job: MACPH on non-stationary navigation, 2 runs, change points scaled down; then a plot, a summary and GIFs."
)
def demo(
    out_: str = typer.Option("runs/demo", "--out", help="Run directory."),
    episodes: int = typer.Option(6000, help="Episodes per run (change points at 1/2 and 3/4 of them)."),
    progress: bool = typer.Option(True, help="Show a progress bar."),
) -> None:
    out = _out("--out", out_)
    assert out is not None
    try:
        from macph.training import render_run, run_training

        if episodes < 4:
            raise ValueError(f"--episodes must be >= 4, got {episodes}")
        cps = [episodes // 2, (3 * episodes) // 4]
        status, out_dir = run_training(
            preset="macph",
            scenario="navigation-ns",
            runs=2,
            episodes=episodes,
            seed=0,
            config_file=None,
            overrides={"change_points": cps, "eval_every": 100, "checkpoint_every": 500},
            out=out,
            resume=out if (out / "checkpoint.pt").exists() else None,
            overwrite=False,
            progress=progress,
        )
        if status == "done":
            from macph.experiments.plots import draw_run_curve

            draw_run_curve(out_dir, warn=lambda msg: typer.echo(msg, err=True))
            for p in render_run(out_dir, out_dir, seed=0, run_index=0):
                typer.echo(f"wrote {p}")
    except _user_errors() as exc:
        _fail(exc)
    if status == "interrupted":
        raise typer.Exit(_interrupted_status())
    _print_result(status, out_dir)


class _Interrupted(KeyboardInterrupt):
    """Ctrl-C or SIGTERM outside a training (a training handles them itself: a checkpoint first)."""

    def __init__(self, signum: int) -> None:
        super().__init__(signum)
        self.signum = signum


_signals: list[int] = []
"""The stop signals this process received outside a training."""
_said: list[bool] = []
"""Whether the command's interruption was already said in its one line."""


def _training_stopped() -> bool:
    """Whether a training in this process was stopped by a signal (it said so in its one line)."""
    state = sys.modules.get("macph.training.state")  # imported once a training ran
    return state is not None and state.last_stop_signal() is not None


def _ignore_signals() -> None:
    """The command is ending: later stop signals are ignored (in every thread) rather than break the exit."""
    for sig in (signal.SIGINT, signal.SIGTERM):
        signal.signal(sig, signal.SIG_IGN)


def _on_signal(signum: int, frame: object) -> None:
    """The first stop signal outside a training stops the command at once; later ones (and any after a
    training stopped on one) only wait for it to end."""
    _signals.append(signum)
    if len(_signals) == 1 and not _training_stopped():
        raise _Interrupted(signum)


def _interrupted_exit(exc: BaseException) -> int:
    """One line for an interrupted command (unless a training already said so), and its exit status."""
    _ignore_signals()
    state = sys.modules.get("macph.training.state")
    stopped = _training_stopped()
    if not (getattr(exc, "reported", False) or stopped or _said):
        typer.echo("interrupted", err=True)
    _said.append(True)
    signum = getattr(exc, "signum", None)
    if signum is None:
        signum = (state.last_stop_signal() if stopped and state is not None else None) or (
            _signals[0] if _signals else signal.SIGINT
        )
    return 128 + int(signum)


def _stoppable(fn):  # noqa: ANN001, ANN202
    """A command whose interruption (Ctrl-C, SIGTERM) ends in one line and status 128 + the signal (typer would
    turn it into a silent 130)."""

    @functools.wraps(fn)
    def command(*args, **kwargs):  # noqa: ANN002, ANN003, ANN202
        try:
            return fn(*args, **kwargs)
        except KeyboardInterrupt as exc:
            raise typer.Exit(_interrupted_exit(exc)) from None

    return command


for _info in app.registered_commands:
    _info.callback = _stoppable(_info.callback)


def main() -> None:
    """Console entry point: usage errors (``--runs abc``, an unknown option) are one ``error:`` line too;
    Ctrl-C and SIGTERM end it with one line and status 128 + the signal."""
    try:  # typer >= 0.20 carries its own copy of click
        from typer._click.exceptions import UsageError
    except ImportError:  # pragma: no cover - older typer on the real click
        from click.exceptions import UsageError  # type: ignore[assignment]
    for sig in (signal.SIGINT, signal.SIGTERM):
        signal.signal(sig, _on_signal)
    try:
        code = app(standalone_mode=False)
    except UsageError as exc:
        hint = f" (see macph {exc.ctx.info_name} --help)" if exc.ctx is not None and exc.ctx.info_name != "root" else ""
        typer.echo(f"error: {_one_line(exc.format_message())}{hint}", err=True)
        sys.exit(2)
    except (typer.Abort, KeyboardInterrupt) as exc:
        sys.exit(_interrupted_exit(exc))
    if code == 130 and _signals and not _said:  # interrupted while the command line was read
        code = _interrupted_exit(_Interrupted(_signals[0]))
    _ignore_signals()
    sys.exit(code if isinstance(code, int) else 0)


if __name__ == "__main__":
    main()
