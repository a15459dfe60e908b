"""Run records, the paper's numbers, and the Markdown report on synthetic records."""

from __future__ import annotations

from dataclasses import dataclass
from pathlib import Path
from typing import Any

import numpy as np
import pytest

from macph.experiments import paper
from macph.experiments.records import default_fine_every, find_records, load_record, write_record
from macph.experiments.report import (
    figure4_data,
    figure5_data,
    group_records,
    nonstationary_rows,
    standard_rows,
    write_report,
)

PNG_MAGIC = b"\x89PNG\r\n\x1a\n"


def _learner(recent: int = 128, sigma0: float = 0.2, sigma_des: float = 0.1) -> dict[str, Any]:
    return {
        "replay": {"kind": "composite", "recent": recent, "recent_weight": "joint"},
        "exploration": "param_noise",
        "apsn": {"sigma0": sigma0, "sigma_des": sigma_des, "sample": True},
    }


def _preset_learner(preset: str) -> dict[str, Any]:
    """The learner record a run of ``preset`` writes (its switches; MACPH with the fixtures' sweep values)."""
    if preset == "macph":
        return _learner()
    from macph.configs import to_dict
    from macph.learner import PRESETS, make_preset

    return to_dict(make_preset(preset)) if preset in PRESETS else {}


def _config(preset: str, scenario: str, runs: int, episodes: int, **extra: Any) -> dict[str, Any]:
    cfg: dict[str, Any] = {
        "preset": preset,
        "scenario": scenario,
        "runs": runs,
        "episodes": episodes,
        "change_points": [],
        "eval_every": 10,
        "fine_every": 2,
        "window": 5,
        "seeds": list(range(runs)),
        "learner": _preset_learner(preset),
    }
    cfg.update(extra)
    return cfg


def _two_runs(avg: np.ndarray) -> np.ndarray:
    # +-1 around the run average: cancels in every run-averaged metric.
    return np.stack([avg + 1.0, avg - 1.0]).astype(np.float32)


def _blocks(values: list[float], every: int) -> np.ndarray:
    return np.repeat(np.asarray(values, dtype=np.float64), every)


# ----------------------------------------------------------------------------- records


def test_record_round_trip(tmp_path: Path) -> None:
    ret = np.arange(6, dtype=np.float64).reshape(2, 3)
    cfg = _config("macph", "navigation", 2, 10, seeds=(np.int64(3), 4))
    write_record(tmp_path / "r", cfg, ret, meta={"torch": "2.13.0"})
    rec = load_record(tmp_path / "r")
    assert rec.returns.dtype == np.float32 and rec.returns.shape == (2, 3)
    np.testing.assert_array_equal(rec.returns, ret)
    assert (rec.preset, rec.scenario, rec.runs, rec.episodes) == ("macph", "navigation", 2, 10)
    assert rec.seeds == (3, 4) and rec.change_points == () and rec.eval_every == 10
    assert rec.episodes_done == 3 and not rec.complete
    assert rec.get("learner.replay.recent") == 128 and rec.get("learner.nope.x", 7) == 7
    assert rec.meta["torch"] == "2.13.0"
    assert not rec.returns.flags.writeable
    # atomic writes leave no temp files behind
    assert sorted(p.name for p in (tmp_path / "r").iterdir()) == ["config.yaml", "meta.json", "returns.npy"]
    assert find_records(tmp_path) == [tmp_path / "r"]


def test_write_record_accepts_dataclass_config_values(tmp_path: Path) -> None:
    @dataclass(frozen=True)
    class Replay:
        kind: str = "composite"
        recent: int = 64

    cfg = _config("macph", "navigation", 1, 4, learner={"replay": Replay()})
    rec = load_record(write_record(tmp_path, cfg, np.zeros((1, 4))))
    assert rec.get("learner.replay.recent") == 64


def test_record_defaults(tmp_path: Path) -> None:
    write_record(tmp_path, {"preset": "maddpg", "scenario": "navigation", "runs": 1, "episodes": 5}, np.zeros((1, 5)))
    rec = load_record(tmp_path)
    assert rec.eval_every == 500 and rec.fine_every == 100 and rec.window is None and rec.complete
    assert rec.seeds == ()


@pytest.mark.parametrize(("every", "fine"), [(500, 100), (50, 10), (16, 2), (5, 1), (3, 1), (1, 1)])
def test_default_fine_every(every: int, fine: int) -> None:
    assert default_fine_every(every) == fine


def test_training_loop_layout(tmp_path: Path) -> None:
    # What macph.training writes: change_points null for standard scenarios, seeds only in meta.json.
    cfg = {
        "preset": "maddpg",
        "scenario": "navigation",
        "runs": 2,
        "episodes": 10,
        "seed": 0,
        "change_points": None,
        "eval_every": 5,
    }
    write_record(tmp_path, cfg, np.zeros((2, 10)), meta={"status": "done", "seeds": [11, 12]})
    rec = load_record(tmp_path)
    assert rec.change_points == () and rec.seeds == (11, 12) and rec.fine_every == 1


def test_load_record_errors(tmp_path: Path) -> None:
    with pytest.raises(ValueError, match="not a directory"):
        load_record(tmp_path / "missing")
    (tmp_path / "empty").mkdir()
    with pytest.raises(ValueError, match=r"empty.*holds no run record"):
        load_record(tmp_path / "empty")
    d = tmp_path / "bad"
    write_record(d, _config("macph", "navigation", 2, 10), np.zeros((2, 4)))
    (d / "returns.npy").write_bytes(b"\x93NUMPY garbage")
    with pytest.raises(ValueError, match=r"returns\.npy.*corrupt"):
        load_record(d)
    np.save(d / "returns.npy", np.zeros((3, 4)))  # 3 rows, config says 2
    with pytest.raises(ValueError, match="3 rows"):
        load_record(d)
    (d / "returns.npy").unlink()
    with pytest.raises(ValueError, match="no returns"):
        load_record(d)
    (d / "config.yaml").write_text("preset: [unclosed\n")
    with pytest.raises(ValueError, match="corrupt YAML"):
        load_record(d)


def test_write_record_validates(tmp_path: Path) -> None:
    with pytest.raises(ValueError, match="runs"):
        write_record(tmp_path, {"preset": "x", "scenario": "y", "episodes": 3}, np.zeros((1, 3)))
    with pytest.raises(ValueError, match="episodes"):
        write_record(tmp_path, _config("x", "y", 1, 3), np.zeros((1, 4)))
    with pytest.raises(ValueError, match="change_points"):
        write_record(tmp_path, _config("x", "y", 1, 30, change_points=[20, 10]), np.zeros((1, 4)))


# ---------------------------------------------------------------------- paper's numbers


def test_paper_perf_change_rates_match_their_stage_means() -> None:
    # The tables' own arithmetic: rate = (stage3 - stage1)/|stage1|*100, e.g. DDPG nav 8.30/116.04 = 7.15 %.
    for table in (paper.TABLE4, paper.TABLE5):
        for row in table.rows:
            s1, s3 = row.stages[0].mean, row.stages[2].mean
            assert (s3 - s1) / abs(s1) * 100 == pytest.approx(row.perf_change_rate, abs=0.01), row.algorithm
            assert [s.change_point for s in row.stages] == [0, *table.change_points]
            assert row.stages[0].converged_episode is None


def test_paper_text_claims_match_tables() -> None:
    mad, mah, mac = (paper.TABLE2.row(a) for a in ("maddpg", "mah", "macph"))
    assert mad and mah and mac
    # Section 5.2: MAH +17.80 %, MACPH +31.40 % over MADDPG; std reduction 5.92 %
    assert (mah.mean - mad.mean) / abs(mad.mean) * 100 == pytest.approx(17.80, abs=0.01)
    assert (mac.mean - mad.mean) / abs(mad.mean) * 100 == pytest.approx(31.40, abs=0.01)
    assert (mad.std - mac.std) / mad.std * 100 == pytest.approx(5.92, abs=0.01)
    c_mad, c_mac = paper.TABLE3.row("MADDPG"), paper.TABLE3.row("MACPH")
    assert c_mad and c_mac
    assert (c_mac.mean - c_mad.mean) / abs(c_mad.mean) * 100 == pytest.approx(30.22, abs=0.01)
    assert (c_mad.std - c_mac.std) / c_mad.std * 100 == pytest.approx(37.29, abs=0.01)
    # Section 5.1.2: fluctuation ranges 26.48 and 2.91
    q = paper.FIGURE5_QUOTES
    assert q["navigation"]["best"].value - q["navigation"]["worst"].value == pytest.approx(26.48)
    assert q["communication"]["best"].value - q["communication"]["worst"].value == pytest.approx(2.91)


# ---------------------------------------------------------------------------- the report


def _write_fixture(root: Path) -> list[Path]:
    dirs = []
    # MACPH, standard navigation: 20 points of 10 episodes; last 5 points (M=5) are
    # [-46, -44, -45, -43, -47]: mean -225/5 = -45.00; deviations -1, 1, 0, 2, -2 -> sum of squares 10,
    # sample std sqrt(10/4) = 1.58; first window point >= -45 is index 16 (-44) -> episode 17*10 = 170.
    avg = _blocks([-60.0] * 15 + [-46, -44, -45, -43, -47], 10)
    dirs.append(write_record(root / "nav_macph", _config("macph", "navigation", 2, 200), _two_runs(avg)))
    # MADDPG in two records of 2 runs each (stacked to 4 runs): flat -65 -> mean -65.00, std 0.00,
    # converged at the first window point, index 15 -> episode 160.
    for part in ("a", "b"):
        dirs.append(
            write_record(
                root / f"nav_maddpg_{part}",
                _config("maddpg", "navigation", 2, 200, learner={"replay": {"recent": 0}}),
                _two_runs(np.full(200, -65.0)),
            )
        )
    # MACPH, non-stationary navigation: change points 40, 80; M=2 -> stage windows of 20 episodes.
    #   stage 1: 0-19 -80, 20-29 -52, 30-39 -48 -> window coarse [-52, -48]: mean -50, std sqrt(8) = 2.83;
    #            fine (every 2): 5 x -52 then 5 x -48 -> first >= -50 is fine point 15 -> episode 32.
    #   stage 2: 40-49 -90, 50-59 -70, 60-69 -62, 70-79 -58 -> mean -60, std 2.83, converged 72;
    #            never reaches stage 1's -50 (nor -55 = 90 %) before episode 80 -> not recovered.
    #   stage 3: 80-89 -56, 90-99 -50, 100-109 -46, 110-119 -44 -> mean -45, std sqrt(2) = 1.41,
    #            converged at fine point 55 -> 112. Perf change rate (-45 - -50)/50*100 = +10.00 %.
    #   recovery after 80: vs stage 2 (-60) at once, 2 episodes; vs stage 1 (-50) at episode 90 -> 12.
    ns = _blocks([-80, -80, -52, -48, -90, -70, -62, -58, -56, -50, -46, -44], 10)
    dirs.append(
        write_record(
            root / "nsnav_macph",
            _config("macph", "navigation-ns", 2, 120, change_points=[40, 80], window=2),
            _two_runs(ns),
        )
    )
    # Figure 4 sweep: |T| 32 / 128 / 256 with flat -60 / -45 / -50 -> normalised 0, 1, (10/15) = 0.67.
    for size, val in ((32, -60.0), (128, -45.0), (256, -50.0)):
        dirs.append(
            write_record(
                root / f"f4_{size}",
                _config("macph", "navigation", 2, 100, experiment="figure4", learner=_learner(recent=size)),
                _two_runs(np.full(100, val)),
            )
        )
    # Figure 5 sweep: two cells only; the others are n/a.
    for s0, sd, val in ((0.2, 0.1, -56.0), (0.3, 0.05, -80.0)):
        dirs.append(
            write_record(
                root / f"f5_{s0}_{sd}",
                _config("macph", "navigation", 2, 100, experiment="figure5", learner=_learner(sigma0=s0, sigma_des=sd)),
                _two_runs(np.full(100, val)),
            )
        )
    return dirs


def test_rows_hand_computed(tmp_path: Path) -> None:
    groups = group_records(load_record(d) for d in _write_fixture(tmp_path))
    rows = {r.label: r for r in standard_rows(groups, "navigation")}
    assert set(rows) == {"MACPH", "MADDPG"}  # the sweep records stay out of Table 2
    mac, mad = rows["MACPH"], rows["MADDPG"]
    assert mac.mean == pytest.approx(-45.0) and mac.std == pytest.approx(np.sqrt(2.5))
    assert mac.converged_episode == 170 and mac.paper == paper.TABLE2.row("MACPH")
    assert mad.runs == 4 and mad.mean == pytest.approx(-65.0) and mad.converged_episode == 160
    # one MADDPG configuration here, so the paper's row sits beside it whatever its |T| key says
    assert mad.paper == paper.TABLE2.row("MADDPG")

    (ns,) = nonstationary_rows(groups, "navigation-ns")
    assert [s.mean for s in ns.stages] == pytest.approx([-50.0, -60.0, -45.0])
    assert [s.converged_episode for s in ns.stages] == [32, 72, 112]
    assert ns.perf_change_rate == pytest.approx(10.0)
    rec = {(r.change_point, r.reference_stage, r.fraction): r.episodes for r in ns.recoveries}
    assert rec == {
        (40, 0, 1.0): None,
        (40, 0, 0.9): None,
        (80, 1, 1.0): 2,
        (80, 1, 0.9): 2,
        (80, 0, 1.0): 12,
        (80, 0, 0.9): 12,
    }

    f4 = figure4_data(groups)["navigation"]
    assert f4.sizes == (32, 128, 256)
    assert f4.normalised == pytest.approx((0.0, 1.0, 10 / 15))
    f5 = figure5_data(groups)["navigation"]
    assert f5.sigma0 == (0.2, 0.3) and f5.sigma_des == (0.05, 0.1)
    assert f5.grid[0, 1] == pytest.approx(-56.0) and f5.grid[1, 0] == pytest.approx(-80.0)
    assert np.isnan(f5.grid[0, 0])
    # CIs of the mean over the two runs (+-1 around the run average): [mean - 1, mean + 1]
    assert (f4.cis[1].low, f4.cis[1].high) == pytest.approx((f4.means[1] - 1, f4.means[1] + 1))
    assert (
        (0, 0) not in f5.cis and f5.cis[0, 1].low == pytest.approx(-57.0) and f5.cis[0, 1].high == pytest.approx(-55.0)
    )


def test_write_report(tmp_path: Path) -> None:
    files = write_report(_write_fixture(tmp_path / "runs"), tmp_path / "out")
    names = {f.name for f in files}
    assert files[0].name == "report.md"
    assert {
        "figure4.png",
        "figure5.png",
        "curves_navigation.png",
        "curves_navigation_zoom.png",
        "curves_navigation-ns.png",
        "curves_navigation-ns_zoom.png",
    } <= names
    for f in files[1:]:
        assert f.stat().st_size > 0 and f.read_bytes()[:8] == PNG_MAGIC
    md = files[0].read_text(encoding="utf-8")
    # Table 2, ours then the paper's
    # normalised = (mean - random) / (scripted - random) with results/references: (-45 + 148.72) / 113.81 = 0.91;
    # the CI of two runs at -44 and -46: resampled means -46, -45, -44 with p = 1/4, 1/2, 1/4;
    # no evals.csv in the fixture, so no greedy column ("-")
    assert "| MACPH | -45.00 | [-46.00, -44.00] | 0.91 | 1.58 | 170 | - | -44.43 | 2.86 | 50,000 |" in md
    assert "| MADDPG | -65.00 | [-66.00, -64.00] | 0.74 | 0.00 | 160 | - | -64.77 | 3.04 | 50,500 | 4 |" in md
    # Table 4, stage rows
    assert (
        "| MACPH | 0 | -50.00 | [-51.00, -49.00] | 0.87 | 2.83 | 32 | - | +10.00% | -47.45 | 1.04 | - | +11.78% |" in md
    )
    assert "|  | 40 | -60.00 | [-61.00, -59.00] | 0.94 | 2.83 | 72 | - |  | -53.06 | 0.69 | 56,700 |" in md
    assert "|  | 80 | -45.00 | [-46.00, -44.00] | 0.91 | 1.41 | 112 | - |  | -41.86 | 0.88 | 60,500 |" in md
    # recovery
    assert "| MACPH | 40 | stage 1 | -50.00 | not recovered | not recovered |" in md
    assert "| MACPH | 80 | stage 1 | -50.00 | 12 | 12 |" in md
    # figures' data beside the paper's quotes
    # Figure 4 row: min-max 0.67, the paper's 0.65, and by the references (-50 + 148.72) / 113.81 = 0.87
    assert "| 0.67 | 0.65 | 0.87 |" in md and md.count("Reference policies") >= 4  # tables 2, 4, figures 4, 5
    assert "best -56.40 at σ_0 0.2 / σ_des 0.1" in md
    assert "![Figure 4](figure4.png)" in md


def test_write_report_incomplete_and_short(tmp_path: Path) -> None:
    d = write_record(
        tmp_path / "r", _config("macph", "navigation-ns", 2, 120, change_points=[40, 80]), np.zeros((2, 50))
    )
    d2 = write_record(tmp_path / "s", _config("mac", "communication", 2, 1000, window=20), np.zeros((2, 60)))
    md = write_report([d, d2], tmp_path / "out")[0].read_text(encoding="utf-8")
    assert "incomplete: 50/120 episodes" in md
    assert "needs M=20 points, has 6" in md
    with pytest.raises(ValueError):
        write_report([], tmp_path / "out")


def test_write_report_target_and_window_override(tmp_path: Path) -> None:
    # A protocol run (target="fig4", window=5) whose configs carry no experiment/window keys.
    dirs = []
    for size, val in ((32, -60.0), (128, -45.0)):
        cfg = _config("macph", "communication", 2, 100, learner=_learner(recent=size))
        del cfg["window"]
        dirs.append(write_record(tmp_path / f"c{size}", cfg, _two_runs(np.full(100, val))))
    files = write_report(dirs, tmp_path / "out", window=5, title="Figure 4 only", target="fig4")
    md = files[0].read_text(encoding="utf-8")
    assert md.startswith("# Figure 4 only")
    # two runs at -44 and -46: the bootstrap CI of their mean spans both; by the communication references
    # (-45 + 72.17) / (72.17 - 12.74) = 0.46
    assert "Table 3" not in md and "| 128 | -45.00 | [-46.00, -44.00] | 1.00 | 1.00 | 0.46 |" in md
    assert "scripted (reference)" in md
    assert [f.name for f in files[1:]] == ["figure4.png"]


def test_shared_parameter_runs_are_their_own_row_without_a_paper_number(tmp_path: Path) -> None:
    own = write_record(tmp_path / "own", _config("maddpg", "navigation", 2, 100), _two_runs(np.full(100, -60.0)))
    shared_cfg = _config("maddpg", "navigation", 2, 100)
    shared_cfg["learner"] = {**shared_cfg["learner"], "share_params": True}
    shared = write_record(tmp_path / "shared", shared_cfg, _two_runs(np.full(100, -40.0)))
    groups = group_records([load_record(own), load_record(shared)])
    assert sorted((g.algorithm, g.runs) for g in groups) == [("MADDPG", 2), ("MADDPG (shared)", 2)]
    rows = {r.label: r for r in standard_rows(groups, "navigation")}
    assert rows["MADDPG"].mean == pytest.approx(-60.0) and rows["MADDPG"].paper == paper.TABLE2.row("MADDPG")
    assert rows["MADDPG (shared)"].mean == pytest.approx(-40.0) and rows["MADDPG (shared)"].paper is None


def test_runs_under_other_readings_are_their_own_rows(tmp_path) -> None:
    """A record without recent_weight predates the field: it was trained under 'one' and is labelled so."""
    from macph.experiments.records import write_record

    rng = np.random.default_rng(0)
    new = _config("macph", "navigation", 2, 40, learner=_learner())
    old = _config(
        "macph",
        "navigation",
        2,
        40,
        learner={"replay": {"kind": "composite", "recent": 128}, "exploration": "param_noise", "apsn": {"sigma0": 0.2}},
    )
    write_record(tmp_path / "new", new, rng.normal(size=(2, 40)))
    write_record(tmp_path / "old", old, rng.normal(size=(2, 40)))
    groups = group_records([load_record(tmp_path / "new"), load_record(tmp_path / "old")])
    labels = sorted(g.algorithm for g in groups)
    assert labels == ["MACPH", "MACPH [replay.recent_weight=one, apsn.sample=False]"]


def test_bf16_runs_are_their_own_rows_without_a_paper_number(tmp_path: Path) -> None:
    """The precision study's runs never stack onto Table 2's fp32 runs; a record without the field is fp32."""
    fp32 = write_record(tmp_path / "fp32", _config("maddpg", "navigation", 2, 100), _two_runs(np.full(100, -60.0)))
    cfg = _config("maddpg", "navigation", 2, 100)
    cfg["learner"] = {**cfg["learner"], "precision": "bf16"}
    bf16 = write_record(tmp_path / "bf16", cfg, _two_runs(np.full(100, -61.0)))
    groups = group_records([load_record(fp32), load_record(bf16)])
    rows = {r.label: r for r in standard_rows(groups, "navigation")}
    assert sorted(rows) == ["MADDPG", "MADDPG [precision=bf16]"]
    assert rows["MADDPG [precision=bf16]"].mean == pytest.approx(-61.0)
    assert rows["MADDPG [precision=bf16]"].paper is None and rows["MADDPG"].paper is not None


def test_precision_protocol_trains_table2_jobs_in_bf16() -> None:
    from macph.experiments.protocols import PROTOCOLS

    proto, table2 = PROTOCOLS["precision-navigation"], PROTOCOLS["table2"]
    assert [j.name for j in proto.jobs] == ["navigation-maddpg-bf16", "navigation-macph-bf16"]
    for job in proto.jobs:
        twin = next(j for j in table2.jobs if j.preset == job.preset)
        assert (job.scenario, job.episodes, proto.window) == (twin.scenario, twin.episodes, table2.window)
        assert job.overrides == {**twin.overrides, "learner.precision": "bf16"}


def test_greedy_column_reads_the_final_window_of_evals_csv(tmp_path) -> None:
    """Window M = 5 points of 10 episodes: greedy values at episodes 60..100 average to -7 (earlier ones ignored)."""
    cfg = _config("maddpg", "navigation", 2, 100)
    write_record(tmp_path / "r", cfg, np.zeros((2, 100)))
    rows = ["episode,mean_return,original_view,run0,run1,greedy_mean,greedy_run0,greedy_run1"]
    for ep in range(10, 101, 10):
        g = -100.0 if ep <= 50 else -7.0 + (ep - 80) / 10.0  # -9, -8, -7, -6, -5 for episodes 60..100
        rows.append(f"{ep},0,0,0,0,{g},{g},{g}")
    (tmp_path / "r" / "evals.csv").write_text("\n".join(rows) + "\n")
    row = standard_rows(group_records([load_record(tmp_path / "r")]), "navigation")[0]
    assert row.greedy == pytest.approx(-7.0)


def test_runs_are_grouped_by_what_they_trained(tmp_path) -> None:
    """--preset maddpg --set learner.critic_loss=huber trained MAH; --preset maddpg with twin critics alone
    equals no preset: a custom row, with no paper number."""
    rng = np.random.default_rng(1)
    plain = _config("maddpg", "navigation", 2, 40, learner={})
    as_mah = _config("maddpg", "navigation", 2, 40, learner={"critic_loss": "huber"})
    custom = _config("maddpg", "navigation", 2, 40, learner={"twin_critics": True})
    for name, cfg in (("plain", plain), ("mah", as_mah), ("custom", custom)):
        write_record(tmp_path / name, cfg, rng.normal(size=(2, 40)))
    groups = group_records([load_record(tmp_path / n) for n in ("plain", "mah", "custom")])
    labels = sorted(g.algorithm for g in groups)
    assert labels == ["MADDPG", "MAH", "custom: MADDPG + twin_critics=True"]
