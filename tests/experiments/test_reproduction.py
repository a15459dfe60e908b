"""REPRODUCTION.md from a hand-made results tree: verdicts, missing runs, the kept hand-written part."""

from __future__ import annotations

from pathlib import Path

import numpy as np
from typer.testing import CliRunner

from macph.cli import app
from macph.experiments.records import write_record
from macph.experiments.reproduction import MARKER, write_reproduction


def _run(root: Path, job: str, level: float, noise: float, seed: int) -> None:
    rng = np.random.default_rng(seed)
    ret = level + noise * rng.standard_normal((5, 60_000))
    ret += rng.normal(0, 1.0, (5, 1))  # run-to-run spread
    cfg = {
        "preset": job,
        "scenario": "navigation",
        "runs": 5,
        "episodes": 60_000,
        "change_points": [],
        "eval_every": 500,
        "learner": {"replay": {"kind": "uniform"}, "exploration": "gumbel"},
    }
    write_record(root / "table2" / f"navigation-{job}", cfg, ret)


def test_claims_from_runs(tmp_path: Path) -> None:
    root = tmp_path / "scale1"
    _run(root, "maddpg", -60.0, 30.0, 0)  # noisy episodes: a larger stability std of the curve
    _run(root, "macph", -50.0, 1.0, 1)
    out = write_reproduction(tmp_path / "REPRODUCTION.md", root)
    text = out.read_text()
    row = next(line for line in text.splitlines() if line.startswith("| MACPH above MADDPG (navigation)"))
    assert "| holds |" in row and "+10." in row and "macph compare" in row
    steady = next(line for line in text.splitlines() if line.startswith("| MACPH the steadiest"))
    assert "| holds |" in steady
    mac = next(line for line in text.splitlines() if line.startswith("| MAC above MADDPG (navigation)"))
    assert "not run yet" in mac and "--only mac " in mac
    # the hand-written part above the marker survives a regeneration
    out.write_text("# Findings\n\nMACPH wins.\n\n" + text)
    write_reproduction(out, root)
    again = out.read_text()
    assert again.startswith("# Findings\n\nMACPH wins.") and again.count(MARKER) == 1


def test_claims_command(tmp_path: Path) -> None:
    root = tmp_path / "scale1"
    _run(root, "maddpg", -60.0, 5.0, 0)
    res = CliRunner().invoke(app, ["claims", str(root), "--out", str(tmp_path / "R.md")])
    assert res.exit_code == 0, res.output
    res = CliRunner().invoke(app, ["claims", str(tmp_path / "missing")])
    assert res.exit_code == 2 and res.output.startswith("error:")
