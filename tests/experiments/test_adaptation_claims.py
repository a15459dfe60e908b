"""ADAPTATION.md from synthetic suite records: the metrics, the verdicts against MADDPG, the questions."""

from __future__ import annotations

from pathlib import Path

import numpy as np

from macph.configs import to_dict
from macph.envs.suite import SUITE_CHANGE_POINTS, SUITE_EPISODES, change_kind, suite_phases
from macph.experiments.adaptation_claims import MARKER, write_adaptation
from macph.experiments.records import write_record
from macph.learner import make_preset


def _suite_run(root: Path, kind: str, label: str, preset: str, after: float, seed: int) -> None:
    """A communication suite record: −20 before the change, ``after`` for the changed phase, −20 again."""
    rng = np.random.default_rng(seed)
    E, (c1, c2) = SUITE_EPISODES["communication"], SUITE_CHANGE_POINTS["communication"]
    ret = np.full((5, E), -20.0)
    ret[:, c1:c2] = after
    ret += rng.normal(0.0, 1.0, (5, 1)) + 0.5 * rng.standard_normal((5, E))
    cfg = {
        "preset": preset,
        "scenario": "communication-ns",
        "runs": 5,
        "episodes": E,
        "change_points": [c1, c2],
        "phases": suite_phases(change_kind("communication", kind)),
        "eval_every": 500,
        "learner": to_dict(make_preset(preset)),
    }
    write_record(root / "suite-communication" / f"communication-{kind}-{label}", cfg, ret)


def test_adaptation_md_judges_each_method_against_maddpg(tmp_path: Path) -> None:
    root = tmp_path / "scale1"
    _suite_run(root, "rot180", "maddpg", "maddpg", -60.0, 0)  # AUC (−60 + 72.5) / (−12.7 + 72.5) ≈ 0.21
    _suite_run(root, "rot180", "macph", "macph", -30.0, 1)  # ≈ 0.71: adapts better
    _suite_run(root, "rot180", "mah", "mah", -60.0, 2)  # the same level as MADDPG, other noise
    out = tmp_path / "ADAPTATION.md"
    out.write_text("# head written by hand\n\nkept\n\n" + MARKER + "\nold generated text\n")
    text = write_adaptation(out, root).read_text()
    assert text.startswith("# head written by hand\n\nkept") and "old generated text" not in text
    section = text.split("### communication, `rot180`")[1].split("###")[0]
    maddpg = next(line for line in section.splitlines() if line.startswith("| MADDPG |"))
    assert maddpg.split(" | ")[1].startswith("0.2")  # the hand value above
    verdicts = {line.split(" | ")[0]: line for line in section.splitlines() if "macph compare" in line}
    assert "| adapts better |" in verdicts["| MACPH"] and "inconclusive at 5 runs" in verdicts["| MAH"]
    q1 = text.split("**Does MACPH adapt faster")[1].split("**")[1]
    assert "communication `rot180`: AUC 0.5" in q1 and "adapts better" in q1
    assert "navigation `rot180`: not run yet" in q1
    best = text.split("**Which method is best per change kind")[1]
    assert "communication `rot180`: MACPH (AUC 0.7" in best and "stands out" in best
    assert "not run yet: `macph reproduce suite-navigation --only navigation-offset-maddpg" in text


class _FakeCell:
    def __init__(self, label: str, auc: list[float] | None) -> None:
        self.label, self._auc = label, auc

    def auc(self) -> np.ndarray | None:
        return None if self._auc is None else np.array(self._auc)


def test_the_best_mechanism_is_the_highest_mean_auc_difference_over_the_cells() -> None:
    from macph.experiments.adaptation_claims import best_mechanism
    from macph.experiments.protocols import MECHANISMS

    # two cells; MADDPG's mean AUC 0.0 and 1.0; every mechanism +k*0.1 in cell 1, and in cell 2 ERE +0.5, the rest -0.2
    names = list(MECHANISMS)
    cell1 = [_FakeCell("maddpg", [-0.1, 0.1])] + [_FakeCell(f"maddpg-{n}", [0.1 * k]) for k, n in enumerate(names)]
    cell2 = [_FakeCell("maddpg", [1.0])] + [_FakeCell(f"maddpg-{n}", [1.5 if n == "ere" else 0.8]) for n in names]
    cells = {("communication", "rot180"): cell1, ("communication", "rot90_one"): cell2}
    pick, diffs = best_mechanism(cells)  # type: ignore[arg-type]
    # means: reset (0 - 0.2)/2 = -0.1, shrink (0.1 - 0.2)/2, redo (0.2 - 0.2)/2 = 0, ere (0.3 + 0.5)/2 = 0.4, lnwd (0.4 - 0.2)/2
    assert pick == "ere"
    np.testing.assert_allclose(diffs["ere"], [0.3, 0.5])
    np.testing.assert_allclose(diffs["lnwd"], [0.4, -0.2])
    cell2[-1] = _FakeCell("maddpg-lnwd", None)  # one mechanism cell missing: no pick yet
    assert best_mechanism(cells)[0] is None  # type: ignore[arg-type]


def test_the_picked_mechanism_on_macph_is_judged_against_macph(tmp_path: Path, monkeypatch) -> None:
    from macph.experiments import adaptation_claims
    from macph.experiments.protocols import PROTOCOLS, _suite

    monkeypatch.setattr(
        adaptation_claims, "PROTOCOLS", {**PROTOCOLS, "suite-communication": _suite("communication", "ere")}
    )
    root = tmp_path / "scale1"
    _suite_run(root, "rot180", "maddpg", "maddpg", -60.0, 0)
    _suite_run(root, "rot180", "macph", "macph", -30.0, 1)  # AUC (−30 + 72.5) / 59.8 ≈ 0.71
    _suite_run(root, "rot180", "macph-ere", "macph", -45.0, 2)  # (−45 + 72.5) / 59.8 ≈ 0.46: 0.25 below MACPH
    text = write_adaptation(tmp_path / "ADAPTATION.md", root).read_text()
    q = text.split("**Does the best mechanism add to MACPH (MACPH + ere against MACPH)?**")[1].split("**")[0]
    line = next(x for x in q.splitlines() if "communication `rot180`" in x)
    assert "AUC -0.2" in line and "adapts worse" in line
    assert "communication `rot90_one`: not run yet: `macph reproduce suite-communication --only " in q
    section = text.split("### communication, `rot180`")[1].split("###")[0]
    assert any(x.startswith("| MACPH + ere |") for x in section.splitlines())  # in the tables and verdicts too


def _fresh_run(root: Path, kind: str, level: float, seed: int) -> None:
    """A communication fresh-learner record: ``level`` throughout the changed world's phase length."""
    rng = np.random.default_rng(seed)
    c1, c2 = SUITE_CHANGE_POINTS["communication"]
    ret = np.full((5, c2 - c1), level) + rng.normal(0.0, 1.0, (5, 1)) + 0.5 * rng.standard_normal((5, c2 - c1))
    cfg = {
        "preset": "maddpg",
        "scenario": "communication-ns",
        "runs": 5,
        "episodes": c2 - c1,
        "change_points": [],
        "phases": [dict(change_kind("communication", kind).phase)],
        "eval_every": 500,
        "learner": to_dict(make_preset("maddpg")),
    }
    write_record(root / "suite-communication" / f"communication-{kind}-maddpg-fresh", cfg, ret)


def test_each_method_is_judged_against_a_fresh_learner_in_the_changed_world(tmp_path: Path) -> None:
    """Communication rot180 (scripted -12.7, random -72.5): a fresh learner at -30 has AUC (-30 + 72.5) / 59.8
    = 0.71; MADDPG at -60 in the changed phase 0.21, so its AUC is 0.50 below and its level 30 below the fresh
    learner's (warm start hurts); MACPH at -30 is level with it (inconclusive). The fresh job is no method."""
    root = tmp_path / "scale1"
    _suite_run(root, "rot180", "maddpg", "maddpg", -60.0, 0)
    _suite_run(root, "rot180", "macph", "macph", -30.0, 1)
    out = tmp_path / "ADAPTATION.md"
    before = write_adaptation(out, root).read_text()
    assert "not run yet: `macph reproduce suite-communication --only communication-rot180-maddpg-fresh" in before
    _fresh_run(root, "rot180", -30.0, 7)
    text = write_adaptation(out, root).read_text()
    warm = text.split("## Warm start against a fresh learner")[1]
    section = warm.split("### communication, `rot180`")[1].split("###")[0]
    assert "Fresh MADDPG (5 runs" in section and "AUC 0.7" in section
    rows = {line.split(" | ")[0]: line.split(" | ") for line in section.splitlines() if line.startswith("| MA")}
    assert set(rows) == {"| MADDPG", "| MACPH"}  # the fresh learner is the baseline, not a row
    assert rows["| MADDPG"][2].startswith("-0.5") and rows["| MADDPG"][3] == "warm start hurts"
    assert abs(float(rows["| MADDPG"][5].split()[0]) + 30.0) < 1.5  # -30 up to the runs' offsets (sd 1)
    assert rows["| MADDPG"][6] == "warm start hurts |"
    assert rows["| MACPH"][3] == "inconclusive at 5 runs" and rows["| MACPH"][6] == "inconclusive at 5 runs |"
    # the method tables above do not list the fresh job as a method
    assert "Maddpg + fresh" not in text and "MADDPG + fresh" not in text
