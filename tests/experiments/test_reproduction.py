"""REPRODUCTION.md from a hand-made results tree: verdicts, missing runs, the kept hand-written part."""

from __future__ import annotations

from pathlib import Path

import numpy as np
from typer.testing import CliRunner

from macph.cli import app
from macph.experiments.records import load_record, write_record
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


def _ns_run(root: Path, job: str, stages: list[np.ndarray]) -> None:
    """A finished navigation-ns run: each stage's run-average given, runs offset by -2..2 (mean 0)."""
    avg = np.concatenate(stages)
    ret = avg[None, :] + np.array([-2.0, -1.0, 0.0, 1.0, 2.0])[:, None]
    cfg = {
        "preset": job,
        "scenario": "navigation-ns",
        "runs": 5,
        "episodes": 80_000,
        "change_points": [40_000, 60_000],
        "eval_every": 500,
        "fine_every": 100,
        "learner": _learner_of(job),
    }
    write_record(root / "table4" / f"navigation-ns-{job}", cfg, ret)


def _learner_of(job: str) -> dict:
    from macph.configs import to_dict
    from macph.learner import make_preset

    return to_dict(make_preset(job))


def test_nonstationary_rate_and_stabilisation_claims_hand_computed(tmp_path: Path) -> None:
    from macph.experiments.records import load_finished as _load
    from macph.experiments.reproduction import CLAIMS, _assess, _run_dir

    root = tmp_path / "scale1"
    flat = np.full
    # MACPH: -50, -60, -52 (rate (-52 + 50)/50 = -4 %), flat in every stage: stage 2 stable at once (40,100)
    _ns_run(root, "macph", [flat(40_000, -50.0), flat(20_000, -60.0), flat(20_000, -52.0)])
    # MADDPG: -60, a ramp -80 -> -60 in stage 2 (mean -70; first 100-episode block at the mean ends at
    # 40,000 + 101 * 100 = 50,100), -51 (rate +15 %)
    ramp = -80.0 + 20.0 * np.arange(20_000) / 20_000
    _ns_run(root, "maddpg", [flat(40_000, -60.0), ramp, flat(20_000, -51.0)])
    by_kind = {c.kind: c for c in CLAIMS if c.scenario == "navigation-ns" and c.b == "maddpg"}
    ra, rb = _load(_run_dir(root, "navigation-ns", "macph")), _load(_run_dir(root, "navigation-ns", "maddpg"))
    [(_, a, b, diff, v)] = _assess(by_kind["rate"], ra, rb)
    assert (a, b) == ("-4.00%", "+15.00%") and diff.startswith("|B| − |A| +11.00 pp") and v == "holds"
    stage2, stage3 = _assess(by_kind["converged"], ra, rb)
    assert stage2[1:3] == ("40,100", "50,100") and stage2[3].startswith("+10,000") and stage2[4] == "holds"
    assert stage3[1:3] == ("60,100", "60,100") and stage3[4].startswith("inconclusive")
    sigma = _assess(by_kind["std"], ra, rb)
    assert [row[0] for row in sigma] == ["stage 1", "stage 2", "stage 3"]
    assert sigma[0][1:3] == ("0.00", "0.00") and sigma[1][4] == "holds"  # the ramp's σ̄ is > 0


def test_precision_rows(tmp_path: Path) -> None:
    root = tmp_path / "scale1"
    _run(root, "maddpg", -60.0, 1.0, 0)
    _run(root, "macph", -60.0, 1.0, 1)
    for job, level in (("maddpg", -60.0), ("macph", -50.0)):  # bf16 MACPH 10 points off: not equivalent
        src = root / "table2" / f"navigation-{job}"
        rec = load_record(src)
        cfg = dict(rec.config)
        cfg["learner"] = {**cfg["learner"], "precision": "bf16"}
        write_record(root / "precision-navigation" / f"navigation-{job}-bf16", cfg, rec.returns - (-60.0) + level)
    text = write_reproduction(tmp_path / "R.md", root).read_text()
    precision, compiled = text.split("## The compiled update against eager")
    rows = {
        line.split(" | ")[0]: line for line in precision.splitlines() if line.startswith(("| MADDPG |", "| MACPH |"))
    }
    assert compiled.count("| not run yet |") == 2  # no compiled runs: both rows say so, with their command
    assert "macph reproduce compile-navigation --only navigation-macph-compiled" in compiled
    # an unpaired bootstrap: equal runs still give a CI of about ±1.5 (the spread of 5 runs), inside ±2
    assert "| yes |" in rows["| MADDPG"] and "| +0.00 [" in rows["| MADDPG"]
    assert "| not shown |" in rows["| MACPH"] and "+10.00" in rows["| MACPH"]
