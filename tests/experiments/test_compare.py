"""Per-run scores of a record and ``macph compare``, on hand-made records."""

from __future__ import annotations

from pathlib import Path

import numpy as np
import pytest
from typer.testing import CliRunner

from macph.cli import app
from macph.experiments.compare import run_scores
from macph.experiments.records import write_record


def test_final_window_scores_per_run() -> None:
    """eval_every 2, M = 2: the mean of each run's last 4 episodes."""
    ret = np.array([[0, 0, 1, 1, 2, 2, 3, 3], [10, 10, 10, 10, 4, 6, 8, 8]], dtype=np.float64)
    s = run_scores(ret, eval_every=2, window=2)
    np.testing.assert_allclose(s["final"], [2.5, 6.5])


def test_stage_scores_per_run() -> None:
    """Change at 4, window 1 x 2 episodes: stage 1 = episodes 2-3, stage 2 = episodes 6-7."""
    ret = np.array([[0, 0, 1, 3, 9, 9, 5, 7]], dtype=np.float64)
    s = run_scores(ret, eval_every=2, window=1, change_points=[4])
    assert list(s) == ["stage 1", "stage 2"]
    np.testing.assert_allclose([s["stage 1"][0], s["stage 2"][0]], [2.0, 6.0])
    with pytest.raises(ValueError, match="shorter than its window"):
        run_scores(ret, eval_every=2, window=3, change_points=[4])


def _record(path: Path, offset: float, scenario: str = "navigation") -> Path:
    rng = np.random.default_rng(int(offset) + 100)
    ret = rng.normal(offset, 1.0, size=(5, 400))
    cfg = {"preset": "maddpg", "scenario": scenario, "runs": 5, "episodes": 400, "change_points": [], "eval_every": 10}
    write_record(path, cfg, ret)
    return path


def test_compare_command_prints_difference_ci_p_and_verdict(tmp_path: Path) -> None:
    a, b = _record(tmp_path / "a", -50.0), _record(tmp_path / "b", -60.0)
    res = CliRunner().invoke(app, ["compare", str(a), str(b), "--reps", "500"])
    assert res.exit_code == 0, res.output
    row = next(line for line in res.output.splitlines() if line.startswith("| final"))
    assert "holds" in row and "10." in row
    res = CliRunner().invoke(app, ["compare", str(b), str(a), "--reps", "500"])
    assert "does not hold" in res.output


def test_compare_refuses_other_scenarios_and_missing_dirs(tmp_path: Path) -> None:
    a, c = _record(tmp_path / "a", -50.0), _record(tmp_path / "c", -20.0, "communication")
    res = CliRunner().invoke(app, ["compare", str(a), str(c)])
    assert res.exit_code == 2 and res.output.startswith("error:") and "not comparable" in res.output
    res = CliRunner().invoke(app, ["compare", str(a), str(tmp_path / "nope")])
    assert res.exit_code == 2 and res.output.startswith("error:")
