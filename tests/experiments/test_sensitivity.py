"""Figures 4-5 as claims, from hand-made batched records with known per-point levels."""

from __future__ import annotations

from pathlib import Path

import numpy as np
import pytest

from macph.experiments.protocols import PROTOCOLS
from macph.experiments.records import write_record
from macph.experiments.reproduction import write_reproduction
from macph.experiments.sensitivity import assess_point, assess_range, load_grid

EPISODES, EVERY = 100, 10  # 10 evaluation points: the whole run is the M = 10 window
OFFSETS = np.array([-2.0, -1.0, 0.0, 1.0, 2.0])  # per-run offsets, mean 0: each point's mean is its level


def _write_job(root: Path, target: str, job, levels: dict[tuple, float]) -> None:  # noqa: ANN001
    """A finished batched job: every run flat at its point's level plus its offset."""
    runs_per_point = len(OFFSETS)
    points = list(zip(*job.grid.values()))
    rows, per_run = [], {k: [] for k in job.grid}
    for p in points:
        for off in OFFSETS:
            rows.append(np.full(EPISODES, levels[tuple(float(v) for v in p)] + off))
            for k, v in zip(job.grid, p):
                per_run[k].append(v)
    learner = {"replay": {"kind": "composite", "recent": 128}, "apsn": {"sigma0": 0.2, "sigma_des": 0.1}}
    for key, values in per_run.items():
        _, group, field = key.split(".")
        learner[group][field] = values
    cfg = {
        "preset": "macph",
        "scenario": job.scenario,
        "runs": len(rows),
        "episodes": EPISODES,
        "change_points": [],
        "eval_every": EVERY,
        "experiment": target,
        "learner": {**learner, "exploration": "param_noise"},
    }
    assert cfg["runs"] == runs_per_point * len(points)
    write_record(root / target / job.name, cfg, np.stack(rows))


def _fig4(root: Path, scenario: str, levels: dict[int, float], skip: int | None = None) -> None:
    jobs = [j for j in PROTOCOLS["fig4"].jobs if j.scenario == scenario]
    for i, job in enumerate(jobs):
        if i != skip:
            _write_job(root, "fig4", job, {(float(t),): v for t, v in levels.items()})


def _fig5(root: Path, scenario: str, levels) -> None:  # noqa: ANN001
    for job in (j for j in PROTOCOLS["fig5"].jobs if j.scenario == scenario):
        _write_job(root, "fig5", job, levels)


def _cells(best: float, spread: float) -> dict[tuple, float]:
    """σ_0 × σ_des levels: the paper's cell (0.2, 0.1) at ``best``, the others below it by up to ``spread``."""
    cells = {}
    for i, s0 in enumerate((0.1, 0.2, 0.3)):
        for j, sd in enumerate((0.05, 0.1, 0.2)):
            cells[s0, sd] = best if (s0, sd) == (0.2, 0.1) else best - spread * (1 + i + j) / 5
    return cells


def test_fig4_claim_hand_computed(tmp_path: Path) -> None:
    levels = {t: -60.0 + (10.0 if t == 128 else 0.0) - abs(t - 128) / 32 for t in (32, 64, 96, 128, 160, 192, 224, 256)}
    _fig4(tmp_path, "navigation", levels)
    grid = load_grid(tmp_path, "fig4", "navigation")
    assert not grid.missing and [p.value for p in grid.points] == [(float(t),) for t in levels]
    claim = assess_point(grid)
    assert claim is not None
    # 128 at -50; the best other sizes are 96 and 160 at -61: a difference of 11, far above the +-2 spread
    assert claim.paper_point.mean == pytest.approx(-50.0)
    assert claim.best_other.mean == pytest.approx(-61.0) and claim.best_other.value in ((96.0,), (160.0,))
    assert claim.against_other.difference.value == pytest.approx(11.0)
    assert claim.against_other.verdict == "holds" and claim.best_vs_second.verdict == "holds"


def test_fig4_claim_does_not_hold_when_another_size_wins(tmp_path: Path) -> None:
    levels = {t: -60.0 + (8.0 if t == 32 else 0.0) for t in (32, 64, 96, 128, 160, 192, 224, 256)}
    _fig4(tmp_path, "communication", levels)
    claim = assess_point(load_grid(tmp_path, "fig4", "communication"))
    assert claim is not None and claim.best.value == (32.0,)
    assert claim.against_other.difference.value == pytest.approx(-8.0)
    assert claim.against_other.verdict == "does not hold"


def test_a_missing_job_leaves_the_claim_open(tmp_path: Path) -> None:
    _fig4(tmp_path, "navigation", dict.fromkeys((32, 64, 96, 128, 160, 192, 224, 256), -60.0), skip=2)
    grid = load_grid(tmp_path, "fig4", "navigation")
    assert grid.missing == ("navigation-recent224+256",) and len(grid.points) == 6
    assert assess_point(grid) is None


def test_fig5_range_claim_hand_computed(tmp_path: Path) -> None:
    _fig5(tmp_path, "navigation", _cells(-56.0, 25.0))
    _fig5(tmp_path, "communication", _cells(-20.0, 2.5))
    nav, com = load_grid(tmp_path, "fig5", "navigation"), load_grid(tmp_path, "fig5", "communication")
    assert len(nav.points) == 9 and nav.point((0.3, 0.05)).mean == pytest.approx(-56.0 - 25.0 * 3 / 5)
    rc = assess_range(nav, com)
    assert rc is not None
    # ranges: the best cell minus the worst, (1 + 2 + 2)/5 of the spread below it
    assert rc.range_a.value == pytest.approx(25.0) and rc.range_b.value == pytest.approx(2.5)
    assert rc.difference.value == pytest.approx(22.5) and rc.verdict == "holds"
    # the offsets' standard error: std(-2..2, ddof=1)/sqrt(5)
    assert rc.stderr_a == pytest.approx(np.std(OFFSETS, ddof=1) / np.sqrt(5))
    assert assess_point(nav).against_other.verdict == "holds"
    assert assess_range(nav, load_grid(tmp_path / "none", "fig5", "communication")) is None


def test_reproduction_has_the_figure_rows(tmp_path: Path) -> None:
    root = tmp_path / "scale1"
    _fig4(root, "navigation", {t: -60.0 + (5.0 if t == 128 else 0.0) for t in (32, 64, 96, 128, 160, 192, 224, 256)})
    text = write_reproduction(tmp_path / "R.md", root).read_text()
    row = next(
        line
        for line in text.splitlines()
        if line.startswith("| Figure 4: \\|T\\|=128 gives the highest reward (navigation)")
    )
    assert "| holds |" in row and "+5.00" in row
    missing = next(
        line
        for line in text.splitlines()
        if line.startswith("| Figure 4: \\|T\\|=128 gives the highest reward (communication)")
    )
    assert "not run yet (3 jobs)" in missing and "macph reproduce fig4 --only communication-recent32+64+96" in missing
    assert "| Figure 4 | navigation | \\|T\\|=128 | 5 | -55.00" in text
