"""The ``macph`` command: train, eval, render, report, reproduce, demo.

Every user error (unknown preset, scenario or key, bad value, unusable run directory, damaged
checkpoint) is one line on stderr starting with ``error:`` and exit status 2; nothing already
written is touched.
"""

from __future__ import annotations

import sys
from pathlib import Path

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


def _fail(msg: str) -> None:
    typer.echo(f"error: {_one_line(msg)}", err=True)
    raise typer.Exit(2)


def _one_line(msg: object) -> str:
    """An exception's message on one line (OSError: its reason and file)."""
    if isinstance(msg, OSError) and msg.strerror:
        return f"{msg.strerror}: {msg.filename}" if msg.filename else msg.strerror
    return " ".join(str(msg).split())


def _user_errors() -> tuple[type[BaseException], ...]:
    from macph.rundir import RunDirError
    from macph.training.checkpoint import CheckpointError

    return (*USER_ERRORS, CheckpointError, RunDirError, OSError)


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
    out: Path | None = typer.Option(None, help="Run directory [default: runs/<preset>-<scenario>]."),
    resume: Path | None = typer.Option(
        None, help="Continue the run in this directory from its checkpoint (--episodes may extend it)."
    ),
    overwrite: bool = typer.Option(False, help="Replace a different run already in --out."),
    progress: bool = typer.Option(True, help="Show a progress bar."),
) -> None:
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
    if status == "done":
        from macph.experiments.plots import draw_run_curve

        draw_run_curve(out_dir, warn=lambda msg: typer.echo(msg, err=True))
    _print_result(status, out_dir)
    if status == "interrupted":
        raise typer.Exit(130)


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
    out: Path | None = typer.Option(None, help="Output folder [default: the run directory]."),
    seed: int = typer.Option(0, help="Seed of the rendered episode."),
    run_index: int = typer.Option(0, "--run-index", help="Which run of the batch to show."),
) -> None:
    try:
        from macph.training import render_run

        paths = render_run(run, out or run, seed=seed, run_index=run_index)
    except _user_errors() as exc:
        _fail(exc)
    for p in paths:
        typer.echo(str(p))


@app.command(help="Run directories -> the paper's tables (Markdown, beside the paper's numbers) and figures.")
def report(
    runs: list[Path] = typer.Argument(..., help="Run directories (or folders that contain run directories)."),
    out: Path = typer.Option(Path("report"), help="Output folder."),
) -> None:
    try:
        from macph.experiments.report import write_report
        from macph.experiments.runner import find_run_dirs

        dirs = find_run_dirs(runs)
        if not dirs:
            raise ValueError(f"no run directories found under {', '.join(map(str, runs))}")
        files = write_report(dirs, out)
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
        from macph.experiments.compare import compare_scores, format_comparison, load_pooled_scores

        if reps < 100:
            raise ValueError(f"--reps must be >= 100, got {reps}")
        rec_a, a = load_pooled_scores([run_a, *also_a], window)
        rec_b, b = load_pooled_scores([run_b, *also_b], window)
        if rec_a.scenario != rec_b.scenario:
            raise ValueError(f"{run_a} is {rec_a.scenario} and {run_b} is {rec_b.scenario}: not comparable")
        name_a = " + ".join(str(p) for p in (run_a, *also_a)) + (f" ({rec_a.runs} runs)" if also_a else "")
        name_b = " + ".join(str(p) for p in (run_b, *also_b)) + (f" ({rec_b.runs} runs)" if also_b else "")
        text = format_comparison(name_a, name_b, compare_scores(a, b, reps))
    except _user_errors() as exc:
        _fail(exc)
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
    out: Path = typer.Option(
        Path("REPRODUCTION.md"), help="File to (re)write; its text above the generated marker is kept."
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
        v1 = first_readings if first_readings is not None and first_readings.is_dir() else None
        path = write_reproduction(out, results, v1, more_runs)
    except _user_errors() as exc:
        _fail(exc)
    typer.echo(str(path))


@app.command(
    help="ADAPTATION.md: the adaptation study on the change suite, every method's metrics with 95% CIs, verdicts "
    "against MADDPG and the command behind each row."
)
def adaptation(
    results: Path = typer.Argument(
        Path("results/scale1"), help="Folder holding the suite-navigation/ and suite-communication/ protocol runs."
    ),
    out: Path = typer.Option(
        Path("ADAPTATION.md"), help="File to (re)write; its text above the generated marker is kept."
    ),
) -> None:
    try:
        from macph.experiments.adaptation_claims import write_adaptation

        if not results.is_dir():
            raise ValueError(f"{results} is not a folder of protocol runs")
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
        "precision-navigation | all",
    ),
    scale: float = typer.Option(
        1.0, help="Shrink episodes and change points by this factor for a quick look (0 < scale <= 1)."
    ),
    out: Path = typer.Option(Path("results"), help="Folder for the run directories and the report."),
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
        help="Comma-separated presets or job names to train now (e.g. macph,maddpg); the rest wait for a later call.",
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
    try:
        from macph.experiments.runner import reproduce as run_reproduce

        wanted = [w.strip() for w in only.split(",") if w.strip()] or None
        if ray_address is not None and not ray:
            raise ValueError("--ray-address needs --ray")
        files = run_reproduce(
            target,
            scale=scale,
            out=out,
            runs=runs,
            jobs=jobs,
            use_ray=ray,
            progress=progress,
            only=wanted,
            ray_address=ray_address,
            save_buffers=save_buffers,
            seed=seed,
        )
    except _user_errors() as exc:
        _fail(exc)
    for f in files:
        typer.echo(str(f))


@app.command(
    help="The small default job: MACPH on non-stationary navigation, 2 runs, change points scaled down; then a plot, a summary and GIFs."
)
def demo(
    out: Path = typer.Option(Path("runs/demo"), help="Run directory."),
    episodes: int = typer.Option(6000, help="Episodes per run (change points at 1/2 and 3/4 of them)."),
    progress: bool = typer.Option(True, help="Show a progress bar."),
) -> None:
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
    _print_result(status, out_dir)


def main() -> None:
    """Console entry point: usage errors (``--runs abc``, an unknown option) are one ``error:`` line too."""
    try:  # typer >= 0.20 carries its own copy of click
        from typer._click.exceptions import UsageError
    except ImportError:  # pragma: no cover - older typer on the real click
        from click.exceptions import UsageError
    try:
        code = app(standalone_mode=False)
    except UsageError as exc:
        hint = f" (see macph {exc.ctx.info_name} --help)" if exc.ctx is not None and exc.ctx.info_name != "root" else ""
        typer.echo(f"error: {_one_line(exc.format_message())}{hint}", err=True)
        sys.exit(2)
    except (typer.Abort, KeyboardInterrupt):
        typer.echo("interrupted", err=True)
        sys.exit(130)
    sys.exit(code if isinstance(code, int) else 0)


if __name__ == "__main__":
    main()
