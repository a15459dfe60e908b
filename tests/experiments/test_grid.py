"""Batched grids: Figure 4/5 grid points trained as the runs of one job, split back into points."""

from __future__ import annotations

from pathlib import Path

import numpy as np
import pytest

from macph.experiments.compare import load_scores
from macph.experiments.protocols import GRID_POINTS_PER_JOB, PROTOCOLS, RECENT_SIZES, SIGMA0S, SIGMA_DESIRED
from macph.experiments.records import load_record, split_per_run, write_record
from macph.experiments.report import write_report
from macph.experiments.runner import scaled_overrides
from macph.training import run_training
from tests.training.conftest import TINY  # the tiny training every training test uses


def test_grid_jobs_cover_every_point_once_in_chunks() -> None:
    for name, expected in (
        ("fig4", [(t,) for t in RECENT_SIZES]),
        ("fig5", [(a, b) for a in SIGMA0S for b in SIGMA_DESIRED]),
    ):
        for scenario in ("navigation", "communication"):
            jobs = [j for j in PROTOCOLS[name].jobs if j.scenario == scenario]
            assert all(1 <= j.points <= GRID_POINTS_PER_JOB for j in jobs)
            points = [tuple(p) for j in jobs for p in zip(*j.grid.values())]
            assert points == expected
    job = PROTOCOLS["fig4"].jobs[0]
    assert job.name == "navigation-recent32+64+96"
    over = scaled_overrides(job, PROTOCOLS["fig4"], 1.0, runs=2)
    assert over["runs"] == 6 and over["learner.replay.recent"] == [32, 32, 64, 64, 96, 96]


def test_split_per_run_gives_one_record_per_point(tmp_path: Path) -> None:
    returns = np.arange(12, dtype=np.float32).reshape(4, 3)
    cfg = {
        "preset": "macph",
        "scenario": "navigation",
        "runs": 4,
        "episodes": 3,
        "learner": {"apsn": {"sigma0": [0.1, 0.1, 0.1, 0.1], "sigma_des": [0.05, 0.05, 0.2, 0.2]}},
    }
    write_record(tmp_path / "r", cfg, returns)
    rec = load_record(tmp_path / "r")
    parts = split_per_run(rec)
    assert [p.get("learner.apsn.sigma_des") for p in parts] == [0.05, 0.2]
    assert [p.get("learner.apsn.sigma0") for p in parts] == [0.1, 0.1]
    assert [p.runs for p in parts] == [2, 2] and [p.config["run_indices"] for p in parts] == [[0, 1], [2, 3]]
    np.testing.assert_array_equal(parts[1].returns, returns[2:])
    plain = {**cfg, "learner": {"apsn": {"sigma0": 0.1}}}
    write_record(tmp_path / "s", plain, returns)
    assert split_per_run(load_record(tmp_path / "s"))[0].runs == 4


def test_a_batched_grid_trains_and_reports_each_point(tmp_path: Path) -> None:
    over = {
        **TINY,
        "runs": 4,
        "episodes": 20,
        "learner.replay.recent": [4, 4, 12, 12],
        "learner.apsn.sigma_des": [0.05, 0.05, 0.2, 0.2],
    }
    status, run_dir = run_training("macph", "navigation", overrides=over, out=tmp_path / "grid", progress=False)
    assert status == "done"
    rec = load_record(run_dir)
    assert rec.get("learner.replay.recent") == [4, 4, 12, 12]
    parts = split_per_run(rec)
    assert [(p.get("learner.replay.recent"), p.get("learner.apsn.sigma_des")) for p in parts] == [(4, 0.05), (12, 0.2)]
    files = write_report([run_dir], tmp_path / "report", window=2, title="grid")
    rows = [line for line in files[0].read_text().splitlines() if line.startswith("| MACPH (")]
    assert len(rows) == 2  # one table row per grid point, each over its own 2 runs
    assert "|T\\|=4, σ0=0.2, σdes=0.05" in rows[0] and "|T\\|=12, σ0=0.2, σdes=0.2" in rows[1]
    assert all(row.rstrip(" |").endswith("| 2") for row in rows)
    with pytest.raises(ValueError, match="2 configurations as one batched job"):
        load_scores(run_dir)
