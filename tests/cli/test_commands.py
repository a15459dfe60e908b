"""The commands a researcher touches, end to end on a tiny configuration."""

import pytest
from typer.testing import CliRunner

from macph.cli import app

from ._tiny import TINY

runner = CliRunner()


@pytest.fixture(scope="module")
def run_dir(tmp_path_factory):
    out = tmp_path_factory.mktemp("cli") / "run"
    res = runner.invoke(
        app,
        [
            "train",
            "--preset",
            "macph",
            "--scenario",
            "communication-ns",
            "--runs",
            "2",
            "--episodes",
            "30",
            "--set=change_points=[10,20]",
            "--out",
            str(out),
            *TINY,
        ],
    )
    assert res.exit_code == 0, res.output
    assert "communication-ns" in res.output and "stage 3" in res.output  # the summary is printed
    assert (out / "curve.png").exists()
    return out


def test_eval_prints_greedy_returns_per_run_for_a_phase(run_dir):
    res = runner.invoke(app, ["eval", str(run_dir), "--episodes", "3", "--phase", "1"])
    assert res.exit_code == 0, res.output
    assert "phase 1" in res.output and "run 0" in res.output and "run 1" in res.output and "mean" in res.output


def test_eval_rejects_a_phase_the_schedule_does_not_have(run_dir):
    res = runner.invoke(app, ["eval", str(run_dir), "--phase", "7"])
    assert res.exit_code == 2 and res.output.startswith("error:") and "--phase" in res.output


def test_render_writes_one_gif_per_phase(run_dir, tmp_path):
    res = runner.invoke(app, ["render", str(run_dir), "--out", str(tmp_path)])
    assert res.exit_code == 0, res.output
    gifs = sorted(p.name for p in tmp_path.glob("*.gif"))
    assert gifs == ["episode-phase0.gif", "episode-phase1.gif", "episode-phase2.gif"]
    assert all((tmp_path / g).read_bytes()[:6] in (b"GIF89a", b"GIF87a") for g in gifs)


def test_report_writes_table_and_figures(run_dir, tmp_path):
    res = runner.invoke(app, ["report", str(run_dir.parent), "--out", str(tmp_path / "rep")])
    assert res.exit_code == 0, res.output
    text = (tmp_path / "rep" / "report.md").read_text()
    assert "MACPH" in text and "Perf. Change Rate" in text and "-15.55" in text  # the paper's MACPH stage 1
    assert list((tmp_path / "rep").glob("*.png"))


def test_report_on_a_folder_without_runs(tmp_path):
    res = runner.invoke(app, ["report", str(tmp_path)])
    assert res.exit_code == 2 and "no run directories" in res.output


def test_eval_of_a_directory_without_run(tmp_path):
    res = runner.invoke(app, ["eval", str(tmp_path)])
    assert res.exit_code == 2 and "holds no run" in res.output


def test_train_refuses_a_directory_with_a_different_run_and_keeps_it(run_dir):
    before = {p.name: p.read_bytes() for p in run_dir.iterdir() if p.is_file()}
    res = runner.invoke(app, ["train", "--preset", "maddpg", "--out", str(run_dir), "--episodes", "5", *TINY])
    assert res.exit_code == 2 and "different run" in res.output and "--overwrite" in res.output
    assert before == {p.name: p.read_bytes() for p in run_dir.iterdir() if p.is_file()}


def test_resume_from_a_corrupted_checkpoint_uses_the_previous_one(tmp_path):
    out = tmp_path / "run"
    args = ["train", "--preset", "maddpg", "--runs", "1", "--episodes", "30", "--out", str(out), *TINY]
    assert runner.invoke(app, args).exit_code == 0
    ck = out / "checkpoint.pt"
    ck.write_bytes(ck.read_bytes()[:100])  # truncated
    res = runner.invoke(app, ["train", "--resume", str(out), "--episodes", "40", "--no-progress"])
    assert res.exit_code == 0, res.output
    assert "previous" in res.output  # told that the latest checkpoint was unusable
    from macph.experiments.records import load_record

    assert load_record(out).returns.shape == (1, 40)
    (out / "checkpoint.pt").write_bytes(b"junk")
    (out / "checkpoint.pt.prev").write_bytes(b"junk")
    res = runner.invoke(app, ["train", "--resume", str(out), "--episodes", "50", "--no-progress"])
    assert res.exit_code == 2, res.output
    assert res.output.startswith("error:") and "unusable" in res.output and len(res.output.strip().splitlines()) == 1
