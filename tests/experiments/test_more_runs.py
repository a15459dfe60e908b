"""More runs of a protocol under another base seed: ``reproduce --seed``, ``merge_runs``, ``claims --more-runs``."""

from __future__ import annotations

from pathlib import Path

import numpy as np
import pytest
from typer.testing import CliRunner

from macph.cli import app
from macph.experiments.protocols import PROTOCOLS
from macph.experiments.records import load_record, merge_runs, write_record
from macph.experiments.reproduction import render_reproduction
from macph.experiments.runner import job_specs

EPISODES = 60_000


def _run(root: Path, job: str, levels: list[float], seed: int, **extra) -> Path:
    """A finished Table 2 navigation record whose run r returns levels[r] in every episode."""
    cfg = {
        "preset": job,
        "scenario": "navigation",
        "runs": len(levels),
        "episodes": EPISODES,
        "change_points": [],
        "eval_every": 500,
        "seed": seed,
        "learner": {"replay": {"kind": "uniform"}, "lr": 0.01},
        **extra,
    }
    ret = np.repeat(np.asarray(levels, np.float32)[:, None], EPISODES, axis=1)
    return write_record(root / "table2" / f"navigation-{job}", cfg, ret, meta={"status": "done", "base_seed": seed})


def _pooled_row(text: str) -> str:
    """The MACPH-against-MADDPG navigation row of REPRODUCTION.md's "more runs" section."""
    section = text.split("## The same claims with more runs")[1].split("\n## ")[0]
    return next(line for line in section.splitlines() if line.startswith("| MACPH above MADDPG (navigation)"))


def test_merge_runs_concatenates_runs_in_order(tmp_path: Path) -> None:
    a = load_record(_run(tmp_path / "a", "macph", [-50, -51, -49], 0))
    b = load_record(_run(tmp_path / "b", "macph", [-40, -41], 1000))
    m = merge_runs([a, b])
    assert m.runs == 5 and m.returns.shape == (5, EPISODES)
    assert m.returns[:, 0].tolist() == [-50, -51, -49, -40, -41]
    assert m.config["merged_seeds"] == [0, 1000] and m.config["merged_from"] == [str(a.path), str(b.path)]
    assert not m.returns.flags.writeable
    assert merge_runs([a]) is a


def test_merge_runs_refuses_what_would_not_be_independent_runs_of_one_config(tmp_path: Path) -> None:
    a = load_record(_run(tmp_path / "a", "macph", [-50, -51], 0))
    same_seed = load_record(_run(tmp_path / "b", "macph", [-40, -41], 0))
    with pytest.raises(ValueError, match="share a base seed"):
        merge_runs([a, same_seed])
    other_lr = load_record(
        _run(tmp_path / "c", "macph", [-40], 1000, learner={"replay": {"kind": "uniform"}, "lr": 0.1})
    )
    with pytest.raises(ValueError, match="differ in learner"):
        merge_runs([a, other_lr])
    cfg = dict(load_record(_run(tmp_path / "d", "macph", [-40], 2000)).config)
    short = load_record(write_record(tmp_path / "e", cfg, np.zeros((1, 100), np.float32)))
    with pytest.raises(ValueError, match="unfinished"):
        merge_runs([a, short])
    with pytest.raises(ValueError, match="at least one"):
        merge_runs([])


def test_reproduce_seed_reaches_every_job(tmp_path: Path) -> None:
    specs = job_specs(PROTOCOLS["table2"], tmp_path, 1.0, 5, False, seed=1000)
    assert specs and all(s.overrides["seed"] == 1000 for s in specs)
    assert all(s.overrides["seed"] == 0 for s in job_specs(PROTOCOLS["table2"], tmp_path, 1.0, 5, False))


def test_claims_pool_more_runs(tmp_path: Path) -> None:
    root, more = tmp_path / "scale1", tmp_path / "scale1-seed1000"
    offsets = [-1.0, 0.0, 1.0, 0.0, 0.0]
    _run(root, "maddpg", [-60 + o for o in offsets], 0)
    _run(root, "macph", [-50 + o for o in offsets], 0)
    _run(more, "maddpg", [-60 + o for o in offsets], 1000)
    _run(more, "macph", [-40 + o for o in offsets], 1000)
    text = render_reproduction(root, None, [more])
    row = _pooled_row(text)
    # pooled MACPH: five runs at -50 and five at -40 (offsets sum to 0) -> -45.00; MADDPG -60.00; A - B = +15.00
    assert "| 10 / 10 |" in row and "-45.00" in row and "-60.00" in row and "+15.00" in row
    assert "| holds |" in row and "0, 1000" in row
    # the paper-protocol table above keeps its 5 runs: +10.00
    main = next(line for line in text.splitlines() if line.startswith("| MACPH above MADDPG (navigation)"))
    assert "+10.00" in main
    assert "--more-runs" in text.splitlines()[2]


def test_claims_command_more_runs_errors(tmp_path: Path) -> None:
    root = tmp_path / "scale1"
    _run(root, "maddpg", [-60.0], 0)
    out = str(tmp_path / "R.md")
    res = CliRunner().invoke(app, ["claims", str(root), "--more-runs", str(root), "--out", out])
    assert res.exit_code == 2 and "counted twice" in res.output
    res = CliRunner().invoke(app, ["claims", str(root), "--more-runs", str(tmp_path / "nope"), "--out", out])
    assert res.exit_code == 2 and "not a folder" in res.output
    res = CliRunner().invoke(app, ["reproduce", "table2", "--seed", "-1", "--out", str(tmp_path / "x")])
    assert res.exit_code == 2 and "--seed" in res.output


def test_compare_command_pools_also_runs(tmp_path: Path) -> None:
    offsets = [-1.0, 0.0, 1.0, 0.0, 0.0]
    a = _run(tmp_path / "s0", "macph", [-50 + o for o in offsets], 0)
    b = _run(tmp_path / "s0", "maddpg", [-60 + o for o in offsets], 0)
    a2 = _run(tmp_path / "s1", "macph", [-40 + o for o in offsets], 1000)
    res = CliRunner().invoke(app, ["compare", str(a), str(b), "--also-a", str(a2)])
    assert res.exit_code == 0, res.output
    # A pooled: ten runs averaging -45; B: -60
    assert "(10 runs)" in res.output and "| -45.00 [" in res.output and "| 15.00 [" in res.output
    # the same directory twice is the same runs twice: refused
    res = CliRunner().invoke(app, ["compare", str(a), str(b), "--also-a", str(a)])
    assert res.exit_code == 2 and "share a base seed" in res.output


def test_claims_pool_only_folders_holding_both_sides(tmp_path: Path) -> None:
    root, s1, s2 = tmp_path / "scale1", tmp_path / "seed1000", tmp_path / "seed2000"
    offsets = [-1.0, 0.0, 1.0, 0.0, 0.0]
    _run(root, "maddpg", [-60 + o for o in offsets], 0)
    _run(root, "macph", [-50 + o for o in offsets], 0)
    _run(s1, "maddpg", [-60 + o for o in offsets], 1000)
    _run(s1, "macph", [-40 + o for o in offsets], 1000)
    _run(s2, "maddpg", [-90 + o for o in offsets], 2000)  # its MACPH has not run: seed 2000 joins neither side
    text = render_reproduction(root, None, [s1, s2])
    row = _pooled_row(text)
    # as without seed 2000: MACPH -45.00, MADDPG -60.00 over 10 runs each (MADDPG would be -70.00 over 15)
    assert "| 10 / 10 |" in row and "-45.00" in row and "-60.00" in row and "+15.00" in row
    assert "0, 1000 |" in row and "2000" not in row
    _run(s2, "macph", [-30 + o for o in offsets], 2000)
    text = render_reproduction(root, None, [s1, s2])
    row = _pooled_row(text)
    # all three batches: MACPH (-50 - 40 - 30) / 3 = -40.00, MADDPG (-60 - 60 - 90) / 3 = -70.00, +30.00
    assert "| 15 / 15 |" in row and "-40.00" in row and "-70.00" in row and "+30.00" in row
    assert "0, 1000, 2000 |" in row
