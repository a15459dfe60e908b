"""The change suite's protocols end to end at a tiny scale, and what they are made of."""

from __future__ import annotations

from pathlib import Path

import numpy as np
import pytest

from macph.envs.suite import (
    CHANGE_KINDS,
    RHO_GATE,
    SUITE_CHANGE_POINTS,
    SUITE_EPISODES,
    change_kind,
    suite_kinds,
    suite_schedule,
)
from macph.experiments.adaptation import record_adaptation, windows
from macph.experiments.protocols import PROTOCOLS, STUDY_KINDS
from macph.experiments.records import load_record
from macph.experiments.runner import reproduce, scaled_overrides


def test_the_suite_protocols_cost_no_more_than_the_papers_non_stationary_jobs() -> None:
    for scenario, paper in (("navigation", "table4"), ("communication", "table5")):
        proto = PROTOCOLS[f"suite-{scenario}"]
        assert all(j.episodes <= PROTOCOLS[paper].jobs[0].episodes for j in proto.jobs)
        assert {j.name.split("-")[1] for j in proto.jobs} == set(STUDY_KINDS[scenario])
        for job in proto.jobs:
            assert job.overrides["learner.compile"] is True
            if job.name.endswith("-maddpg-fresh"):  # the changed world alone, for the changed phase's length
                c1, c2 = SUITE_CHANGE_POINTS[scenario]
                kind = change_kind(scenario, job.name.split("-")[1])
                assert job.preset == "maddpg" and job.change_points == () and job.episodes == c2 - c1
                assert job.overrides["phases"] == [dict(kind.phase)] and job.overrides["change_points"] == []
                continue
            assert job.change_points == SUITE_CHANGE_POINTS[scenario] and job.episodes == SUITE_EPISODES[scenario]
            assert job.overrides["phases"][0] == {} and job.overrides["phases"][2] == {}
            # a shrunk job is not compiled: compiling would take longer than the job
            assert "learner.compile" not in scaled_overrides(job, proto, 0.02, 2)
            assert scaled_overrides(job, proto, 1.0, 5)["learner.compile"] is True


def test_the_study_kinds_are_in_the_suite_and_every_kind_builds_its_schedule() -> None:
    for scenario, kinds in STUDY_KINDS.items():
        assert set(kinds) <= {k.name for k in suite_kinds(scenario)}
    for kind in CHANGE_KINDS.values():
        sched = suite_schedule(kind, 0.5)
        assert sched.change_points == tuple(c // 2 for c in SUITE_CHANGE_POINTS[kind.scenario])
        assert sched.phases[1] == kind.as_phase() and sched.phases[0] == sched.phases[2]
    assert RHO_GATE == 0.5
    assert not CHANGE_KINDS[("navigation", "obstacles")].in_suite  # the paper's change, measured beside


def test_windows_follow_the_preregistered_sizes() -> None:
    assert windows(15_000) == (5_000, 500) and windows(10_000) == (5_000, 500)  # the suite at scale 1
    assert windows(300) == (150, 15) and windows(3) == (1, 1)


def test_a_suite_job_runs_end_to_end_and_its_report_has_the_adaptation_metrics(tmp_path: Path) -> None:
    job = "communication-rot90_one-maddpg"
    reports = reproduce("suite-communication", scale=0.02, out=tmp_path, runs=2, progress=False, only=[job])
    run = tmp_path / "suite-communication" / job
    rec = load_record(run)
    assert rec.complete and rec.change_points == (200, 400) and rec.episodes == 600
    text = reports[0].read_text()
    assert "### Adaptation after each change" in text and "action_map=['rot90', 'identity']" in text
    got = record_adaptation(rec)
    assert got is not None and [c.change for c in got.changes] == [200, 400]
    first = got.changes[0]
    assert first.window == 100 and first.ma_window == 10 and first.ref is not None and first.auc is not None
    # the AUC is the returns' normalised mean over the window, by hand
    auc = (rec.returns[:, 200:300].astype(np.float64).mean(axis=1) - first.rand) / (first.ref - first.rand)
    np.testing.assert_allclose(first.metrics.auc, auc, rtol=1e-9)
    assert got.regret is not None and got.references[1] is not None
    # the run's summary.md and macph compare show the same metrics
    summary = (run / "summary.md").read_text()
    assert "- change 1 (episode 200): recovery" in summary and "dynamic regret" in summary
    from macph.experiments.compare import LOWER_IS_BETTER, compare_scores, format_comparison, load_scores

    _, scores = load_scores(run, window=2)
    assert {"AUC after change 1 (episode 200)", f"dynamic regret{LOWER_IS_BETTER}"} <= set(scores)
    np.testing.assert_allclose(scores["AUC after change 1 (episode 200)"], first.metrics.auc)
    text = format_comparison("a", "b", compare_scores(scores, scores, reps=200))
    assert "| AUC after change 1 (episode 200) |" in text and "A better than B" in text


def test_the_picked_mechanism_adds_macph_jobs_and_ere_replaces_cerb() -> None:
    from macph.experiments.protocols import BEST_MECHANISM, MECHANISMS, _suite, macph_with

    assert BEST_MECHANISM is None or BEST_MECHANISM in MECHANISMS
    base = _suite("navigation")
    with_ere = _suite("navigation", "ere")
    added = with_ere.jobs[len(base.jobs) :]
    assert [j.name for j in added] == [f"navigation-{k}-macph-ere" for k in STUDY_KINDS["navigation"]]
    assert all(j.preset == "macph" for j in added)
    assert added[0].overrides["learner.replay.kind"] == "uniform" and added[0].overrides["learner.ere.enabled"]
    assert "learner.replay.kind" not in macph_with("reset")  # the others keep CERB
    with pytest.raises(ValueError, match="unknown mechanism"):
        macph_with("resets")
